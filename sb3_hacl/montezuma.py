"""Deprecated: Montezuma's Revenge is the task adapter :mod:`sb3_hacl.envs.montezuma`; import it from there."""

import warnings

from sb3_hacl.envs.montezuma import *  # noqa: F403
from sb3_hacl.envs.montezuma import __all__  # noqa: F401

warnings.warn(
    "sb3_hacl.montezuma moved to sb3_hacl.envs.montezuma; the old name goes in a later release",
    DeprecationWarning,
    stacklevel=2,
)
