import dataclasses
import math

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.monitor import Monitor

import sb3_hacl  # noqa: F401
from sb3_hacl import StateGraph
from sb3_hacl.conductor import Decision, RandomConductor, TabularConductor
from sb3_hacl.config import PRESETS, HACLConfig, apply_ablation, get_preset
from sb3_hacl.envs import GridMazeEnv
from sb3_hacl.envs.maze import DOWN, LEFT, RIGHT, UP
from sb3_hacl.learner import EXPLOIT, EXPLORE, HACLLearner
from sb3_hacl.options import OptionReport
from sb3_hacl.rewards import executor_reward, executor_step_reward, explore_reward
from sb3_hacl.wrappers import AgentPositionWrapper, GraphRecorder, HACLOptionWrapper, make_hacl_env

CORRIDOR = """
#########
#S......#
#######G#
#########
"""


# --- Eq. 2 and Eq. 6 ----------------------------------------------------------------------------
@pytest.mark.parametrize(
    "reached, exceeded, extrinsic, expected",
    [
        (True, False, 0.0, 0.5 * (5 - 0.1)),  # subgoal reached
        (False, True, 0.0, 0.5 * (-5 - 0.1)),  # step limit
        (False, False, 0.0, -0.05),  # an ordinary step
        (False, False, 1.0, -0.05 + 0.5),  # extrinsic reward, inside the clip
        (False, False, 10.0, -0.05 + 0.5 * 5),  # clipped at c2
        (False, False, -7.0, -0.05 - 0.5 * 5),  # clipped at -c2
        (True, False, 10.0, 0.5 * 4.9 + 2.5),  # reached on the rewarding step
    ],
)
def test_executor_reward_eq6(reached, exceeded, extrinsic, expected):
    assert executor_reward(reached, exceeded, extrinsic, alpha=0.5, c2=5.0, c3=0.1) == pytest.approx(expected, abs=1e-12)
    assert executor_step_reward(reached, exceeded, extrinsic, alpha=0.5, c2=5.0, c3=0.1) == pytest.approx(expected, abs=1e-12)


def test_scalar_and_vectorised_executor_rewards_agree():
    rng = np.random.default_rng(0)
    reached, exceeded, extrinsic = rng.integers(2, size=50), rng.integers(2, size=50), rng.uniform(-9, 9, 50)
    vector = executor_reward(reached, exceeded, extrinsic, 0.5, 5.0, 0.1)
    scalars = [
        executor_step_reward(bool(a), bool(b), float(c), 0.5, 5.0, 0.1)
        for a, b, c in zip(reached, exceeded, extrinsic, strict=True)
    ]
    assert np.allclose(vector, scalars)


def test_executor_reward_is_vectorised_and_alpha_one_ignores_extrinsic():
    values = executor_reward(np.array([1, 0, 0]), np.array([0, 1, 0]), np.array([3.0, 3.0, 3.0]), 1.0, 5.0, 0.0)
    assert values.tolist() == [5.0, -5.0, 0.0]


def test_explore_reward_eq2():
    assert explore_reward(True, 0.01, c1=2.0) == pytest.approx(2.01)
    assert explore_reward(False, 10.0, c1=2.0) == 10.0
    assert explore_reward(np.array([1, 0]), np.array([0.0, 1.0]), c1=2.0).tolist() == [2.0, 1.0]


# --- a hand-made learner on a corridor ------------------------------------------------------------
def corridor_learner(option_steps=40, n_explore=0, **overrides):
    """Macro-states at x = 1, 3, 5, 7 of the corridor's row 1 (delta 1), all of them targets."""
    fields = {"goal_encoding": "onehot", "observation_layout": "dict", **overrides}
    config = HACLConfig(
        delta=1.0,
        max_macros=16,
        max_targets=8,
        initial_targets=4,
        option_steps=option_steps,
        n_explore=n_explore,
        seed_episodes=0,
        **fields,
    )
    graph = StateGraph(1.0, max_macros=16)
    graph.update(np.array([[1.0, 1.0], [3.0, 1.0], [5.0, 1.0], [7.0, 1.0]]))
    learner = HACLLearner(config, graph)
    learner.targets.targets = [0, 1, 2, 3]
    learner.targets.history = []
    learner.targets._record(graph, (0, 1, 2, 3), "initial", 0)
    return learner


