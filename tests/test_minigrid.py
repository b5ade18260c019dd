"""The MiniGrid family: fixed layouts, the navigation observation, carried objects, the exact check."""

import gymnasium as gym
import numpy as np
import pytest

import sb3_hacl  # noqa: F401  (registers HACL/MiniGrid-*)
from sb3_hacl.envs import adapter_for
from sb3_hacl.envs.minigrid import (
    CARRY_OFFSET,
    FixedLayout,
    NavigationObservation,
    is_optimal_minigrid_policy,
    make_minigrid_task,
    minigrid_position,
    minigrid_shortest_path,
)
from sb3_hacl.envs.minigrid_view import FastGenObs, install_fast_view

minigrid = pytest.importorskip("minigrid")
gym.register_envs(minigrid)


def _empty():
    """Empty-5x5: start (1, 1) facing right (direction 0), goal (3, 3); 5 steps: F F R F F."""
    return NavigationObservation(FixedLayout(gym.make("MiniGrid-Empty-5x5-v0"), layout_seed=0))


def test_fixed_layout_resets_to_one_layout_whatever_the_seed():
    env = FixedLayout(gym.make("MiniGrid-MultiRoom-N4-S5-v1"), layout_seed=3)
    grids = set()
    for seed in (None, 0, 1, 2):
        env.reset(seed=seed)
        grids.add((tuple(env.unwrapped.agent_pos), env.unwrapped.agent_dir, env.unwrapped.grid.encode().tobytes()))
    assert len(grids) == 1
    other = FixedLayout(gym.make("MiniGrid-MultiRoom-N4-S5-v1"), layout_seed=4)
    other.reset()
    assert other.unwrapped.grid.encode().tobytes() != next(iter(grids))[2]


def test_fixed_layout_refuses_a_non_integer_seed():
    with pytest.raises(TypeError, match="layout_seed"):
        FixedLayout(gym.make("MiniGrid-Empty-5x5-v0"), layout_seed=1.5)


def test_navigation_observation_has_the_direction_the_load_and_the_view():
    env = _empty()
    obs, _ = env.reset()
    assert obs.shape == (4 + 11 + 147,) and env.observation_space.contains(obs)
    assert obs[:4].tolist() == [1.0, 0.0, 0.0, 0.0]
    obs, *_ = env.step(env.unwrapped.actions.right)
    assert obs[:4].tolist() == [0.0, 1.0, 0.0, 0.0]
    assert obs[4:15].sum() == 0.0
    blind = NavigationObservation(FixedLayout(gym.make("MiniGrid-Empty-5x5-v0")), view=False)
    assert blind.reset()[0].shape == (15,)


def test_navigation_observation_refuses_a_non_minigrid_env():
    with pytest.raises(ValueError, match="MiniGrid env"):
        NavigationObservation(gym.make("CartPole-v1"))


def test_the_position_tells_a_key_in_hand_from_none():
    env = make_minigrid_task("DoorKey-8x8")
    env.reset()
    unwrapped = env.unwrapped
    key = next(
        (i, j)
        for i in range(unwrapped.width)
        for j in range(unwrapped.height)
        if unwrapped.grid.get(i, j) is not None and unwrapped.grid.get(i, j).type == "key"
    )
    unwrapped.agent_pos = np.array(key) - np.array([1, 0])
    unwrapped.agent_dir = 0  # facing the key (+x)
    if unwrapped.grid.get(*unwrapped.agent_pos) is not None:
        pytest.skip("the key of this layout has a wall to its left")
    assert minigrid_position(env)[2] == 0.0
    obs, *_ = env.step(unwrapped.actions.pickup)
    assert minigrid_position(env)[2] == CARRY_OFFSET
    assert obs[4 + minigrid.core.constants.OBJECT_TO_IDX["key"]] == 1.0


def test_shortest_path_is_the_search_over_the_real_dynamics():
    assert minigrid_shortest_path(_empty()) == 5
    # FourRooms from (1, 1) to (17, 17): at least the Manhattan distance of 32, plus turns
    assert 32 < minigrid_shortest_path(gym.make("HACL/MiniGrid-FourRooms-v0")) < 60
    # DoorKey: the key, the door and the goal; more than the walk to the goal alone
    assert minigrid_shortest_path(make_minigrid_task("DoorKey-8x8")) > 10


