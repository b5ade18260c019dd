"""
Deprecated: the CLI handlers are :mod:`sb3_hacl.cli.train`, and ``evaluate_agent`` is
:func:`sb3_hacl.evaluation.evaluate_agent`.
"""

import warnings

from sb3_hacl.cli.evaluate import evaluate_command
from sb3_hacl.cli.train import parse_overrides, train_command
from sb3_hacl.evaluation import evaluate_agent

warnings.warn(
    "sb3_hacl.training moved to sb3_hacl.cli.train (and evaluate_agent to sb3_hacl.evaluation); "
    "the old name goes in a later release",
    DeprecationWarning,
    stacklevel=2,
)

__all__ = ["evaluate_agent", "evaluate_command", "parse_overrides", "train_command"]