def force_choice(learner, role, previous, slot):
    """Make the conductor choose `slot` from context `previous` (with certainty, up to 1e-40)."""
    conductor = learner.conductors[role]
    conductor.logits[:, previous, :] = -100.0
    conductor.logits[:, previous, slot] = 100.0


def corridor_env(learner, role=EXPLOIT):
    counter = StepCounter(GridMazeEnv(layout=CORRIDOR, max_episode_steps=30))
    monitored = Monitor(counter)
    env = HACLOptionWrapper(GraphRecorder(AgentPositionWrapper(monitored)), learner.config, role=role, learner=learner, seed=0)
    return env, counter, monitored


class StepCounter(gym.Wrapper):
    """Counts real resets and steps of the task env."""

    def __init__(self, env):
        super().__init__(env)
        self.resets, self.steps = 0, 0

    def reset(self, **kwargs):
        self.resets += 1
        return self.env.reset(**kwargs)

    def step(self, action):
        self.steps += 1
        return self.env.step(action)


def test_option_reaches_its_subgoal_and_the_next_reset_is_soft():
    learner = corridor_learner()
    start = learner.config.max_targets
    force_choice(learner, EXPLOIT, start, 1)  # from START: subgoal slot 1, macro at x = 3
    env, counter, _ = corridor_env(learner)
    obs, _ = env.reset(seed=0)
    assert obs["desired_goal"].argmax() == 1 and obs["achieved_goal"].argmax() == 0
    _, reward, terminated, truncated, info = env.step(RIGHT)  # x = 2: nearest is still macro 0 (tie goes low)
    assert (terminated, truncated, info["is_success"]) == (False, False, False)
    assert reward == pytest.approx(-0.05)
    _, reward, terminated, truncated, info = env.step(RIGHT)  # x = 3: macro 1 reached
    assert (terminated, truncated, info["is_success"]) == (True, False, True)
    assert reward == pytest.approx(2.45)
    report = info["hacl"]
    assert (report.previous, report.action, report.reached, report.steps) == (start, 1, True, 2)
    force_choice(learner, EXPLOIT, 1, 3)  # from macro 1: go to x = 7
    obs, _ = env.reset()
    assert counter.resets == 1  # soft: the task env was not reset
    assert env.unwrapped.agent_position().tolist() == [3.0, 1.0]
    assert obs["desired_goal"].argmax() == 3 and obs["achieved_goal"].argmax() == 1


def test_option_step_limit_truncates_with_the_penalty_and_keeps_the_context():
    learner = corridor_learner(option_steps=3)
    start = learner.config.max_targets
    force_choice(learner, EXPLOIT, start, 3)
    env, counter, _ = corridor_env(learner)
    env.reset(seed=0)
    results = [env.step(LEFT) for _ in range(3)]  # bump into the wall 3 times
    assert [r[3] for r in results] == [False, False, True]
    assert results[-1][1] == pytest.approx(-2.55)
    assert results[-1][4]["hacl"].next_previous == start  # not reached: the context stays START
    env.reset()
    assert counter.resets == 1


def test_real_episode_end_resets_the_task_and_monitor_sees_real_episodes():
    learner = corridor_learner(option_steps=2)
    env, counter, monitored = corridor_env(learner)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    options, ends = 0, []
    for step in range(1, 401):
        _, _, terminated, truncated, info = env.step(int(rng.integers(4)))
        if terminated or truncated:
            options += 1
            if "episode" in info:
                ends.append(step)
            env.reset()
    assert options > 3 * len(ends) > 0  # options are much shorter than episodes
    assert monitored.get_total_steps() == counter.steps == 400
    assert len(monitored.get_episode_lengths()) == len(ends) == counter.resets - 1
    # each real episode is the steps between two real ends: the soft resets between options cut none
    assert monitored.get_episode_lengths() == list(np.diff([0, *ends]))
    assert max(monitored.get_episode_lengths()) <= 30


