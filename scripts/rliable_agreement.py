"""
Do the benchmark's statistics from rliable agree with the scipy ones they replaced?

For every (task, method) cell group of the committed benchmark (``docs/results/bench``), this
computes the IQM of frames to solve and its 95% percentile-bootstrap interval both ways: with
rliable (``sb3_hacl_bench.report``, what the report now uses) and with the scipy code the report
used before (``scipy.stats.trim_mean`` and ``scipy.stats.bootstrap``, 2,000 resamples, kept here as
the reference). The IQMs must be equal. The intervals come from two bootstraps with different
random streams, so they may differ by the bootstrap's own precision: that precision is measured as
the spread of scipy's bounds over five bootstrap seeds, and each rliable bound must lie within it
(or within 1% of the bound, where the five seeds agree exactly). As seed 0 of one bootstrap can
fall just outside five seeds of the other, the ranges of each bound over five seeds of both are
compared too: they must overlap. Unsolved runs count as never (infinite) in both.

    python scripts/rliable_agreement.py --out docs/results/bench/rliable-agreement.json
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
import warnings
from typing import Any

import numpy as np

_NEVER = 1e150
SEEDS = range(5)


def scipy_iqm(values: np.ndarray) -> float:
    from scipy.stats import trim_mean

    return float(trim_mean(np.asarray(values, dtype=float), 0.25))


def scipy_interval(values: np.ndarray, seed: int) -> tuple[float, float]:
    """The report's interval before rliable: scipy's percentile bootstrap of the trimmed mean."""
    from scipy.stats import bootstrap

    finite = np.where(np.isinf(values), _NEVER, values)
    result = bootstrap(
        (finite,),
        scipy_iqm,
        n_resamples=2000,
        confidence_level=0.95,
        method="percentile",
        random_state=np.random.default_rng(seed),
        vectorized=False,
    )
    low, high = float(result.confidence_interval.low), float(result.confidence_interval.high)
    cap = _NEVER / (2 * len(values))
    return (math.inf if low > cap else low, math.inf if high > cap else high)


def _within(value: float, references: list[float]) -> bool:
    if math.isinf(value) or any(math.isinf(r) for r in references):
        return math.isinf(value) == all(math.isinf(r) for r in references) or min(references) <= value <= max(references)
    low, high = min(references), max(references)
    slack = 0.01 * abs(value) if low == high else 0.0
    return low - slack <= value <= high + slack


def _overlap(first: list[float], second: list[float]) -> bool:
    """Whether two ``[min, max]`` ranges of a bound over bootstrap seeds overlap (infinite ends included)."""
    return first[0] <= second[1] and second[0] <= first[1]


def compare(folder: str) -> dict[str, Any]:
    from sb3_hacl_bench.comparison import _frames
    from sb3_hacl_bench.report import load_results
    from sb3_hacl_bench.stats import interquartile_mean, iqm_interval

    cells = []
    for (task, method), results in sorted(load_results(folder).items()):
        frames = _frames(results)
        if len(frames) < 2:
            continue
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # trimmed means of huge numbers
            reference = [scipy_interval(frames, seed) for seed in SEEDS]
        low, high = iqm_interval(frames)
        ours = [iqm_interval(frames, seed) for seed in SEEDS]
        row = {
            "task": task,
            "method": method,
            "runs": len(frames),
            "solved": int(np.isfinite(frames).sum()),
            "iqm_rliable": interquartile_mean(frames),
            "iqm_scipy": scipy_iqm(frames),
            "ci_rliable": [low, high],
            "ci_scipy_seed0": list(reference[0]),
            "ci_scipy_low_range": [min(r[0] for r in reference), max(r[0] for r in reference)],
            "ci_scipy_high_range": [min(r[1] for r in reference), max(r[1] for r in reference)],
            "ci_rliable_low_range": [min(r[0] for r in ours), max(r[0] for r in ours)],
            "ci_rliable_high_range": [min(r[1] for r in ours), max(r[1] for r in ours)],
        }
        row["iqm_equal"] = row["iqm_rliable"] == row["iqm_scipy"] or (
            math.isinf(row["iqm_rliable"]) and math.isinf(row["iqm_scipy"])
        )
        row["ci_within_precision"] = _within(low, [r[0] for r in reference]) and _within(high, [r[1] for r in reference])
        row["ranges_overlap"] = all(
            _overlap(row[f"ci_rliable_{end}_range"], row[f"ci_scipy_{end}_range"]) for end in ("low", "high")
        )
        cells.append(row)
    return {
        "cells": cells,
        "groups": len(cells),
        "iqm_equal": sum(row["iqm_equal"] for row in cells),
        "ci_within_precision": sum(row["ci_within_precision"] for row in cells),
        "outside": [f"{row['task']}/{row['method']}" for row in cells if not row["ci_within_precision"]],
        "ranges_overlap": sum(row["ranges_overlap"] for row in cells),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--results", default="docs/results/bench")
    parser.add_argument("--out", default="docs/results/bench/rliable-agreement.json")
    args = parser.parse_args()
    start = time.time()
    result = compare(args.results)
    result["command"] = "python scripts/rliable_agreement.py " + " ".join(sys.argv[1:])
    result["machine"] = {"platform": platform.platform(), "cpus": os.cpu_count(), "python": platform.python_version()}
    result["seconds"] = round(time.time() - start, 1)
    result["date"] = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    with open(args.out, "w") as stream:
        json.dump(result, stream, indent=1)
        stream.write("\n")
    print(
        f"{result['groups']} cell groups: IQM equal in {result['iqm_equal']}, rliable's interval within "
        f"the bootstrap's precision in {result['ci_within_precision']} (outside: {result['outside']}); "
        f"the bounds' ranges over {len(SEEDS)} seeds overlap in {result['ranges_overlap']}"
    )
    return 0 if result["iqm_equal"] == result["groups"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
