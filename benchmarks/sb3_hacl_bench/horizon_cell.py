"""
The long-horizon cell's part of the report (:data:`~sb3_hacl_bench.tasks.LONG_TASKS`): HACL and
the two best baselines on 30x30 and 40x40 layouts nobody tuned for, long chains and single long
corridors, per family and per instance, the frames to solve against the path length, and the
verdict against issue 40's targets.
"""

from __future__ import annotations

import os
from typing import Any, Optional

import numpy as np

from sb3_hacl_bench.stats import METHOD_LABELS, censored_frames, frames_text, save_path_plot
from sb3_hacl_bench.suite import before_stall_fill
from sb3_hacl_bench.tasks import (
    LONG_MAZE_SEEDS,
    LONG_TASKS,
    SUITE_CHAIN_METHODS,
    SUITE_METHODS,
    SUITE_SEEDS,
    TASKS,
    suite_budget,
)

#: the cell's families, in the report's order
LONG_FAMILIES = ("maze30", "maze40", "chain", "corridor")
HACL = "hacl-auto"
#: family -> (frames within which HACL must solve, the share of its runs that must) for the mazes
WITHIN = {"maze30": (1_000_000, 0.8), "maze40": (3_000_000, 0.6)}
#: HACL's median must be this many times below the best baseline's on the mazes (unsolved: never)
MEDIAN_FACTOR = 3.0
#: seeds of 3 HACL must solve on each chain and corridor
LEAST_SOLVED = 2


def long_methods(task: str) -> tuple[str, ...]:
    """The methods of a cell instance: the suite's, and on a chain its recurrent count-bonus agent too."""
    return SUITE_CHAIN_METHODS if TASKS[task].family == "chain" else SUITE_METHODS


def path_length(task: str) -> Optional[int]:
    """
    A maze instance's shortest path; a chain's shortest rewarded episode, ``2N - 3`` steps (from
    ``s1`` to ``s_{N-1}`` with every RIGHT moving right, then back to ``s0``); ``None`` otherwise.
    """
    from sb3_hacl_bench.horizon import task_layout

    spec = TASKS[task]
    if spec.family == "chain":
        return 2 * int(spec.env_kwargs.get("n_states", 17)) - 3
    return task_layout(task)[0].shortest_path_length() if spec.family == "maze" else None


def long_rows(cells: dict[tuple[str, str], list[dict[str, Any]]]) -> list[dict[str, Any]]:
    """Per (instance, method) with runs: solved runs, solves within the family's frames, median and IQR."""
    rows = []
    for task in LONG_TASKS:
        family = TASKS[task].horizon
        for method in long_methods(task):
            results = cells.get((task, method))
            if not results:
                continue
            frames = censored_frames(results)
            within = WITHIN.get(family or "", (np.inf, 0.0))[0]
            rows.append(
                {
                    "section": "long-instance",
                    "family": family,
                    "task": task,
                    "method": method,
                    "path": path_length(task),
                    "seeds": sorted(r["seed"] for r in results),
                    "runs": len(results),
                    "solved": int(np.isfinite(frames).sum()),
                    "solved_within": int((np.isfinite(frames) & (frames <= within)).sum()),  # a chain's limit is inf
                    "median": float(np.median(frames)),
                    "q1": float(np.percentile(frames, 25, method="lower")),
                    "q3": float(np.percentile(frames, 75, method="higher")),
                    "budget": max(r["budget"] for r in results),
                }
            )
    return rows


def long_verdict(rows: list[dict[str, Any]], cells: dict[tuple[str, str], list[dict[str, Any]]]) -> dict[str, Any]:
    """
    Issue 40's targets: HACL solves at least 80% of the 30x30 runs within 1M frames and 60% of the
    40x40 runs within 3M, at a median at least 3x below the best baseline's (pooled over the
    family's instances; an unsolved baseline counts as never); and at least 2 of 3 seeds of each
    chain and corridor.
    """
    mazes = {}
    for family, (frames_limit, share) in WITHIN.items():
        ours = [row for row in rows if row["family"] == family and row["method"] == HACL]
        if not ours:
            continue
        tasks = [row["task"] for row in ours]
        pooled = {
            method: np.concatenate([censored_frames(cells[(task, method)]) for task in tasks if (task, method) in cells])
            for method in dict.fromkeys(row["method"] for row in rows if row["family"] == family)
        }
        hacl = pooled.pop(HACL)
        within = float((hacl <= frames_limit).mean())
        hacl_median = float(np.median(hacl))
        best = min(pooled, key=lambda method: float(np.median(pooled[method])), default=None)
        best_median = float(np.median(pooled[best])) if best is not None else None
        if best_median is None:
            factor_met = None
        elif np.isinf(best_median):
            factor_met = bool(np.isfinite(hacl_median))
        else:
            factor_met = bool(hacl_median * MEDIAN_FACTOR <= best_median)
        mazes[family] = {
            "instances": tasks,
            "runs": len(hacl),
            "within": within,
            "within_frames": frames_limit,
            "within_met": within >= share,
            "share": share,
            "median": hacl_median,
            "best_baseline": best,
            "best_median": best_median,
            "factor_met": factor_met,
        }
    each = {
        row["task"]: {"solved": row["solved"], "runs": row["runs"], "met": row["solved"] >= LEAST_SOLVED}
        for row in rows
        if row["family"] in ("chain", "corridor") and row["method"] == HACL
    }
    return {"section": "long-verdict", "mazes": mazes, "each": each}


