"""
Behaviour unchanged, bit for bit: rerun the committed repeatability runs with today's code and
compare them with their committed summaries (docs/results/repeatability/): the frames to the
first optimal check and the whole curriculum history (every stage's targets, decisions, attempts,
success rate and frames) must be identical.

    .venv/bin/python scripts/repeatability_check.py            # Maze15 seed 0, maze15-plan (38,500); chain seed 13 (96,394)
    .venv/bin/python scripts/repeatability_check.py chain      # only the runs whose name has "chain"

Exit status 0 if every run matches. About a minute on 2 cores. The library versions the
summaries were checked with are in docs/results/repeatability/environment.json: a run repeats
bit for bit on one set of versions, and another set can send it down another path.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
COMMITTED = os.path.join(ROOT, "docs", "results", "repeatability")
#: name -> the train arguments of the committed run (docs/results.md, "Repeatable"); each names the
#: preset its summary records, since with no --preset train now uses auto
RUNS = {
    "maze15-plan-seed0": ["--env", "HACL/Maze15-v0", "--preset", "maze15-plan", "--seed", "0"],
    "chain-seed13": ["--env", "HACL/StochasticChain-v0", "--preset", "chain", "--seed", "13", "--eval-episodes", "1000"],
}
COMMON = ["--timesteps", "2000000", "--stop-on-solve", "--rule", "first-optimal", "--threads", "1"]


def _same(a: object, b: object) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return a == b


def check(name: str, args: list[str]) -> bool:
    with open(os.path.join(COMMITTED, f"{name}-summary.json")) as handle:
        committed = json.load(handle)
    with tempfile.TemporaryDirectory() as out:
        command = [sys.executable, "-m", "sb3_hacl.cli", "train", *args, *COMMON, "--out", out]
        subprocess.run(command, cwd=ROOT, check=True, stdout=subprocess.DEVNULL)
        with open(os.path.join(out, "summary.json")) as handle:
            rerun = json.load(handle)
    if rerun.get("preset") != committed.get("preset"):
        raise SystemExit(f"{name}: rerun with preset {rerun.get('preset')!r}, committed with {committed.get('preset')!r}")
    keys = ("solved_at_frames", "seed_frames", "curriculum")
    different = [key for key in keys if not _same(committed[key], rerun[key])]
    verdict = "SAME" if not different else "DIFFERENT " + ", ".join(different)
    print(f"{verdict}  {name}: solved at {rerun['solved_at_frames']:,} (committed {committed['solved_at_frames']:,})")
    return not different


def main(only: str = "") -> int:
    results = [check(name, args) for name, args in RUNS.items() if only in name]
    return 0 if results and all(results) else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else ""))
