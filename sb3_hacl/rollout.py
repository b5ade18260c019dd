"""
The one place sb3-hacl reaches into an SB3 algorithm's private state.

SB3 has no public call that makes the next rollout start from observations the caller produced
(its ``learn`` resets the envs once, at the start, and keeps the last observations in
``_last_obs``). HACL needs it after the graph's seeding walks have reset the envs, and the RND
baseline after its random warm-up steps: :func:`continue_rollout_from` sets those attributes, and
nothing else in the package touches them.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm


def continue_rollout_from(model: BaseAlgorithm, observations: Any, episode_starts: Any) -> None:
    """
    Make ``model``'s next rollout start from ``observations`` (as ``VecEnv.reset`` or ``step``
    returned them), with ``episode_starts`` marking the envs that begin a new episode there; under a
    ``VecNormalize`` its unnormalised observations are taken as well, as SB3's own rollout does.
    """
    model._last_obs = observations  # type: ignore[assignment]
    model._last_episode_starts = np.asarray(episode_starts, dtype=bool)  # type: ignore[assignment]
    vec_normalize = getattr(model, "_vec_normalize_env", None)
    if vec_normalize is not None:
        model._last_original_obs = vec_normalize.get_original_obs()


__all__ = ["continue_rollout_from"]
