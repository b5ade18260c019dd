"""
The baselines' tuning sweeps: which setting of each baseline solves fastest, read from the cells
that ``scripts/sweep_baselines.sh`` writes (one folder per setting, ``method@name=value``).

    python -m sb3_hacl_bench.sweep docs/results/sweeps     # writes summary.md and summary.json there

A setting's score is the median over all its runs (every task, every tuning seed) of the frames
to a solve that stayed solved, unsolved runs counting as never; the best setting of a method has
the lowest score, then the most solved runs. Those settings are :data:`~sb3_hacl_bench.methods.BASELINE_DEFAULTS`.
"""

from __future__ import annotations

import json
import os
import sys
from collections import defaultdict
from typing import Any

import numpy as np

from sb3_hacl.io_utils import atomic_write_text
from sb3_hacl_bench.cells import load_cell_result


def load_sweep(folder: str) -> dict[tuple[str, str], list[dict[str, Any]]]:
    """``(method, setting) -> results``, setting as ``name=value,...``, over all tasks under ``folder``."""
    grouped: dict[tuple[str, str], list[dict[str, Any]]] = defaultdict(list)
    for task in sorted(os.listdir(folder)) if os.path.isdir(folder) else []:
        task_folder = os.path.join(folder, task)
        if not os.path.isdir(task_folder):
            continue
        for name in sorted(os.listdir(task_folder)):
            method, _, setting = name.partition("@")
            for seed_file in sorted(os.listdir(os.path.join(task_folder, name))):
                result = load_cell_result(os.path.join(task_folder, name, seed_file)) if seed_file.endswith(".json") else None
                if result is not None:
                    grouped[(method, setting)].append(result)
    return grouped


def _frames(results: list[dict[str, Any]]) -> np.ndarray:
    return np.array([np.inf if r["frames_to_solve"] is None else float(r["frames_to_solve"]) for r in results])


def sweep_rows(grouped: dict[tuple[str, str], list[dict[str, Any]]]) -> list[dict[str, Any]]:
    """One row per (method, setting): per-task medians, the overall score, and whether it is the method's best."""
    rows: list[dict[str, Any]] = []
    for (method, setting), results in sorted(grouped.items()):
        frames = _frames(results)
        per_task: dict[str, list[float]] = defaultdict(list)
        for result, value in zip(results, frames, strict=True):
            per_task[result["task"]].append(value)
        rows.append(
            {
                "method": method,
                "setting": setting,
                "runs": len(results),
                "solved": int(np.isfinite(frames).sum()),
                "score": float(np.median(frames)),
                "tasks": {task: {"median": float(np.median(v)), "frames": v} for task, v in sorted(per_task.items())},
                "seeds": sorted({r["seed"] for r in results}),
            }
        )
    best: dict[str, dict[str, Any]] = {}
    for row in rows:
        current = best.get(row["method"])
        if current is None or (row["score"], -row["solved"]) < (current["score"], -current["solved"]):
            best[row["method"]] = row
    for row in rows:
        row["best"] = best[row["method"]] is row
    return rows


def _k(value: float) -> str:
    return "never" if not np.isfinite(value) else f"{value / 1e3:.0f}k"


def markdown(rows: list[dict[str, Any]]) -> str:
    tasks = sorted({task for row in rows for task in row["tasks"]})
    lines = [
        "| method | setting | solved | score (median, all runs) | " + " | ".join(f"{t}: runs" for t in tasks) + " | chosen |",
        "|---|---|---|---|" + "---|" * len(tasks) + "---|",
    ]
    for row in rows:
        cells = [", ".join(_k(v) for v in row["tasks"][t]["frames"]) if t in row["tasks"] else "-" for t in tasks]
        lines.append(
            f"| {row['method']} | {row['setting']} | {row['solved']}/{row['runs']} | {_k(row['score'])} | "
            + " | ".join(cells)
            + f" | {'**best**' if row['best'] else ''} |"
        )
    return "\n".join(lines)


def write_summary(folder: str) -> str:
    rows = sweep_rows(load_sweep(folder))
    if not rows:
        raise ValueError(f"no sweep cells under {folder}")
    text = markdown(rows)
    atomic_write_text(os.path.join(folder, "summary.md"), text + "\n")
    atomic_write_text(os.path.join(folder, "summary.json"), json.dumps(rows, indent=1, default=float) + "\n")
    return text


if __name__ == "__main__":
    print(write_summary(sys.argv[1] if len(sys.argv) > 1 else "docs/results/sweeps"))
