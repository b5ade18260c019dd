"""Random walks from a reached frontier target (config.probe_walk): Go-Explore's explore step."""

import numpy as np
import pytest
from gymnasium import spaces

import sb3_hacl  # noqa: F401
from sb3_hacl import HACL, StateGraph
from sb3_hacl.agent import HierarchicalAgent
from sb3_hacl.config import HACLConfig
from sb3_hacl.envs import GridMazeEnv
from sb3_hacl.envs.maze import RIGHT
from sb3_hacl.high_level import EXPLORE, HighLevel
from sb3_hacl.wrappers import AgentPositionWrapper, GraphRecorder, HACLOptionWrapper
from sb3_hacl.wrappers.option import REPORT_KEY, WALK_STEPS_KEY, join_chunks, random_action
from sb3_hacl.wrappers.recorder import TRAJECTORY_KEY

CORRIDOR = """
###########
#S.......G#
###########
"""


def test_a_random_action_comes_from_the_generator_and_lies_in_its_space():
    kinds = [
        spaces.Discrete(5, start=2),
        spaces.MultiDiscrete([3, 4], start=[1, -1]),
        spaces.MultiBinary(3),
        spaces.Box(-1.0, 2.0, (2,), dtype=np.float32),
    ]
    for space in kinds:
        first = [random_action(space, np.random.default_rng(7)) for _ in range(3)]
        again = [random_action(space, np.random.default_rng(7)) for _ in range(3)]
        for a, b in zip(first, again, strict=True):
            assert np.array_equal(a, b) and space.contains(a)
        drawn = {str(random_action(space, np.random.default_rng(seed))) for seed in range(20)}
        assert len(drawn) > 1  # not a constant


def test_consecutive_chunks_join_without_repeating_the_shared_position():
    a = (np.array([[0.0], [1.0], [2.0]]), 0)
    b = (np.array([[2.0], [3.0]]), 0)
    c = (np.array([[3.0], [4.0], [5.0]]), 2)
    positions, clip = join_chunks([a, b, c])
    assert positions[:, 0].tolist() == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0] and clip == 2


def explorer(walk: int, limit: int = 60, **overrides):
    graph = StateGraph(1.0, max_macros=32)
    graph.update(np.array([[float(x), 1.0] for x in range(1, 6)]))
    config = HACLConfig(
        delta=1.0,
        max_macros=32,
        max_targets=8,
        initial_targets=5,
        sample_window=1,  # HC-explore's target: the newest, x = 5
        seed_episodes=0,
        planning=True,
        option_steps=10,
        probe_steps=0,
        probe_walk=walk,
        **overrides,
    )
    learner = HighLevel(config, graph)
    learner.targets.initialize(graph)
    env = GraphRecorder(AgentPositionWrapper(GridMazeEnv(layout=CORRIDOR, max_episode_steps=limit)))
    return learner, HACLOptionWrapper(env, config, role=EXPLORE, learner=learner, seed=0)


def walk_to_target(env, learner):
    """Step right until the option that reaches HC-explore's target ends; its info."""
    env.reset(seed=0)
    for _ in range(40):
        _, _, terminated, truncated, info = env.step(RIGHT)
        if REPORT_KEY in info:
            learner.apply_option(0, info[REPORT_KEY])
            if info[REPORT_KEY].target_reached:
                return info
            assert WALK_STEPS_KEY not in info  # only an arrival walks
        if terminated or truncated:
            env.reset()
    raise AssertionError("the explorer never reached its target")


def test_an_explorer_walks_at_random_after_reaching_its_target_and_the_walk_is_reported():
    learner, env = explorer(walk=6)
    info = walk_to_target(env, learner)
    assert info[WALK_STEPS_KEY] == 6  # the corridor's limit is far
    agent = env.unwrapped.agent_position()
    assert np.array_equal(env._position, np.asarray(agent, dtype=float))  # the wrapper is where the walk left it
    assert env._nearest == learner.graph.nearest_index(env._position)
    assert learner.walk_frames == 0  # the callback counts them under SB3 (this wrapper does not own the learner)


def test_a_walk_that_ends_the_episode_reports_its_trajectory_and_the_next_reset_is_real():
    learner, env = explorer(walk=100, limit=8)
    info = walk_to_target(env, learner)
    assert 1 <= info[WALK_STEPS_KEY] < 100  # the step limit cut it
    positions, _ = info[TRAJECTORY_KEY]
    assert len(positions) == 8 + 1  # the whole episode, reset position included, joined in one chunk
    assert "episode" not in info or info["episode"]["l"] == 8
    assert info[REPORT_KEY].hl_end and env._needs_reset


def test_walks_stop_once_a_reward_is_found_unless_asked_to_go_on():
    for after_reward, walks in ((False, False), (True, True)):
        learner, env = explorer(walk=6, walk_after_reward=after_reward)
        learner.best_reward, learner.best_reward_position = 1.0, (9.0, 1.0)
        info = walk_to_target(env, learner)
        assert (WALK_STEPS_KEY in info) == walks


def test_without_walks_nothing_is_walked():
    learner, env = explorer(walk=0)
    info = walk_to_target(env, learner)
    assert WALK_STEPS_KEY not in info


def test_hacl_counts_the_walks_frames_and_stops_at_its_frame_budget():
    agent = HACL("HACL/Maze15-v0", config={"preset": "auto", "probe_walk": 30}, n_envs=2, seed=0, algo_kwargs={"n_steps": 64})
    try:
        agent.learn(12_000)
        walked = agent.learner.walk_frames
        assert walked > 0
        assert agent.frames == agent.learner.seed_frames + agent.model.num_timesteps + walked
        assert 12_000 <= agent.frames < 12_000 + 2 + 30  # stopped at the first vector step past the budget
    finally:
        agent.close()


def test_walk_frames_are_saved_with_the_learner_and_checked(tmp_path):
    learner, _ = explorer(walk=6)
    learner.walk_frames = 1234
    state = learner.state_dict()
    assert HighLevel.from_state_dict(state).walk_frames == 1234
    with pytest.raises(ValueError, match="walk_frames"):
        HighLevel.from_state_dict({**state, "walk_frames": -1})
    assert HighLevel.from_state_dict({k: v for k, v in state.items() if k != "walk_frames"}).walk_frames == 0


def test_a_saved_agent_keeps_its_walk_frames(tmp_path):
    agent = HACL("HACL/Maze15-v0", config={"preset": "auto", "probe_walk": 30}, n_envs=2, seed=0)
    try:
        agent.learner.walk_frames = 77
        agent.save(tmp_path / "agent.zip")
        learner, _ = HierarchicalAgent.load_learner(tmp_path / "agent.zip")
        assert learner.walk_frames == 77
    finally:
        agent.close()


def test_a_negative_walk_is_refused_by_name():
    with pytest.raises(ValueError, match="probe_walk"):
        HACLConfig(probe_walk=-1)
