"""Eq. 2 (HC-explore's reward) and Eq. 6 (the executor's), scalar and vectorised."""

import numpy as np
import pytest

import sb3_hacl  # noqa: F401
from sb3_hacl.rewards import executor_reward, executor_step_reward, explore_reward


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
