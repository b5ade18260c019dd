"""Task adapters: a new task family is one registered description, and the generic stack uses all of it."""

import ast
import pathlib

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from stable_baselines3.common.logger import configure
from stable_baselines3.common.monitor import Monitor

import sb3_hacl
from sb3_hacl import HACL, HierarchicalAgent, make_eval_env
from sb3_hacl.envs import METRICS_KEY, TaskAdapter, adapter_for, get_adapter, register_adapter
from sb3_hacl.envs.adapter import registered_adapters, unregister_adapter
from sb3_hacl.presets import get_preset
from sb3_hacl.wrappers import AgentPositionWrapper, GraphRecorder, HACLOptionWrapper, make_hacl_env


class RobotCorridor(gym.Env):
    """A 12-cell corridor whose robot is at ``robot_x``: no ``agent_position()``, so no shipped adapter knows it."""

    observation_space = spaces.Box(0.0, 11.0, (1,), dtype=np.float32)
    action_space = spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.robot_x, self.t = 0, 0
        return np.array([0.0], dtype=np.float32), {}

    def step(self, action):
        self.robot_x = int(np.clip(self.robot_x + (1 if action == 1 else -1), 0, 11))
        self.t += 1
        at_end = self.robot_x == 11
        return np.array([self.robot_x], dtype=np.float32), float(at_end), at_end, self.t >= 40, {}


class FarthestCell(gym.Wrapper):
    """The family's task wrapper: the farthest cell of each episode, as a metric."""

    def reset(self, **kwargs):
        self.farthest = 0
        return self.env.reset(**kwargs)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.farthest = max(self.farthest, self.env.unwrapped.robot_x)
        if terminated or truncated:
            info[METRICS_KEY] = {"farthest": float(self.farthest)}
        return obs, reward, terminated, truncated, info


class WalkMarker(gym.Wrapper):
    resets = 0

    def reset(self, **kwargs):
        WalkMarker.resets += 1
        return self.env.reset(**kwargs)


class DoubledView(gym.ObservationWrapper):
    """The family's executor view: the task observation doubled."""

    executor_view_name = "robot-corridor"

    def __init__(self, env):
        super().__init__(env)
        task = env.observation_space["observation"]
        self.observation_space = spaces.Dict(
            {**env.observation_space.spaces, "observation": spaces.Box(0.0, 22.0, task.shape, dtype=np.float32)}
        )

    def observation(self, observation):
        return {**observation, "observation": 2 * observation["observation"]}


SAVED_VIEW_CALLS = []


def doubled_saved_view(frame, goal, position):
    SAVED_VIEW_CALLS.append(float(position[0]))
    return 2 * frame


@pytest.fixture
def robot_family():
    adapter = register_adapter(
        TaskAdapter(
            "robot-corridor",
            detects=lambda env: isinstance(env.unwrapped, RobotCorridor),
            position=lambda env: np.array([float(env.unwrapped.robot_x)]),
            task_wrappers=FarthestCell,
            walk_wrappers=WalkMarker,
            executor_view=DoubledView,
            saved_view=doubled_saved_view,
        )
    )
    yield adapter
    unregister_adapter("robot-corridor")


def test_the_shipped_families_are_detected_and_an_unknown_env_has_none():
    assert adapter_for(gym.make("HACL/Maze15-v0")).name == "native"
    assert adapter_for(gym.make("HACL/StochasticChain-v0")).name == "native"
    assert adapter_for(RobotCorridor()) is None
    assert {"native", "minigrid", "montezuma"} <= set(registered_adapters())
    with pytest.raises(ValueError, match=r"cannot find the agent's position in RobotCorridor.*TaskAdapter"):
        make_hacl_env(RobotCorridor(), get_preset("chain"))


def test_registry_refuses_duplicates_unknown_names_and_non_adapters(robot_family):
    with pytest.raises(ValueError, match="'robot-corridor' is registered already"):
        register_adapter(robot_family)
    assert register_adapter(robot_family, override=True) is robot_family
    with pytest.raises(ValueError, match="no task adapter named 'nope'; registered: robot-corridor, pointmaze, native"):
        get_adapter("nope")
    with pytest.raises(TypeError, match="needs a TaskAdapter, got dict"):
        register_adapter({"name": "x"})
    with pytest.raises(ValueError, match="no task adapter named 'nope'"):
        unregister_adapter("nope")


def test_the_latest_registered_family_is_asked_first(robot_family):
    maze_too = TaskAdapter("maze-too", detects=lambda env: True, position=lambda env: np.zeros(2))
    register_adapter(maze_too)
    try:
        assert adapter_for(gym.make("HACL/Maze15-v0")) is maze_too
    finally:
        unregister_adapter("maze-too")
    assert adapter_for(gym.make("HACL/Maze15-v0")).name == "native"


def test_a_familys_ids_pick_its_vec_env_and_a_bad_kind_is_refused():
    from sb3_hacl.envs import adapter_for_id
    from sb3_hacl.hacl import HACL

    assert adapter_for_id("ALE/MontezumaRevenge-v5").vec_env == "subproc"
    assert adapter_for_id("HACL/Maze15-v0") is None and HACL._resolve_vec_env("HACL/Maze15-v0", "auto") == "dummy"
    emulated = TaskAdapter(
        "emulated", detects=lambda env: False, position=lambda env: np.zeros(2), id_prefixes=("Emu/",), vec_env="subproc"
    )
    register_adapter(emulated)
    try:
        assert HACL._resolve_vec_env("Emu/Game-v0", "auto") == "subproc"
        assert HACL._resolve_vec_env("Emu/Game-v0", "dummy") == "dummy"  # the user's choice stands
    finally:
        unregister_adapter("emulated")
    with pytest.raises(ValueError, match="TaskAdapter 'bad': vec_env must be 'dummy' or 'subproc', got 'ray'"):
        TaskAdapter("bad", detects=lambda env: False, position=lambda env: np.zeros(2), vec_env="ray")


