"""
Where a maze run's graph loses the goal's shortest path, and how far that is from the targets
HC-explore draws (the window): the measurement behind docs/long-horizon.md's stalled 40x40 run.

    .venv/bin/python scripts/path_exit.py docs/results/bench/long-maze40-s9003/hacl-auto/seed0.json \\
        --out docs/results/long-horizon/long-maze40-s9003-seed0-path-exit.json

Reads the finished bench cell (its final targets) and the graph saved beside it, and the task's
layout from ``sb3_hacl_bench.tasks.TASKS``; a cell is covered when a macro-state lies within the
run's ``delta``. Positions are (column, row).
"""

from __future__ import annotations

import argparse
import collections
import json
import os

import numpy as np

from sb3_hacl.io_utils import atomic_write_text
from sb3_hacl_bench.tasks import TASKS


def _distances(free: set, source: tuple) -> dict:
    distance = {source: 0}
    queue = collections.deque([source])
    while queue:
        cell = queue.popleft()
        for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            nxt = (cell[0] + dx, cell[1] + dy)
            if nxt in free and nxt not in distance:
                distance[nxt] = distance[cell] + 1
                queue.append(nxt)
    return distance


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("cell")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    with open(args.cell) as handle:
        cell = json.load(handle)
    rows = TASKS[cell["task"]].env_kwargs["layout"].split("\n")
    cells = {(c, r): ch for r, line in enumerate(rows) for c, ch in enumerate(line)}
    free = {p for p, ch in cells.items() if ch != "#"}
    start = next(p for p, ch in cells.items() if ch == "S")
    goal = next(p for p, ch in cells.items() if ch == "G")
    positions = np.load(os.path.splitext(args.cell)[0] + ".graph.npz")["positions"]
    delta = float(cell["config"]["delta"])
    from_start, from_goal = _distances(free, start), _distances(free, goal)
    length = from_start[goal]
    path = sorted((p for p in free if from_start[p] + from_goal[p] == length), key=lambda p: from_start[p])
    uncovered = [p for p in path if np.linalg.norm(positions - np.asarray(p, float), axis=1).min() > delta + 1e-9]
    exit_cell = uncovered[0] if uncovered else None
    window = cell["final"]["targets"][-int(cell["config"]["sample_window"]) :]
    result = {
        "cell": args.cell,
        "goal_distance": length,
        "path_exit": list(exit_cell) if exit_cell else None,
        "path_exit_distance": from_start[exit_cell] if exit_cell else None,
        "window": [
            {
                "target": int(t),
                "position": positions[t].astype(int).tolist(),
                "from_start": from_start.get(tuple(int(v) for v in positions[t])),
                "to_path_exit": _distances(free, tuple(int(v) for v in positions[t])).get(exit_cell) if exit_cell else None,
            }
            for t in window
        ],
        "command": f"python scripts/path_exit.py {args.cell}",
    }
    text = json.dumps(result, indent=1)
    if args.out:
        atomic_write_text(args.out, text)
    print(text)


if __name__ == "__main__":
    main()