def long_plot(rows: list[dict[str, Any]], img_dir: str) -> Optional[str]:
    """Frames to solve against the shortest path, one line per method over the cell's mazes, chains and corridors."""
    points = [row for row in rows if row["path"] is not None]
    if not points:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axis = plt.subplots(figsize=(6.5, 4.4))
    for method in dict.fromkeys(row["method"] for row in points):
        mine = sorted((row for row in points if row["method"] == method), key=lambda row: row["path"])
        x = [row["path"] for row in mine]
        y = [row["median"] if np.isfinite(row["median"]) else row["budget"] for row in mine]
        axis.plot(x, y, marker="o", label=METHOD_LABELS.get(method, method))
        for row, yi in zip(mine, y, strict=True):
            if not np.isfinite(row["median"]):
                axis.annotate("unsolved", (row["path"], yi), fontsize=6)
    ylabel = "frames to solve (median; unsolved at the budget)"
    return save_path_plot(figure, axis, ylabel, "Long horizons out of sample", img_dir, "bench_long.png")


def long_section(
    cells: dict[tuple[str, str], list[dict[str, Any]]], img_dir: str, relative: str
) -> tuple[list[str], list[dict[str, Any]]]:
    """The report's lines for the long-horizon cell and its summary rows (none if no cell of it has run)."""
    rows = long_rows(cells)
    if not rows:
        return [], []
    judged = long_verdict(rows, cells)
    ran = {row["task"] for row in rows}
    lines = [
        "## Long horizons out of sample",
        "",
        "Fixed on 2026-12-22 before any run on it (`sb3_hacl_bench.tasks.LONG_TASKS`), never tuned on: generated",
        f"layouts ({', '.join(f'{size}x{size}: seeds {list(seeds)}' for size, seeds in LONG_MAZE_SEEDS.items())}), chains",
        "of 40 and 60 states, a 25x25 spiral and a 25x25 zigzag corridor (286-step paths). HACL with no preset",
        "(`auto`), PPO with the count bonus and with RND; seeds 0-2, the stays-solved rule, every frame counted;",
        f"budget {suite_budget('long-maze30-s8000') / 1e6:g}M frames ({suite_budget('long-maze40-s9000') / 1e6:g}M for "
        "40x40). Unsolved runs count as never. A path is the shortest path to the goal, and on a chain of N states",
        "the shortest rewarded episode (2N - 3 steps: right to the end with every move succeeding, then back to s0).",
        "",
        "### Verdict",
        "",
    ]
    for family, result in judged["mazes"].items():
        within_word = "met" if result["within_met"] else "**not met**"
        lines.append(
            f"- {family}: HACL solved {result['within']:.0%} of {result['runs']} runs within "
            f"{result['within_frames'] / 1e6:g}M frames (target {result['share']:.0%}): {within_word}."
        )
        if result["best_baseline"] is None:
            lines.append(f"- {family}: no baseline has run there yet, so the {MEDIAN_FACTOR:g}x target is not judged.")
        else:
            factor_word = "met" if result["factor_met"] else "**not met**"
            lines.append(
                f"- {family}: HACL's median {frames_text(result['median'])} against the best baseline's "
                f"({METHOD_LABELS.get(result['best_baseline'], result['best_baseline'])}) "
                f"{frames_text(result['best_median'])} (target: {MEDIAN_FACTOR:g}x below): {factor_word}."
            )
    for task, result in judged["each"].items():
        word = "met" if result["met"] else "**not met**"
        lines.append(f"- {task}: HACL solved {result['solved']} of {result['runs']} seeds (target {LEAST_SOLVED}): {word}.")
    stale = before_stall_fill(cells, LONG_TASKS)
    if stale:
        lines.append(
            f"- HACL run with `auto` before it took `stall_fill` (their `config` has `stall_draw` without it), not rerun "
            f"yet: {', '.join(stale)}."
        )
    missing = [task for task in LONG_TASKS if task not in ran]
    if missing:
        lines.append(f"- Not run yet: {', '.join(missing)}.")
    runs = {(row["task"], row["method"]): row["runs"] for row in rows}
    short = [
        f"{task}/{method} ({runs.get((task, method), 0)} seeds)"
        for task in dict.fromkeys(row["task"] for row in rows)
        for method in long_methods(task)
        if runs.get((task, method), 0) < len(SUITE_SEEDS)
    ]
    if short:
        lines.append(f"- Fewer than {len(SUITE_SEEDS)} seeds: {', '.join(short)}.")
    lines += [
        "",
        "| instance | path | method | seeds | solved | solved within the family's frames | median [IQR] | budget |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        lines.append(
            f"| {row['task']} | {row['path'] if row['path'] is not None else '-'} | "
            f"{METHOD_LABELS.get(row['method'], row['method'])} | {row['seeds']} | {row['solved']}/{row['runs']} | "
            f"{row['solved_within']}/{row['runs']} | {frames_text(row['median'])} "
            f"[{frames_text(row['q1'])}, {frames_text(row['q3'])}] | {row['budget'] / 1e6:g}M |"
        )
    lines.append("")
    plot = long_plot(rows, img_dir)
    if plot is not None:
        lines += [f"![frames against path length, out of sample]({os.path.join(relative, os.path.basename(plot))})", ""]
    return lines, [*rows, judged]