def _scripted(actions):
    def step(obs, state):
        index = 0 if state is None else state
        return actions[index], index + 1

    return step


def test_the_exact_check_takes_only_a_shortest_episode():
    forward, right, left = 2, 1, 0
    env = _empty()
    assert is_optimal_minigrid_policy(_scripted([forward, forward, right, forward, forward]), env).optimal
    detour = [left, right, forward, forward, right, forward, forward]
    result = is_optimal_minigrid_policy(_scripted(detour), env)
    assert not result.optimal and result.length == 7  # reached, in 7 steps
    spinning = is_optimal_minigrid_policy(_scripted([left] * 200), env)
    assert not spinning.optimal and spinning.length is None


def test_the_adapter_detects_minigrid_and_checks_fixed_layouts_only():
    env = gym.make("HACL/MiniGrid-FourRooms-v0")
    adapter = adapter_for(env)
    assert adapter is not None and adapter.name == "minigrid"
    assert env.reset()[0].shape == (162,)
    assert env.unwrapped.agent_pos == (1, 1)
    assert adapter.optimality(lambda to_obs: _scripted([0] * 200), env).optimal is False
    assert adapter.optimality(lambda to_obs: _scripted([0] * 200), gym.make("MiniGrid-FourRooms-v0")) is None


def test_an_unknown_task_is_refused_by_name():
    with pytest.raises(ValueError, match="unknown MiniGrid task 'Nope'"):
        make_minigrid_task("Nope")


