"""
The generalisation suite's part of the report (:data:`~sb3_hacl_bench.tasks.SUITE_TASKS`): every
method at its own default on tasks nobody tuned for, per family and per instance, and the verdict
against the targets HACL's ``auto`` has to meet.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence
from typing import Any

import numpy as np

from sb3_hacl_bench.stats import METHOD_LABELS, censored_frames, frames_text
from sb3_hacl_bench.tasks import (
    SUITE_BIG_BUDGET,
    SUITE_BUDGET,
    SUITE_CHAIN_STATES,
    SUITE_MAZE_SEEDS,
    SUITE_MINIGRID_SEEDS,
    SUITE_ROOMS_SEEDS,
    SUITE_SEEDS,
    SUITE_TASKS,
    TASKS,
    suite_methods,
)

#: the suite's families, in the report's order
FAMILIES = ("maze15", "maze20", "maze30", "rooms", "chain", "minigrid")
AUTO = "hacl-auto"
#: the tuned preset ``auto`` is held against on the shipped mazes (within :data:`PRESET_RATIO`)
PRESET_METHOD = "hacl-plan"
PRESET_RATIO = 1.25
#: of the instances with a baseline run, the share where ``auto``'s median must be at or below the best baseline's
MEDIAN_SHARE = 0.75


def instance_rows(cells: dict[tuple[str, str], list[dict[str, Any]]]) -> list[dict[str, Any]]:
    """Per (suite task, method) with runs: solved runs, the median and IQR of frames to solve (unsolved: never)."""
    rows = []
    for task in SUITE_TASKS:
        for method in suite_methods(task):
            results = cells.get((task, method))
            if not results:
                continue
            frames = censored_frames(results)
            rows.append(
                {
                    "section": "suite-instance",
                    "family": TASKS[task].suite,
                    "task": task,
                    "method": method,
                    "seeds": sorted(r["seed"] for r in results),
                    "runs": len(results),
                    "solved": int(np.isfinite(frames).sum()),
                    "median": float(np.median(frames)),
                    "q1": float(np.percentile(frames, 25, method="lower")),
                    "q3": float(np.percentile(frames, 75, method="higher")),
                    "budget": max(r["budget"] for r in results),
                }
            )
    return rows


def family_rows(instances: list[dict[str, Any]], cells: dict[tuple[str, str], list[dict[str, Any]]]) -> list[dict[str, Any]]:
    """Per (family, method): the instances run, the solved fraction and the median over all their runs."""
    pooled: dict[tuple[str, str], list[dict[str, Any]]] = defaultdict(list)
    for row in instances:
        pooled[(row["family"], row["method"])].append(row)
    rows = []
    for family in FAMILIES:
        for method in dict.fromkeys(m for (f, m) in pooled if f == family):
            group = pooled[(family, method)]
            frames = np.concatenate([censored_frames(cells[(row["task"], method)]) for row in group])
            rows.append(
                {
                    "section": "suite-family",
                    "family": family,
                    "method": method,
                    "instances": [row["task"] for row in group],
                    "runs": len(frames),
                    "solved": int(np.isfinite(frames).sum()),
                    "solved_fraction": float(np.isfinite(frames).mean()),
                    "median": float(np.median(frames)),
                }
            )
    return rows


def verdict(
    instances: list[dict[str, Any]], families: list[dict[str, Any]], cells: dict[tuple[str, str], list[dict[str, Any]]]
) -> dict[str, Any]:
    """
    The targets: ``auto`` solves at least the best baseline's fraction in every family run; its
    median is at or below the best baseline's on at least 3 of 4 instances; on Maze15 and Maze20
    its median is within 1.25x of the tuned planner preset's.
    """
    by_family: dict[str, dict[str, dict[str, Any]]] = defaultdict(dict)
    for row in families:
        by_family[row["family"]][row["method"]] = row
    fractions = {}
    for family, methods in by_family.items():
        baselines = [row for method, row in methods.items() if method != AUTO]
        if AUTO not in methods or not baselines:
            continue
        best = max(baselines, key=lambda row: row["solved_fraction"])
        expected = dict.fromkeys(m for task in SUITE_TASKS if TASKS[task].suite == family for m in suite_methods(task))
        fractions[family] = {
            "auto": methods[AUTO]["solved_fraction"],
            "best_baseline": best["method"],
            "best_fraction": best["solved_fraction"],
            "met": methods[AUTO]["solved_fraction"] >= best["solved_fraction"],
            # the family's baselines with no run: the best one may be among them
            "not_run": [m for m in expected if m not in methods],
        }
    by_task: dict[str, dict[str, dict[str, Any]]] = defaultdict(dict)
    for row in instances:
        by_task[row["task"]][row["method"]] = row
    medians = {}
    for task, methods in by_task.items():
        baselines = [row for method, row in methods.items() if method != AUTO]
        if AUTO not in methods or not baselines:
            continue
        best = min(baselines, key=lambda row: row["median"])
        medians[task] = {
            "auto": methods[AUTO]["median"],
            "best_baseline": best["method"],
            "best_median": best["median"],
            "met": methods[AUTO]["median"] <= best["median"],
            # neither solved a run in the median: a tie at "never", not a win
            "both_never": not np.isfinite(methods[AUTO]["median"]) and not np.isfinite(best["median"]),
        }
    presets = {}
    for task in ("maze15", "maze20"):
        auto, tuned = cells.get((task, AUTO)), cells.get((task, PRESET_METHOD))
        if auto and tuned:
            ratio = float(np.median(censored_frames(auto)) / np.median(censored_frames(tuned)))
            presets[task] = {
                "auto_median": float(np.median(censored_frames(auto))),
                "preset_median": float(np.median(censored_frames(tuned))),
                "ratio": ratio,
                "met": ratio <= PRESET_RATIO,
            }
    share = sum(m["met"] for m in medians.values()) / len(medians) if medians else None
    return {
        "section": "suite-verdict",
        "fractions": fractions,
        "medians": medians,
        "median_share": share,
        "medians_met": share is not None and share >= MEDIAN_SHARE,
        "presets": presets,
    }


def incomplete(instances: list[dict[str, Any]]) -> list[str]:
    """``task/method`` of each suite method with fewer than the suite's seeds on an instance that has runs."""
    runs = {(row["task"], row["method"]): row["runs"] for row in instances}
    tasks = dict.fromkeys(row["task"] for row in instances)
    return [
        f"{task}/{method} ({runs.get((task, method), 0)} seeds)"
        for task in tasks
        for method in suite_methods(task)
        if runs.get((task, method), 0) < len(SUITE_SEEDS)
    ]


