"""End-to-end learning checks (minutes each): run with `bash scripts/test.sh -m slow`."""

import gymnasium as gym
import pytest

import sb3_hacl  # noqa: F401
from sb3_hacl.evaluation import SolvedCallback, is_solved
from sb3_hacl.hacl import HACL

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("env_id", ["HACL/Maze15-v0", "HACL/StochasticChain-v0"])
def test_hacl_ppo_reaches_the_optimal_policy_within_2m_frames(env_id):
    agent = HACL(env_id, algo="ppo", seed=10)  # the first seed held out from tuning
    solved = SolvedCallback(agent.callback, gym.make(env_id), check_freq=2000)
    agent.learn(2_000_000, callback=solved)
    assert solved.solved_at is not None and solved.solved_at <= 2_000_000
    assert is_solved(agent.policy(), gym.make(env_id)).optimal
    agent.close()
