"""The option wrapper: an option is an episode for the executor, the soft reset, reports, the spec."""

import gymnasium as gym
import numpy as np
import pytest
from conftest import corridor_env, corridor_learner, force_choice

import sb3_hacl  # noqa: F401
from sb3_hacl.config import HACLConfig
from sb3_hacl.envs import GridMazeEnv
from sb3_hacl.envs.maze import DOWN, LEFT, RIGHT, UP
from sb3_hacl.high_level import EXPLOIT, EXPLORE
from sb3_hacl.presets import get_preset
from sb3_hacl.type_aliases import OptionReport
from sb3_hacl.wrappers import HACLOptionWrapper, make_hacl_env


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
    assert env.seed_graph(seed=0) == 500  # seeded: with fresh entropy the walks could cover all the later steps reach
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


@pytest.mark.parametrize("option_steps", [40, 10])
def test_terminal_step_cost_charges_the_steps_a_terminated_option_had_left(option_steps):
    learner = corridor_learner(terminal_step_cost=True, option_steps=option_steps)
    force_choice(learner, EXPLOIT, learner.config.max_targets, 0)  # subgoal: back at x = 1
    env, _, _ = corridor_env(learner)
    env.reset(seed=0)
    env.unwrapped._cell = np.array([1, 7])
    _, reward, terminated, _, _ = env.step(DOWN)  # terminated after 1 of option_steps steps
    left = option_steps - 1
    assert terminated
    assert reward == pytest.approx(0.5 * (-5 - 0.1 - 0.1 * left) + 0.5 * 1.0)


def test_terminal_step_cost_needs_penalize_termination():
    with pytest.raises(ValueError, match="terminal_step_cost=True needs penalize_termination=True"):
        HACLConfig(terminal_step_cost=True, penalize_termination=False)
    with pytest.raises(TypeError, match="terminal_step_cost must be True or False"):
        HACLConfig(terminal_step_cost=1)


def test_the_wrappers_record_their_arguments_in_the_spec():
    env = make_hacl_env(gym.make("HACL/Maze15-v0"), get_preset("maze15").replace(seed_episodes=1), seed=3)
    wrappers = {spec.name: spec.kwargs for spec in env.spec.additional_wrappers}
    assert wrappers["AgentPositionWrapper"] == {"position_fn": None}
    assert wrappers["GraphRecorder"] == {"clip_length": 0, "chunk_size": 256}
    option = wrappers["HACLOptionWrapper"]
    assert (option["role"], option["seed"]) == (EXPLOIT, 3)
    assert HACLConfig.from_dict(option["config"]) == get_preset("maze15").replace(seed_episodes=1)
    assert env.spec.max_episode_steps == 500  # the registered TimeLimit below them


def test_a_callable_position_fn_is_named_in_the_spec_so_subprocess_envs_can_send_it():
    import pickle

    from sb3_hacl.wrappers import AgentPositionWrapper

    env = AgentPositionWrapper(gym.make("HACL/Maze15-v0"), position_fn=lambda env: env.unwrapped.agent_position())
    (spec,) = [w for w in env.spec.additional_wrappers if w.name == "AgentPositionWrapper"]
    assert spec.kwargs["position_fn"].endswith(
        ":test_a_callable_position_fn_is_named_in_the_spec_so_subprocess_envs_can_send_it.<locals>.<lambda>"
    )
    assert pickle.loads(pickle.dumps(env.spec)).additional_wrappers[-1].kwargs == spec.kwargs


@pytest.mark.parametrize("encoding", ["onehot", "absolute"])
def test_her_recomputes_the_reward_the_wrapper_paid(encoding):
    """compute_reward on a step's own goals gives that step's reward (no extrinsic reward before the goal)."""
    learner = corridor_learner(goal_encoding=encoding)
    force_choice(learner, EXPLOIT, learner.config.max_targets, 3)
    env, _, _ = corridor_env(learner)
    env.reset(seed=0)
    paid, goals = [], []
    for _ in range(6):
        obs, reward, terminated, _, _ = env.step(RIGHT)
        paid.append(reward)
        goals.append((obs["achieved_goal"], obs["desired_goal"]))
    assert terminated  # x = 7: macro-state 3 reached at the last step
    achieved, desired = (np.stack(column) for column in zip(*goals, strict=True))
    assert env.compute_reward(achieved, desired, [{}] * 6).tolist() == pytest.approx(paid)