def test_reaching_the_goal_ends_the_option_and_the_episode():
    learner = corridor_learner()
    force_choice(learner, EXPLOIT, learner.config.max_targets, 3)
    force_choice(learner, EXPLOIT, 3, 3)
    env, counter, _ = corridor_env(learner)
    env.reset(seed=0)
    results = [env.step(RIGHT) for _ in range(6)]
    assert [r[2] for r in results] == [False] * 5 + [True]  # x = 7: macro 3 reached
    env.reset()
    _, reward, terminated, _, info = env.step(DOWN)  # onto the goal (7, 2), whose nearest macro is 3 again
    assert terminated and info["is_success"]
    assert reward == pytest.approx(0.5 * 4.9 + 0.5 * 1.0)  # Eq. 6: reached and the extrinsic reward together
    report = info["hacl"]
    assert report.hl_end and report.hl_terminal and report.extrinsic == 1.0
    env.reset()
    assert counter.resets == 2  # the real episode ended: this reset is real
    env._needs_reset = True
    with pytest.raises(RuntimeError, match="reset"):
        env.step(UP)


def test_explore_role_samples_targets_from_the_last_n_and_reports_target_hits():
    learner = corridor_learner(sample_window=1, n_explore=1)
    start = learner.config.max_targets
    force_choice(learner, EXPLORE, start, 1)
    env, _, _ = corridor_env(learner, role=EXPLORE)
    env.reset(seed=0)
    env.step(RIGHT)
    _, _, terminated, _, info = env.step(RIGHT)
    report = info["hacl"]
    assert terminated and report.role == EXPLORE and report.target == 3 and not report.target_reached
    assert not report.hl_end


def test_option_reports_survive_sb3s_info_deepcopy_unchanged():
    import copy

    report = OptionReport("exploit", 0, -1, 8, 1, 4, 0.0, True, False, 3, False, False, 1)
    assert copy.deepcopy({"hacl": report})["hacl"] is report
    with pytest.raises(AttributeError):
        report.reached = False


def test_compute_reward_is_vectorised():
    learner = corridor_learner()
    env, _, _ = corridor_env(learner)
    desired = np.eye(16, dtype=np.float32)[[1, 1, 2]]
    achieved = np.eye(16, dtype=np.float32)[[1, 0, 2]]
    rewards = env.compute_reward(achieved, desired, [{}] * 3)
    assert rewards.tolist() == pytest.approx([2.45, -0.05, 2.45])


def test_wrapper_needs_positions_below_it():
    with pytest.raises(ValueError, match="AgentPositionWrapper"):
        HACLOptionWrapper(GridMazeEnv(), HACLConfig())


def test_standalone_wrapper_seeds_and_updates_its_own_learner():
    env = make_hacl_env(GridMazeEnv(max_episode_steps=100), get_preset("maze15").replace(seed_episodes=5), seed=0)
    assert env.seed_graph() == 500
    macros = env.learner.graph.n_macros
    assert macros > 0 and env.learner.ready
    env.reset(seed=1)
    rng = np.random.default_rng(0)
    for _ in range(3000):
        _, _, terminated, truncated, _ = env.step(int(rng.integers(4)))
        if terminated or truncated:
            env.reset()
    assert env.learner.graph.n_macros > macros  # the walk went past the seeded part of the maze
    assert env.learner.targets.decisions_since_expansion + sum(r.decisions for r in env.learner.targets.history) > 0


