"""What ``sb3-hacl upgrade`` does: rewrite format-1 agent files as format 2."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import IO

from sb3_hacl.agent import HierarchicalAgent
from sb3_hacl.io_utils import atomic_write


def upgrade_command(args: argparse.Namespace) -> int:
    """Rewrite format-1 agent files as format 2, after checking that the new file acts the same."""
    import io

    for path in args.paths:
        old = HierarchicalAgent.load(path, trust=True)
        stream = io.BytesIO()
        old.save(stream)
        new = HierarchicalAgent.load(io.BytesIO(stream.getvalue()))
        compared = _compare_actions(old, new)
        atomic_write(path, _writer(stream.getvalue()))
        print(f"{path}: format 2 written; the same greedy actions on {compared} observations")
    return 0


def _writer(data: bytes) -> Callable[[IO[bytes]], object]:
    return lambda out: out.write(data)


def _compare_actions(old: HierarchicalAgent, new: HierarchicalAgent, n: int = 200) -> int:
    """Greedy actions of both on ``n`` sampled task observations and graph positions; raises if any differ."""
    import numpy as np

    rng = np.random.default_rng(0)
    space = old.task_observation_space
    space.seed(0)
    positions = old.graph.positions
    observations = {
        "observation": np.stack([space.sample() for _ in range(n)]),
        "agent_position": positions[rng.integers(len(positions), size=n)],
    }
    first, _ = old.predict(observations)
    second, _ = new.predict(observations)
    if not np.array_equal(first, second):
        raise SystemExit("sb3-hacl: the rewritten agent acts differently; the file is left as it was")
    return n
