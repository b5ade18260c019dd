"""sb3-hacl: Hierarchical Automatic Curriculum Learning (Jiang, Jin, Zhang 2019) for stable-baselines3."""

from sb3_hacl import envs  # noqa: F401  (registers the HACL/* gymnasium ids)
from sb3_hacl._version import package_version
from sb3_hacl.agent import HierarchicalAgent, OptionStates
from sb3_hacl.callbacks import HACLCallback
from sb3_hacl.config import HACLConfig
from sb3_hacl.curriculum import ExponentialBudget, TargetSet, expand_targets
from sb3_hacl.graph import StateGraph
from sb3_hacl.hacl import HACL
from sb3_hacl.presets import get_preset
from sb3_hacl.wrappers.evaluation import make_eval_env

__version__ = package_version()

__all__ = [
    "HACL",
    "ExponentialBudget",
    "HACLCallback",
    "HACLConfig",
    "HierarchicalAgent",
    "OptionStates",
    "StateGraph",
    "TargetSet",
    "__version__",
    "expand_targets",
    "get_preset",
    "make_eval_env",
]