# --- conductors ------------------------------------------------------------------------------------
def test_a2c_update_matches_a_hand_computation():
    conductor = TabularConductor(max_targets=3, n_target_contexts=1, learning_rate=0.5, gamma=0.9, entropy=0.0)
    conductor.update([Decision(0, 3, 1, 2, 1.0), Decision(0, 1, 0, 2, 2.0)], bootstrap=0.0)
    # second decision first: R = 2, V = 0 -> advantage 2, probs (0.5, 0.5)
    assert conductor.logits[0, 1, :2].tolist() == pytest.approx([0.5 * 2 * 0.5, -0.5 * 2 * 0.5])
    assert conductor.values[0, 1] == pytest.approx(1.0)
    # first: R = 1 + 0.9 * 2 = 2.8
    assert conductor.logits[0, 3, :2].tolist() == pytest.approx([-0.5 * 2.8 * 0.5, 0.5 * 2.8 * 0.5])
    assert conductor.logits[0, 3, 2] == 0.0  # a masked slot is untouched
    assert conductor.values[0, 3] == pytest.approx(1.4)


def test_entropy_pulls_towards_uniform_and_greedy_acts_on_live_slots():
    conductor = TabularConductor(max_targets=4, n_target_contexts=1, learning_rate=1.0, gamma=0.9, entropy=1.0)
    conductor.logits[0, 0, :3] = [2.0, 0.0, 0.0]
    conductor.values[0, 0] = 0.0
    conductor.update([Decision(0, 0, 1, 3, 0.0)])  # zero advantage: only the entropy term acts
    assert conductor.logits[0, 0, 0] < 2.0
    conductor.logits[0, 0, 3] = 50.0  # not live
    assert conductor.act(0, 0, 3, np.random.default_rng(0), deterministic=True) == 0
    draws = {conductor.act(0, 0, 3, np.random.default_rng(s)) for s in range(100)}
    assert draws <= {0, 1, 2}
    assert {RandomConductor(4, 1, 1.0, 0.9, 0.0).act(0, 0, 3, np.random.default_rng(s)) for s in range(60)} == {0, 1, 2}


def test_learner_expands_on_successful_explore_episodes():
    learner = corridor_learner(n_explore=1, success_window=2, success_threshold=0.5)
    graph = learner.graph
    graph.update(np.array([[7.0, 1.0], [9.0, 1.0], [11.0, 1.0]]))  # more macro-states beyond
    report = OptionReport(
        role=EXPLORE,
        target=3,
        target_macro=3,
        previous=8,
        action=3,
        n_live=4,
        extrinsic=0.0,
        reached=True,
        target_reached=True,
        steps=5,
        hl_end=True,
        hl_terminal=True,
        next_previous=3,
    )
    assert learner.apply_option(0, report) == ()
    assert learner.apply_option(0, report, frames=99) == (5,)
    assert learner.targets.history[-1].frames == 99
    assert learner.conductors[EXPLORE].updates == 2


@pytest.mark.parametrize("terminal", [True, False])
def test_the_conductor_bootstraps_from_the_next_state_only_if_the_high_level_episode_goes_on(terminal):
    import copy

    learner = corridor_learner(n_explore=0)
    conductor = learner.conductors[EXPLOIT]
    conductor.values[:] = 5.0  # a value the update would carry over if it bootstrapped
    expected = copy.deepcopy(conductor)
    start = learner.config.max_targets
    report = OptionReport(
        role=EXPLOIT,
        target=0,
        target_macro=0,
        previous=start,
        action=1,
        n_live=len(learner.targets),
        extrinsic=1.0,
        reached=True,
        target_reached=False,
        steps=3,
        hl_end=True,
        hl_terminal=terminal,
        next_previous=1,
    )
    learner.apply_option(0, report)
    bootstrap = 0.0 if terminal else expected.value(0, 1)
    expected.update([Decision(0, start, 1, len(learner.targets), 1.0)], bootstrap)
    assert np.array_equal(conductor.values, expected.values) and np.array_equal(conductor.logits, expected.logits)


