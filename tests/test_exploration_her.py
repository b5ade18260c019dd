"""The goal-env view of a task, for SB3's HerReplayBuffer."""

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import DQN, HerReplayBuffer
from stable_baselines3.common.env_util import make_vec_env

import sb3_hacl  # noqa: F401
from sb3_hacl.envs.maze import LEFT, RIGHT
from sb3_hacl.exploration import GoalPositionEnv


def test_observations_rewards_and_the_task_goal():
    env = GoalPositionEnv(gym.make("HACL/Maze15-v0"))
    obs, _ = env.reset(seed=0)
    assert obs["achieved_goal"].tolist() == [1.0, 1.0]  # the start cell (x, y)
    assert obs["desired_goal"].tolist() == env.unwrapped.goal_position().tolist()
    obs, reward, terminated, _, info = env.step(RIGHT)
    assert obs["achieved_goal"].tolist() == [2.0, 1.0] and reward == -1.0 and not terminated
    assert info["is_success"] is False and info["task_reward"] == 0.0
    relabelled = env.compute_reward(np.array([[2.0, 1.0], [3.0, 1.0]]), np.array([[2.0, 1.0], [2.0, 1.0]]), [{}, {}])
    assert relabelled.tolist() == [0.0, -1.0]


def test_reaching_the_goal_pays_zero_and_ends_the_episode():
    layout = "#####\n#S.G#\n#####\n"
    env = GoalPositionEnv(gym.make("HACL/Maze15-v0", layout=layout))
    env.reset(seed=0)
    env.step(RIGHT)
    _, reward, terminated, _, info = env.step(RIGHT)
    assert reward == 0.0 and terminated and info["is_success"] and info["task_reward"] == 1.0
    env.reset()
    _, reward, _, _, _ = env.step(LEFT)  # a bump: still not there
    assert reward == -1.0


def test_dqn_with_her_trains_on_it():
    venv = make_vec_env("HACL/Maze15-v0", n_envs=2, seed=0, wrapper_class=GoalPositionEnv)
    model = DQN(
        "MultiInputPolicy",
        venv,
        learning_starts=1100,
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs={"n_sampled_goal": 4, "goal_selection_strategy": "future"},
        seed=0,
    )
    model.learn(1400)
    assert model.replay_buffer.size() > 0


def test_a_task_without_a_goal_position_needs_one_given():
    with pytest.raises(ValueError, match="goal_position"):
        GoalPositionEnv(gym.make("HACL/StochasticChain-v0"))
    env = GoalPositionEnv(gym.make("HACL/StochasticChain-v0"), goal=np.array([0.0]))
    obs, _ = env.reset(seed=0)
    assert obs["achieved_goal"].tolist() == [1.0]
    with pytest.raises(ValueError, match="goal"):
        GoalPositionEnv(gym.make("HACL/Maze15-v0"), goal=np.array([np.nan, 1.0]))
