"""The paper's two reward definitions, vectorised over numpy arrays."""

from __future__ import annotations

from typing import Union

import numpy as np

ArrayLike = Union[float, np.ndarray]


def executor_reward(
    reached: ArrayLike,
    exceeded: ArrayLike,
    extrinsic: ArrayLike,
    alpha: float,
    c2: float,
    c3: float,
) -> ArrayLike:
    """
    Eq. 6: ``alpha * [c2 * 1{reached} - c2 * 1{exceeded} - c3] + (1 - alpha) * clip(r_ex, -c2, c2)``.

    :param reached: the subgoal was reached at this step
    :param exceeded: the option's step limit passed at this step without reaching it
    :param extrinsic: the task's reward for this step
    """
    intrinsic = c2 * np.asarray(reached, dtype=float) - c2 * np.asarray(exceeded, dtype=float) - c3
    result = alpha * intrinsic + (1.0 - alpha) * np.clip(extrinsic, -c2, c2)
    return float(result) if np.ndim(result) == 0 else result


def executor_step_reward(reached: bool, exceeded: bool, extrinsic: float, alpha: float, c2: float, c3: float) -> float:
    """Eq. 6 for one step, in plain Python (the wrappers' per-step path; same values as :func:`executor_reward`)."""
    clipped = min(max(extrinsic, -c2), c2)
    return alpha * (c2 * reached - c2 * exceeded - c3) + (1.0 - alpha) * clipped


def explore_reward(target_reached: ArrayLike, extrinsic_return: ArrayLike, c1: float) -> ArrayLike:
    """Eq. 2: ``c1 * 1{target reached} + R_ex``, per high-level decision of HC-explore."""
    result = c1 * np.asarray(target_reached, dtype=float) + np.asarray(extrinsic_return, dtype=float)
    return float(result) if np.ndim(result) == 0 else result
