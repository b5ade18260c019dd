"""Deprecated: the high level is :mod:`sb3_hacl.high_level` (``HACLLearner`` is :class:`~sb3_hacl.high_level.HighLevel`)."""

import warnings

from sb3_hacl.high_level import EXPLOIT, EXPLORE, HighLevel, active_learner, set_active_learner

HACLLearner = HighLevel

warnings.warn(
    "sb3_hacl.learner is sb3_hacl.high_level now, and HACLLearner is HighLevel; the old names go in a later release",
    DeprecationWarning,
    stacklevel=2,
)

__all__ = ["EXPLOIT", "EXPLORE", "HACLLearner", "HighLevel", "active_learner", "set_active_learner"]
