import os

import pytest
from hypothesis import HealthCheck, settings

from sb3_hacl import HACL
from sb3_hacl.config import get_preset

settings.register_profile("ci", max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("dev", max_examples=200, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


@pytest.fixture
def by_hand():
    """``by_hand(policy, env, n_episodes, seed)``: see :func:`rollout_by_hand`."""
    return rollout_by_hand


def rollout_by_hand(policy, env, n_episodes, seed):
    """Returns and lengths of ``n_episodes`` greedy episodes stepped one by one, the option state carried by hand."""
    returns, lengths = [], []
    obs, _ = env.reset(seed=seed)
    for _ in range(n_episodes):
        state, total, steps, done = None, 0.0, 0, False
        while not done:
            action, state = policy.predict(obs, state, deterministic=True)
            obs, reward, terminated, truncated, _ = env.step(action)
            total, steps, done = total + float(reward), steps + 1, terminated or truncated
        returns.append(total)
        lengths.append(steps)
        obs, _ = env.reset()
    return returns, lengths


#: config changes that make a test run cheap: a few seeding walks, frequent syncs
FAST = {"seed_episodes": 10, "sync_interval": 32}


def tiny_ppo(n_envs=3):
    """PPO settings for smoke runs: 32 steps per env and one epoch over one full mini-batch (no truncated batch)."""
    return {"n_steps": 32, "batch_size": 32 * n_envs, "n_epochs": 1}


def small_hacl(*, env="HACL/Maze15-v0", algo="ppo", n_envs=3, vec_env="dummy", seed=0, **config_changes):
    """A cheap HACL run: the task's preset with one HC-explore env and :data:`FAST`, tiny executor settings."""
    config = get_preset("maze15" if "Maze" in env else "chain").replace(n_explore=1, **{**FAST, **config_changes})
    algo_kwargs = {"ppo": tiny_ppo(n_envs), "a2c": {"n_steps": 5}, "dqn": {"learning_starts": 200, "buffer_size": 5000}}[algo]
    return HACL(env, algo=algo, config=config, n_envs=n_envs, vec_env=vec_env, seed=seed, algo_kwargs=algo_kwargs)