@pytest.mark.parametrize("on_arrival", [True, False])
def test_with_exploit_on_arrival_an_explorer_hands_the_rest_of_its_episode_to_hc_exploit(on_arrival):
    learner = corridor_learner(sample_window=1, n_explore=1, exploit_on_arrival=on_arrival)
    start = learner.config.max_targets
    force_choice(learner, EXPLORE, start, 3)  # the target is slot 3 (the newest): head straight there
    force_choice(learner, EXPLORE, 3, 2)
    force_choice(learner, EXPLOIT, 3, 2)
    env, counter, _ = corridor_env(learner, role=EXPLORE)
    env.reset(seed=0)
    for _ in range(6):
        _, _, terminated, _, info = env.step(RIGHT)
    arrival = info["hacl"]
    assert terminated and arrival.role == EXPLORE and arrival.target_reached and arrival.next_previous == 3
    obs, _ = env.reset()
    assert counter.resets == 1 and obs["desired_goal"].argmax() == 2  # soft: on from x = 7, back towards x = 5
    _, _, terminated, _, info = env.step(LEFT)  # x = 6: nearest is macro 2 (a tie goes low)
    report = info["hacl"]
    assert terminated and report.previous == 3 and report.action == 2
    if on_arrival:  # HC-exploit's decision: no target, and it counts for no curriculum attempt
        assert report.role == EXPLOIT and report.target == 0 and report.target_macro == -1 and not report.target_reached
    else:  # HC-explore drew its next target (slot 3 again) and decided towards slot 2
        assert report.role == EXPLORE and report.target == 3


def test_progress_reward_pays_each_step_by_the_distance_it_covers_to_the_subgoal():
    learner = corridor_learner(goal_encoding="relative", progress_reward=0.1)
    force_choice(learner, EXPLOIT, learner.config.max_targets, 3)  # from START: subgoal at x = 7
    env, _, _ = corridor_env(learner)
    env.reset(seed=0)
    assert env.unwrapped.agent_position().tolist() == [1.0, 1.0]
    _, reward, *_ = env.step(RIGHT)  # x = 2: one nearer, the step cost refunded
    assert reward == pytest.approx(0.5 * (-0.1 + 0.1 * 1.0))
    _, reward, *_ = env.step(LEFT)  # back at x = 1: one farther, the step cost twice
    assert reward == pytest.approx(0.5 * (-0.1 - 0.1 * 1.0))
    _, reward, *_ = env.step(UP)  # into the wall: no nearer, the step cost alone
    assert reward == pytest.approx(0.5 * -0.1)


def test_progress_reward_is_off_by_default_and_checked():
    learner = corridor_learner(goal_encoding="relative")
    force_choice(learner, EXPLOIT, learner.config.max_targets, 3)
    env, _, _ = corridor_env(learner)
    env.reset(seed=0)
    _, reward, *_ = env.step(RIGHT)
    assert reward == pytest.approx(0.5 * -0.1)
    with pytest.raises(ValueError, match=r"progress_reward=0\.1 needs a subgoal position"):
        HACLConfig(progress_reward=0.1, goal_encoding="onehot")
    with pytest.raises(ValueError, match=r"0\.0 <= progress_reward"):
        HACLConfig(progress_reward=-0.1)


def test_progress_reward_is_refused_with_her():
    from stable_baselines3 import HerReplayBuffer

    from sb3_hacl import HACL

    config = get_preset("maze15").replace(progress_reward=0.1, seed_episodes=1)
    with pytest.raises(ValueError, match=r"progress_reward=0\.1: HerReplayBuffer's relabelling cannot recompute it"):
        HACL("HACL/Maze15-v0", algo="dqn", config=config, n_envs=2, algo_kwargs={"replay_buffer_class": HerReplayBuffer})


@pytest.mark.parametrize("terminal_timeout", [False, True])
def test_terminal_timeout_makes_an_exceeded_option_terminated_not_truncated(terminal_timeout):
    learner = corridor_learner(option_steps=3, terminal_timeout=terminal_timeout)
    start = learner.config.max_targets
    force_choice(learner, EXPLOIT, start, 3)
    env, _, _ = corridor_env(learner)
    env.reset(seed=0)
    results = [env.step(LEFT) for _ in range(3)]  # bump into the wall 3 times
    flags = [(r[2], r[3]) for r in results]
    assert flags[:2] == [(False, False)] * 2
    assert flags[2] == ((True, False) if terminal_timeout else (False, True))
    assert results[-1][1] == pytest.approx(-2.55)  # the same penalty: only SB3's bootstrap changes
    assert results[-1][4]["hacl"].next_previous == start and not results[-1][4]["is_success"]
    with pytest.raises(TypeError, match="terminal_timeout must be True or False"):
        HACLConfig(terminal_timeout=1)