def test_each_conductor_trains_only_on_its_own_roles_decisions():
    """An explore decision still pending when the same env reports an exploit episode's end stays with HC-explore."""
    learner = corridor_learner(n_explore=1)
    common = {"previous": 0, "extrinsic": 0.0, "reached": False, "target_reached": False, "steps": 1, "next_previous": 0}
    explore = OptionReport(
        role=EXPLORE, target=2, target_macro=2, action=1, n_live=3, hl_end=False, hl_terminal=False, **common
    )
    exploit = OptionReport(role=EXPLOIT, target=0, target_macro=0, action=0, n_live=3, hl_end=True, hl_terminal=True, **common)
    learner.apply_option(0, explore)
    learner.apply_option(0, exploit)
    assert learner.conductors[EXPLOIT].updates == 1 and learner.conductors[EXPLORE].updates == 0
    learner.apply_option(0, dataclasses.replace(explore, hl_end=True, hl_terminal=True))
    assert learner.conductors[EXPLORE].updates == 1  # both explore decisions, none of exploit's


# --- config -------------------------------------------------------------------------------------------
def test_presets_follow_table_b4():
    chain, maze15, maze20, mr = (PRESETS[k] for k in ("chain-paper", "maze15-paper", "maze20-paper", "montezuma-paper"))
    assert (chain.delta, chain.initial_targets, chain.expand_count, chain.sample_window, chain.success_threshold) == (
        0,
        2,
        1,
        2,
        0.2,
    )
    assert chain.decision_budget == {"base": 10_000, "factor": 2.0} and chain.n_explore == 4
    assert (maze15.delta, maze15.initial_targets, maze15.expand_count, maze15.success_threshold) == (math.sqrt(2), 6, 3, 0.5)
    assert maze15.decision_budget is None and maze15.n_explore == 2 and maze20.n_explore == 3
    assert (mr.delta, mr.clip_length, mr.expand_count, mr.success_threshold, mr.decision_budget, mr.n_explore) == (
        20,
        30,
        2,
        0.4,
        2500,
        1,
    )
    assert (mr.option_steps, mr.c3) == (300, 0.0)
    for config in (chain, maze15, maze20, mr):
        assert (config.alpha, config.gamma, config.entropy, config.c1, config.c2) == (0.5, 0.99, 0.02, 2.0, 5.0)


def test_ablations_are_flags():
    base = get_preset("maze15")
    assert apply_ablation(base, "noabs").delta == 0.0
    assert apply_ablation(base, "no2hl").n_explore == 0
    assert apply_ablation(base, "random").conductor == "random"
    with pytest.raises(ValueError, match="ablation"):
        apply_ablation(base, "nocl")


@pytest.mark.parametrize(
    "changes, match",
    [
        ({"delta": -1}, "delta"),
        ({"success_threshold": 0}, "success_threshold"),
        ({"max_targets": 1000}, "max_targets"),
        ({"initial_targets": 100}, "initial_targets"),
        ({"goal_encoding": "pixels"}, "goal_encoding"),
        ({"alpha": 0}, "alpha"),
        ({"option_steps": 0}, "option_steps"),
        ({"decision_budget": {"base": 10, "speed": 2}}, "decision_budget"),
        ({"fixed_targets": (0, 1)}, "fixed_graph"),
        ({"no_such_parameter": 1}, "no_such_parameter"),
    ],
)
def test_bad_config_is_rejected_by_name(changes, match):
    with pytest.raises((ValueError, TypeError), match=match):
        HACLConfig().replace(**changes)


@pytest.mark.parametrize("penalize, expected", [(True, 0.5 * (-5 - 0.1) + 0.5 * 1.0), (False, -0.05 + 0.5 * 1.0)])
def test_a_termination_before_the_subgoal_is_a_failure_only_with_penalize_termination(penalize, expected):
    learner = corridor_learner(penalize_termination=penalize)
    force_choice(learner, EXPLOIT, learner.config.max_targets, 0)  # subgoal: back at x = 1
    env, _, _ = corridor_env(learner)
    env.reset(seed=0)
    env.unwrapped._cell = np.array([1, 7])  # teleport next to the goal, inside macro 3's region
    _, reward, terminated, _, info = env.step(DOWN)  # the episode ends on the goal; subgoal not reached
    assert terminated and not info["is_success"]
    assert reward == pytest.approx(expected)


