import os

import pytest
from hypothesis import HealthCheck, settings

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