def test_the_cli_trains_and_resumes_multiroom_with_our_wrappers_and_qrdqn(tmp_path):
    pytest.importorskip("sb3_contrib")
    import json

    from sb3_hacl.agent import HierarchicalAgent
    from sb3_hacl.cli import main

    out = tmp_path / "multiroom"
    command = [
        "train", "--env", "MiniGrid-MultiRoom-N4-S5-v1", "--preset", "minigrid-plan",
        "--wrapper", 'sb3_hacl.envs.minigrid:FixedLayout:{"layout_seed": 0}',
        "--wrapper", "sb3_hacl.envs.minigrid:NavigationObservation",
        "--algo", "qrdqn", "--algo-kwargs", '{"learning_starts": 500, "buffer_size": 5000}',
        "--n-envs", "3", "--set", "n_explore=1", "--eval-episodes", "1", "--no-progress-bar",
        "--checkpoint-freq", "1500", "--timesteps", "4000", "--out", str(out),
    ]  # fmt: skip
    assert main(command) == 0
    first = json.loads((out / "summary.json").read_text())["frames"]
    assert main(["train", "--resume", str(out), "--timesteps", "7000", "--no-progress-bar"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames"] >= 7000 > first and summary["algo"] == "qrdqn"
    policy = HierarchicalAgent.load(str(out / "agent.zip"))
    assert type(policy.executor).__name__ == "QRDQN"
    assert [spec["class"] for spec in policy.metadata["env_wrappers"]] == [
        "sb3_hacl.envs.minigrid:FixedLayout",
        "sb3_hacl.envs.minigrid:NavigationObservation",
    ]


def test_the_registered_ids_make_no_deprecation_warning(recwarn):
    from sb3_hacl.envs.minigrid import MINIGRID_TASKS

    for name, (_, _, _, version) in MINIGRID_TASKS.items():
        gym.make(f"HACL/MiniGrid-{name}-v{version}").reset()
    deprecations = [w for w in recwarn.list if issubclass(w.category, DeprecationWarning) or "out of date" in str(w.message)]
    assert deprecations == [], [str(w.message) for w in deprecations]


def test_the_old_multiroom_id_is_a_deprecated_alias_of_the_same_six_room_env():
    def layout(env):
        env.reset()
        unwrapped = env.unwrapped
        return len(unwrapped.rooms), tuple(unwrapped.agent_pos), unwrapped.grid.encode().tobytes()

    with pytest.warns(
        DeprecationWarning, match="MiniGrid-MultiRoom-N4-S5-v0 is deprecated: it makes HACL/MiniGrid-MultiRoom-N6-S5-v0"
    ):
        old = gym.make("HACL/MiniGrid-MultiRoom-N4-S5-v0")
    with pytest.warns(DeprecationWarning, match="out of date"):
        minigrid_v0 = FixedLayout(gym.make("MiniGrid-MultiRoom-N4-S5-v0"), layout_seed=0)
    new = gym.make("HACL/MiniGrid-MultiRoom-N6-S5-v0")
    assert layout(old) == layout(new) == layout(minigrid_v0)
    assert layout(new)[0] == 6
    four = gym.make("HACL/MiniGrid-MultiRoom-N4-S5-v1")
    assert layout(four)[0] == 4


@pytest.mark.parametrize(
    "env_id",
    [
        "HACL/MiniGrid-FourRooms-v0",
        "HACL/MiniGrid-MultiRoom-N4-S5-v1",
        "HACL/MiniGrid-DoorKey-8x8-v0",
        "HACL/MiniGrid-KeyCorridorS3R3-v0",
    ],
)
def test_the_fast_view_is_minigrids_view_bit_for_bit(env_id):
    from minigrid.minigrid_env import MiniGridEnv

    from sb3_hacl.envs.minigrid import _useful_actions

    env = gym.make(env_id)
    unwrapped = env.unwrapped
    assert isinstance(unwrapped.gen_obs, FastGenObs)
    rng = np.random.default_rng(0)
    carried = doors_open = edges = 0
    for episode in range(4):
        env.reset(seed=episode)
        for _ in range(250):  # pick-ups, drops and toggles wherever they act: keys carried, doors opened
            _, _, terminated, truncated, _ = env.step(int(rng.choice(_useful_actions(unwrapped))))
            ours, theirs = unwrapped.gen_obs(), MiniGridEnv.gen_obs(unwrapped)
            assert ours["image"].dtype == theirs["image"].dtype == np.uint8
            np.testing.assert_array_equal(ours["image"], theirs["image"])
            assert (ours["direction"], ours["mission"]) == (theirs["direction"], theirs["mission"])
            top_x, top_y, bottom_x, bottom_y = unwrapped.get_view_exts()
            edges += min(top_x, top_y) < 0 or bottom_x > unwrapped.width or bottom_y > unwrapped.height
            carried += unwrapped.carrying is not None
            doors_open += any(getattr(cell, "is_open", False) for cell in unwrapped.grid.grid)
            if terminated or truncated:
                break
    assert edges > 0  # the view crossed the grid's edge
    if "FourRooms" not in env_id:  # doors opened (FourRooms has none)
        assert doors_open > 0
    if "Key" in env_id:
        assert carried > 0


def test_the_fast_view_survives_copies_and_pickles():
    import copy
    import pickle

    env = gym.make("HACL/MiniGrid-DoorKey-8x8-v0")
    env.reset()
    for twin in (copy.deepcopy(env.unwrapped), pickle.loads(pickle.dumps(env.unwrapped))):
        assert twin.gen_obs.env is twin  # the copy's view is its own
        twin.agent_dir = (env.unwrapped.agent_dir + 1) % 4
        assert not np.array_equal(twin.gen_obs()["image"], env.unwrapped.gen_obs()["image"])


def test_the_fast_view_is_not_installed_where_minigrids_view_is_not_the_classs():
    from minigrid.envs import DoorKeyEnv, EmptyEnv

    class OwnView(DoorKeyEnv):
        def gen_obs(self):
            return super().gen_obs()

    assert not install_fast_view(OwnView())
    assert not install_fast_view(EmptyEnv())  # Empty sees through walls: MiniGrid's view has no occlusion
    assert install_fast_view(DoorKeyEnv())
    assert not NavigationObservation(FixedLayout(gym.make("MiniGrid-Empty-5x5-v0"), 0)).fast_view
    assert NavigationObservation(FixedLayout(gym.make("MiniGrid-DoorKey-5x5-v0"), 0)).fast_view
