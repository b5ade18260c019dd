"""sb3-hacl: Hierarchical Automatic Curriculum Learning (Jiang, Jin, Zhang 2019) for stable-baselines3."""

from importlib import resources

from sb3_hacl import envs  # noqa: F401  (registers the HACL/* gymnasium ids)
from sb3_hacl.curriculum import ExponentialBudget, TargetSet, expand_targets
from sb3_hacl.graph import StateGraph

__version__ = resources.files("sb3_hacl").joinpath("version.txt").read_text().strip()

__all__ = ["ExponentialBudget", "StateGraph", "TargetSet", "__version__", "expand_targets"]
