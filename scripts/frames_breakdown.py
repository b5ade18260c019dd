"""
Where HACL's frames go, per tuning configuration (docs/results/tuning/hacl-frames.jsonl): the
seeding walks, the curriculum up to its last expansion, and the rest up to the first optimal
check; medians over the tuning seeds, unsolved runs left out of the phase medians.

    python scripts/frames_breakdown.py [LOG] > docs/results/tuning/frames-breakdown.md
"""

import json
import sys
from collections import defaultdict

import numpy as np


def main() -> None:
    path = sys.argv[1] if len(sys.argv) > 1 else "docs/results/tuning/hacl-frames.jsonl"
    runs = defaultdict(list)
    with open(path) as stream:
        for line in stream:
            record = json.loads(line)
            runs[(record["env"].split("/")[1], record["name"])].append(record)
    columns = ["task", "configuration", "runs", "solved", "frames to solve (median)", "seeding"]
    columns += ["curriculum (to the last expansion)", "after it, to the first optimal check", "lost solves"]
    print("| " + " | ".join(columns) + " |")
    print("|" + "---|" * len(columns))
    for (env, name), records in sorted(runs.items()):
        solved = [r for r in records if r["solved_at"] is not None]
        frames = [r["solved_at"] if r["solved_at"] is not None else np.inf for r in records]
        reached = [r for r in records if r["first_optimal"] is not None]
        seeding = [r["seed_frames"] for r in records]
        curriculum = [r["stages"][-1][2] - r["seed_frames"] for r in reached]
        after = [r["first_optimal"] - r["stages"][-1][2] for r in reached]
        lost = sum(len(r["lost"]) for r in records)

        def k(values):
            if not len(values):
                return "-"
            median = np.median(values)
            return "never" if not np.isfinite(median) else f"{median / 1e3:.0f}k"

        cells = [env, name, len(records), len(solved), k(frames), k(seeding), k(curriculum), k(after), lost]
        print("| " + " | ".join(str(c) for c in cells) + " |")


if __name__ == "__main__":
    main()