def test_a_familys_class_modules_are_known_to_saved_files_only_while_it_is_registered():
    from sb3_hacl.save_util import known_classes

    name = "stable_baselines3.common.atari_wrappers:AtariWrapper"
    assert "sb3_hacl.envs.minigrid:FixedLayout" in known_classes() and name not in known_classes()
    register_adapter(
        TaskAdapter(
            "atari-like",
            detects=lambda env: False,
            position=lambda env: np.zeros(2),
            class_modules=("stable_baselines3.common.atari_wrappers",),
        )
    )
    try:
        assert name in known_classes()
    finally:
        unregister_adapter("atari-like")
    assert name not in known_classes()


def test_make_hacl_env_uses_the_familys_position_task_wrappers_walks_and_view(robot_family):
    flat = make_hacl_env(RobotCorridor(), get_preset("chain").replace(seed_episodes=3))
    layers = []
    env = flat
    while isinstance(env, gym.Wrapper):
        layers.append(type(env))
        env = env.env
    assert layers == [HACLOptionWrapper, GraphRecorder, AgentPositionWrapper, FarthestCell, Monitor]
    before = WalkMarker.resets
    assert flat.seed_graph(seed=0) > 0
    assert WalkMarker.resets - before == 3  # the walks ran on the family's walk env ...
    assert flat.get_wrapper_attr("get_episode_rewards")() == []  # ... below the Monitor
    assert flat.learner.graph.positions[:, 0].max() >= 1.0  # robot_x, through the family's position
    viewed = make_hacl_env(RobotCorridor(), get_preset("chain").replace(observation_layout="dict"))
    assert isinstance(viewed, DoubledView) and isinstance(viewed.env, HACLOptionWrapper)


def test_training_logs_the_familys_metrics_and_the_saved_agent_rebuilds_its_view(robot_family, tmp_path):
    config = get_preset("chain").replace(observation_layout="dict", seed_episodes=4, n_explore=1)
    agent = HACL(RobotCorridor, config=config, n_envs=2, seed=0, algo_kwargs={"n_steps": 64, "batch_size": 64})
    agent.model.set_logger(configure(str(tmp_path), ["csv"]))
    agent.learn(agent.seed_graph() + 1024)
    rows = (tmp_path / "progress.csv").read_text().splitlines()
    header, last = rows[0].split(","), rows[-1].split(",")
    farthest = float(last[header.index("hacl/farthest")])
    assert 1.0 <= farthest <= 11.0  # a real mean of the episodes' farthest cells
    agent.save(str(tmp_path / "agent.zip"))
    agent.close()
    policy = HierarchicalAgent.load(str(tmp_path / "agent.zip"))
    assert policy.metadata["executor_view"] == "robot-corridor"
    env = make_eval_env(RobotCorridor(), position_fn=robot_family.position)
    obs, _ = env.reset(seed=0)
    SAVED_VIEW_CALLS.clear()
    policy.predict(obs)
    assert SAVED_VIEW_CALLS == [0.0]


def test_a_saved_agent_with_an_unknown_view_is_refused_by_name(robot_family, tmp_path):
    config = get_preset("chain").replace(observation_layout="dict", seed_episodes=2, n_explore=0)
    agent = HACL(RobotCorridor, config=config, n_envs=1, seed=0, algo_kwargs={"n_steps": 32, "batch_size": 32})
    agent.learn(agent.seed_graph() + 32)
    agent.save(str(tmp_path / "agent.zip"))
    agent.close()
    unregister_adapter("robot-corridor")
    try:
        with pytest.raises(ValueError, match="no task adapter named 'robot-corridor'"):
            HierarchicalAgent.load(str(tmp_path / "agent.zip"))
    finally:
        register_adapter(robot_family)


GENERIC = [path for path in pathlib.Path(sb3_hacl.__file__).parent.rglob("*.py") if path.parent.name not in ("envs", "bench")]
FAMILY_MODULES = {"montezuma", "minigrid", "native", "pointmaze", "chain", "maze", "maze_layout"}
FAMILY_NAMES = {"GridMazeEnv", "StochasticChainEnv", "is_montezuma", "MontezumaKeyPoints", "LifeLossEndsEpisode"}


@pytest.mark.parametrize("path", GENERIC, ids=lambda path: path.name)
def test_no_generic_module_imports_a_task_family(path):
    """Outside envs/ (and the benchmark of named tasks), a module imports adapters, never a family."""
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("sb3_hacl.envs"):
            family = node.module.split(".")[2:3]
            assert not set(family) & FAMILY_MODULES, f"{path.name} imports {node.module}"
            names = {alias.name for alias in node.names}
            assert not names & FAMILY_NAMES, f"{path.name} imports {names & FAMILY_NAMES}"


def test_the_unreleased_shims_are_gone():
    import importlib

    for old in ("sb3_hacl.montezuma", "sb3_hacl.learner", "sb3_hacl.training"):
        with pytest.raises(ModuleNotFoundError):
            importlib.import_module(old)
    with pytest.raises(ImportError, match="native_position"):
        from sb3_hacl.positions import native_position  # noqa: F401