def before_stall_fill(cells: dict[tuple[str, str], list[dict[str, Any]]], tasks: Sequence[str] = SUITE_TASKS) -> list[str]:
    """The instances of ``tasks`` whose ``auto`` runs drew targets once frozen (``stall_draw``) without ``stall_fill``."""

    def stale(result: dict[str, Any]) -> bool:
        config = result.get("config", {})
        return bool(config.get("stall_draw")) and not config.get("stall_fill")

    return [task for task in tasks if any(stale(r) for r in cells.get((task, AUTO), []))]


def suite_section(cells: dict[tuple[str, str], list[dict[str, Any]]]) -> tuple[list[str], list[dict[str, Any]]]:
    """The report's lines for the suite and its summary rows (none if no suite cell has run)."""

    instances = instance_rows(cells)
    if not instances:
        return [], []
    families = family_rows(instances, cells)
    judged = verdict(instances, families, cells)
    run = {row["task"] for row in instances}
    missing = [task for task in SUITE_TASKS if task not in run]
    lines = [
        "## Generalisation suite: tasks nobody tuned for",
        "",
        "Fixed on 2026-12-22 before any run of `auto` (`sb3_hacl_bench.tasks.SUITE_TASKS`), and never tuned on:",
        f"generated mazes ({', '.join(f'{size}x{size}: seeds {list(seeds)}' for size, seeds in SUITE_MAZE_SEEDS.items())}),",
        f"rooms-and-doors mazes (4x4 rooms of 4x4 cells, `generate_rooms` seeds {list(SUITE_ROOMS_SEEDS)}), chains of",
        f"{', '.join(map(str, SUITE_CHAIN_STATES))} states, and the five MiniGrid tasks on layout seeds "
        f"{list(SUITE_MINIGRID_SEEDS)}.",
        "Every method at its own default: HACL with no preset (`auto`, [auto.md](auto.md)), PPO with the count",
        "bonus, PPO with RND. Seeds 0-2 per instance, the stays-solved rule, every frame counted; budget",
        f"{SUITE_BUDGET / 1e6:g}M frames ({SUITE_BIG_BUDGET / 1e6:g}M for 30x30). Unsolved runs count as never.",
        "Of the issue's examples, two are not in it: PointMaze Medium and Large (SAC runs about 400 frames/s",
        "here, so their 18 runs of 2M frames would take about a day of this machine; PointMaze Medium's",
        "0.5M-frame cells are in the table above) and the warehouse example (it lives in `examples/`, outside",
        "the package the benchmark imports; its one `auto` run is in [custom-env.md](custom-env.md)).",
        "",
        "| family | method | instances run | solved | median frames to solve |",
        "|---|---|---|---|---|",
    ]
    for row in families:
        lines.append(
            f"| {row['family']} | {METHOD_LABELS.get(row['method'], row['method'])} | {len(row['instances'])} | "
            f"{row['solved']}/{row['runs']} | {frames_text(row['median'])} |"
        )
    lines += ["", "### Verdict", ""]
    for family, result in judged["fractions"].items():
        word = "met" if result["met"] else "**not met**"
        lines.append(
            f"- {family}: `auto` solved {result['auto']:.0%} of its runs, the best baseline "
            f"({METHOD_LABELS.get(result['best_baseline'], result['best_baseline'])}) {result['best_fraction']:.0%}: {word}"
            + (f" (not run: {', '.join(METHOD_LABELS.get(m, m) for m in result['not_run'])})." if result["not_run"] else ".")
        )
    if judged["median_share"] is not None:
        met = sum(m["met"] for m in judged["medians"].values())
        ties = sum(m["both_never"] for m in judged["medians"].values())
        word = "met" if judged["medians_met"] else "**not met**"
        tied = f", {ties} of them a tie at never (in the median, neither `auto` nor the best baseline solved)" if ties else ""
        lines.append(
            f"- Median frames at or below the best baseline's on {met} of {len(judged['medians'])} instances{tied} "
            f"(target: 3 of 4): {word}."
        )
    for task, result in judged["presets"].items():
        word = "met" if result["met"] else "**not met**"
        lines.append(
            f"- {task}: `auto`'s median {frames_text(result['auto_median'])} against the tuned `{task}-plan` preset's "
            f"{frames_text(result['preset_median'])}, {result['ratio']:.2f}x (target: at most {PRESET_RATIO}x): {word}."
        )
    if missing:
        lines.append(f"- Not run yet: {', '.join(missing)}.")
    stale = before_stall_fill(cells)
    if stale:
        lines.append(
            f"- Run with `auto` before it took `stall_fill` (their `config` has `stall_draw` without it; "
            f"[minigrid.md](minigrid.md)), not rerun yet: {', '.join(stale)}."
        )
    short = incomplete(instances)
    if short:
        lines.append(
            f"- Run on fewer than {len(SUITE_SEEDS)} seeds (or not at all) on instances that have runs, so the "
            f"verdict above compares only what ran: {', '.join(short)}."
        )
    lines += [
        "",
        "#### Per instance",
        "",
        "| instance | method | seeds | solved | median [IQR] | budget |",
        "|---|---|---|---|---|---|",
    ]
    for row in instances:
        lines.append(
            f"| {row['task']} | {METHOD_LABELS.get(row['method'], row['method'])} | {row['seeds']} | "
            f"{row['solved']}/{row['runs']} | {frames_text(row['median'])} "
            f"[{frames_text(row['q1'])}, {frames_text(row['q3'])}] | "
            f"{row['budget'] / 1e6:g}M |"
        )
    lines.append("")
    return lines, [*instances, *families, judged]