def test_normalised_advantage_step_by_hand():
    conductor = TabularConductor(2, 1, learning_rate=0.5, gamma=0.9, entropy=0.0, normalize_advantage=True)
    conductor.update([Decision(0, 0, 0, 2, 10.0)])
    rms = math.sqrt(0.99 * 1.0 + 0.01 * 100.0)
    assert conductor.advantage_rms == pytest.approx(rms)
    assert conductor.logits[0, 0, :2].tolist() == pytest.approx([0.5 * (10 / rms) * 0.5, -0.5 * (10 / rms) * 0.5])
    assert conductor.values[0, 0] == pytest.approx(5.0)  # the critic learns on the raw return


def test_flat_layout_is_the_dict_in_sorted_key_order_and_its_fast_path_agrees():
    from gymnasium import spaces as gym_spaces

    from sb3_hacl.wrappers.observation import ExecutorObservation, GoalEncoder

    learner = corridor_learner(goal_encoding="relative", goal_scale=0.5)
    encoder = GoalEncoder("relative", 16, 2, 0.5)
    goal_spaces = encoder.spaces()
    position = np.array([2.0, 1.0])
    for task_space, observations in (
        (gym_spaces.Discrete(7), range(7)),
        (gym_spaces.Box(-2.0, 2.0, (3,), dtype=np.float32), [np.array([0.5, -1.0, 2.0], np.float32)]),
    ):
        flat = ExecutorObservation("flat", task_space, goal_spaces)
        as_dict = ExecutorObservation("dict", task_space, goal_spaces)
        # CombinedExtractor concatenates the Dict space's keys in their (sorted) order
        assert list(as_dict.space.spaces) == ["achieved_goal", "desired_goal", "observation"]
        for observation in observations:
            fast = flat.build(observation, encoder, learner, 1, position, 0)
            keyed = as_dict.build(observation, encoder, learner, 1, position, 0)
            expected = np.concatenate(
                [keyed["achieved_goal"], keyed["desired_goal"], gym_spaces.flatten(task_space, observation)]
            ).astype(np.float32)
            assert fast.dtype == np.float32 and np.array_equal(fast, expected)
            assert np.array_equal(flat.make(observation, keyed["desired_goal"], keyed["achieved_goal"]), expected)
            assert flat.space.contains(fast)
    assert keyed["desired_goal"].tolist() == [0.5, 0.0]  # (macro at x = 3) - (agent at x = 2), times 0.5


def test_auto_layout_is_flat_for_vectors_and_dict_for_images():
    from gymnasium import spaces as gym_spaces

    from sb3_hacl.wrappers.observation import resolve_observation_layout

    assert resolve_observation_layout("auto", gym_spaces.Discrete(5)) == "flat"
    assert resolve_observation_layout("auto", gym_spaces.MultiDiscrete([2, 3])) == "flat"
    assert resolve_observation_layout("auto", gym_spaces.Box(0, 1, (4,))) == "flat"
    assert resolve_observation_layout("auto", gym_spaces.Box(0, 255, (84, 84, 1), dtype=np.uint8)) == "dict"
    assert resolve_observation_layout("dict", gym_spaces.Discrete(5)) == "dict"
    with pytest.raises(ValueError, match="observation_layout"):
        HACLConfig(observation_layout="flattened")


def test_the_wrappers_record_their_arguments_in_the_spec():
    env = make_hacl_env(gym.make("HACL/Maze15-v0"), get_preset("maze15").replace(seed_episodes=1), seed=3)
    wrappers = {spec.name: spec.kwargs for spec in env.spec.additional_wrappers}
    assert wrappers["AgentPositionWrapper"] == {"position_fn": None}
    assert wrappers["GraphRecorder"] == {"clip_length": 0, "chunk_size": 256}
    option = wrappers["HACLOptionWrapper"]
    assert (option["role"], option["seed"]) == (EXPLOIT, 3)
    assert HACLConfig.from_dict(option["config"]) == get_preset("maze15").replace(seed_episodes=1)
    assert env.spec.max_episode_steps == 500  # the registered TimeLimit below them
