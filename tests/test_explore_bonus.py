"""HACL's explorers' count bonus (``config.explore_bonus``): counted over every env, paid to HC-explore's only."""

import math

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_hacl import HACL
from sb3_hacl.config import HACLConfig
from sb3_hacl.exploration import VecCountBonus
from sb3_hacl.high_level import EXPLORE


class _Still(gym.Env):
    """One cell forever; reward 1; ``info["paid"]`` says whether this env's steps are paid."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (1,))
    action_space = gym.spaces.Discrete(2)

    def __init__(self, paid: bool) -> None:
        self.paid = paid

    def reset(self, *, seed=None, options=None):
        return np.zeros(1, dtype=np.float32), {}

    def step(self, action):
        return np.zeros(1, dtype=np.float32), 1.0, False, False, {"agent_position": np.zeros(2), "paid": self.paid}


def test_a_paid_key_pays_the_flagged_envs_and_counts_them_all():
    venv = VecCountBonus(DummyVecEnv([lambda: _Still(True), lambda: _Still(False)]), beta=0.5, paid_key="paid")
    venv.reset()
    _, reward, _, _ = venv.step(np.array([0, 0]))
    assert reward.tolist() == pytest.approx([1.0 + 0.5, 1.0])  # env 0's visit is the cell's first
    _, reward, _, _ = venv.step(np.array([0, 0]))
    assert reward.tolist() == pytest.approx([1.0 + 0.5 / math.sqrt(3), 1.0])  # env 1's visits counted too
    assert venv.count_of([0.0, 0.0]) == 4


def _agent(**changes):
    config = HACLConfig(**{"seed_episodes": 2, "n_explore": 1, "explore_bonus": 0.5, **changes})
    return HACL("HACL/Maze15-v0", "ppo", config=config, n_envs=3, seed=0, algo_kwargs={"n_steps": 32, "batch_size": 32})


def test_hacl_pays_its_explorers_only_and_counts_every_env():
    agent = _agent()
    try:
        assert isinstance(agent.env, VecCountBonus)
        roles = agent.env.get_attr("role")
        assert roles[0] == EXPLORE and EXPLORE not in roles[1:]
        agent.seed_graph()
        agent.env.reset()
        paid = []
        for _ in range(40):
            agent.env.step(np.array([agent.env.action_space.sample() for _ in range(3)]))
            assert np.all(agent.env.last_bonus[1:] == 0.0)  # HC-exploit's steps earn no bonus
            paid.append(agent.env.last_bonus[0])
        assert min(paid) > 0.0 and max(paid) <= 0.5
        assert sum(agent.env.counts.values()) == 40 * 3
    finally:
        agent.close()


def test_the_counts_travel_with_a_checkpoint(tmp_path):
    agent = _agent()
    agent.learn(1600)
    agent.save_checkpoint(tmp_path / "run.zip")
    restored, _ = HACL.load_checkpoint(tmp_path / "run.zip")
    try:
        assert restored.env.counts == agent.env.counts and sum(agent.env.counts.values()) > 0
    finally:
        agent.close()
        restored.close()


def test_without_it_the_envs_are_not_wrapped_and_bad_values_are_refused_by_name():
    agent = _agent(explore_bonus=0.0)
    assert not isinstance(agent.env, VecCountBonus)
    agent.close()
    with pytest.raises(ValueError, match="explore_bonus"):
        HACLConfig(explore_bonus=-0.1)
    with pytest.raises(ValueError, match="explore_bonus_cell"):
        HACLConfig(explore_bonus_cell=0.0)


def test_the_planners_wanderers_are_paid_too_before_any_reward():
    agent = _agent(planning=True, probe_steps=5)
    try:
        agent.seed_graph()
        agent.env.reset()
        paid = np.zeros(3)
        for _ in range(40):
            agent.env.step(np.array([agent.env.action_space.sample() for _ in range(3)]))
            paid += agent.env.last_bonus > 0
        learners = agent.env.get_attr("learner")  # each env's (no callback runs here to share one)
        assert all(learner.best_reward_position is None for learner in learners)  # no reward: HC-exploit explores
        assert np.all(paid > 0)  # every env was paid at some step
        for learner in learners:  # a reward was found
            learner.best_reward, learner.best_reward_position = 1.0, (13.0, 13.0)
        for _ in range(10):
            agent.env.step(np.array([agent.env.action_space.sample() for _ in range(3)]))
            assert np.all(agent.env.last_bonus[1:] == 0.0)  # HC-exploit exploits now: no bonus
    finally:
        agent.close()
