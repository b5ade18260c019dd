"""
Where the explorers' random walks (``probe_walk``) start, and which cells they visit: a study of
one ``auto`` run, to see whether the walks reach a given region of the maze.

    .venv/bin/python scripts/walk_starts.py --env HACL/Maze20-v0 --seed 5 --frames 100000 \\
        --near 16 4 --out docs/results/long-horizon/maze20-seed5-walk-starts.json

It trains ``HACL(env, seed=seed)`` (no config: ``auto``) for ``--frames`` frames, counting each
walk's start position and every position a walk visits, and reports the final targets with
their positions; ``--near X Y`` also counts the walks that start within 3 cells of that position.
"""

from __future__ import annotations

import argparse
import collections
import json
import time

import numpy as np

from sb3_hacl import HACL
from sb3_hacl.io_utils import atomic_write_text
from sb3_hacl.wrappers import option


def _flags(args: argparse.Namespace) -> list[str]:
    flags = []
    for name, value in vars(args).items():
        if name != "out" and value is not None:
            flags.append(f"--{name} " + (" ".join(map(str, value)) if isinstance(value, list) else str(value)))
    return flags


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="HACL/Maze20-v0")
    parser.add_argument("--seed", type=int, default=5)
    parser.add_argument("--frames", type=int, default=100_000)
    parser.add_argument("--near", type=float, nargs=2, default=None)
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    starts: collections.Counter = collections.Counter()
    visits: collections.Counter = collections.Counter()
    walk = option.HACLOptionWrapper._walk

    def counted_walk(self: option.HACLOptionWrapper, info: dict) -> tuple[bool, bool]:
        starts[tuple(float(v) for v in self._position)] += 1
        step = self.env.step

        def recording_step(action):  # the position wrapper below puts the agent's position in info
            result = step(action)
            visits[tuple(float(v) for v in result[4][option.POSITION_KEY])] += 1
            return result

        self.env.step = recording_step
        try:
            return walk(self, info)
        finally:
            del self.env.step

    option.HACLOptionWrapper._walk = counted_walk
    agent = HACL(args.env, seed=args.seed)
    agent.learn(args.frames)
    learner = agent.learner
    positions = np.asarray(learner.graph.positions)
    result = {
        "env": args.env,
        "seed": args.seed,
        "frames": agent.frames,
        "walk_frames": learner.walk_frames,
        "n_macros": learner.graph.n_macros,
        "targets": [[int(t), positions[t].tolist()] for t in learner.targets.targets],
        "window": [int(t) for t in learner.targets.explore_targets],
        "walk_starts": sorted(([list(k), v] for k, v in starts.items()), key=lambda kv: -kv[1]),
        "walk_visits": sorted(([list(k), v] for k, v in visits.items()), key=lambda kv: -kv[1]),
        "date": time.strftime("%Y-%m-%d %H:%M"),
        "command": "python scripts/walk_starts.py " + " ".join(_flags(args)),
    }
    if args.near is not None:
        near = np.asarray(args.near, dtype=float)
        result["starts_near"] = int(sum(v for k, v in starts.items() if np.abs(np.asarray(k) - near).max() <= 3))
        result["visits_near"] = int(sum(v for k, v in visits.items() if np.abs(np.asarray(k) - near).max() <= 3))
    agent.close()
    text = json.dumps(result, indent=1)
    if args.out:
        atomic_write_text(args.out, text)
    print(json.dumps({k: v for k, v in result.items() if k not in ("walk_starts", "walk_visits")}))
    print("most walk starts:", result["walk_starts"][:10])


if __name__ == "__main__":
    main()
