"""
The comparison part of the benchmark report: HACL against the exploration baselines under the
stays-solved rule, on the headline tasks, the robustness layouts and the bigger mazes, with
performance profiles and the scaling figure. The reproduction of the paper's Table 1 (the cells
run under the first-optimal rule) stays in :mod:`sb3_hacl_bench.report`.
"""

from __future__ import annotations

import os
from collections import defaultdict
from typing import Any, Optional

import gymnasium as gym
import numpy as np

from sb3_hacl_bench.horizon_cell import long_section
from sb3_hacl_bench.stats import METHOD_LABELS, frames_text, interquartile_mean, iqm_interval, rliable_seeded, save_path_plot
from sb3_hacl_bench.suite import suite_section
from sb3_hacl_bench.tasks import HEADLINE_TASKS, ROBUSTNESS_SEEDS, SCALE_TASKS, TASKS

#: the comparison's methods, in the order of the tables
COMPARED = (
    "hacl-warm",
    "hacl-warm-map",
    "hacl-warm-graph",
    "hacl-explore",
    "hacl-auto",
    "hacl-plan",
    "hacl",
    "ppo-count",
    "ppo-rnd",
    "dqn-her",
    "rppo-count",
)
#: the transfer task: a trained agent's maze with the goal moved (hacl-warm starts from that agent)
TRANSFER_TASKS = ("maze15-moved",)
_COLOURS = {
    "hacl-warm": "tab:brown",
    "hacl-warm-map": "tab:olive",
    "hacl-warm-graph": "tab:pink",
    "hacl-plan": "tab:blue",
    "hacl-auto": "tab:gray",
    "hacl-explore": "tab:purple",
    "hacl": "tab:cyan",
    "ppo-count": "tab:orange",
    "ppo-rnd": "tab:green",
    "dqn-her": "tab:red",
    "rppo-count": "tab:purple",
}


def rule_of(result: dict[str, Any]) -> str:
    """The solved rule a cell ran under (cells written before the rule existed used the first-optimal one)."""
    return str(result.get("rule", "first-optimal"))


def stays_solved_cells(grouped: dict[tuple[str, str], list[dict[str, Any]]]) -> dict[tuple[str, str], list[dict[str, Any]]]:
    """The cells run under the stays-solved rule, grouped as given."""
    kept = {key: [r for r in results if rule_of(r) == "stays-solved"] for key, results in grouped.items()}
    return {key: results for key, results in kept.items() if results}


def _frames(results: list[dict[str, Any]], key: str = "frames_to_solve") -> np.ndarray:
    return np.array([np.inf if r.get(key) is None else float(r[key]) for r in results])


def comparison_rows(grouped: dict[tuple[str, str], list[dict[str, Any]]], tasks: tuple[str, ...]) -> list[dict[str, Any]]:
    """Per (task, method): solved under the rule, first optimal, lost solves, median [IQR], IQM [CI]."""
    rows = []
    for task in tasks:
        for method in COMPARED:
            results = grouped.get((task, method))
            if not results:
                continue
            frames, first = _frames(results), _frames(results, "first_optimal")
            stats = _frame_stats(frames)
            rows.append(
                {
                    **_row_head("comparison", task, method, results, frames),
                    "ever_optimal": int(np.isfinite(first).sum()),
                    "lost": int(sum(len(r.get("lost_solves", [])) for r in results)),
                    **stats,
                    "median_first_optimal": float(np.median(first)),
                    **_row_tail(results),
                }
            )
    return rows


def _row_head(section: str, task: str, method: str, results: list[dict[str, Any]], frames: np.ndarray) -> dict[str, Any]:
    """A summary row's first entries: where it belongs, its seeds, and how many runs solved."""
    return {
        "section": section,
        "task": task,
        "method": method,
        "seeds": [r["seed"] for r in results],
        "runs": len(results),
        "solved": int(np.isfinite(frames).sum()),
    }


def _frame_stats(frames: np.ndarray) -> dict[str, Any]:
    """Median, quartiles, IQM and its interval of frames to solve (unsolved runs infinite)."""

    low, high = iqm_interval(frames)
    return {
        "median": float(np.median(frames)),
        "q1": float(np.percentile(frames, 25, method="lower")),
        "q3": float(np.percentile(frames, 75, method="higher")),
        "iqm": interquartile_mean(frames),
        "iqm_ci": [low, high],
    }


def _row_tail(results: list[dict[str, Any]]) -> dict[str, Any]:
    return {"budget": max(r["budget"] for r in results), "wall_seconds": float(sum(r["wall_seconds"] for r in results))}


def _frame_cells(row: dict[str, Any]) -> str:
    """A table's solved, median [IQR] and IQM [CI] cells of a row."""
    return (
        f"{row['solved']}/{row['runs']} | {frames_text(row['median'])} [{frames_text(row['q1'])}, {frames_text(row['q3'])}] | "
        f"{frames_text(row['iqm'])} [{frames_text(row['iqm_ci'][0])}, {frames_text(row['iqm_ci'][1])}]"
    )


def comparison_table(rows: list[dict[str, Any]]) -> str:

    lines = [
        "| task | method | solved (stays solved) | frames to solve: median [IQR] | IQM [95% CI] | "
        "ever optimal | solves lost | budget |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        lines.append(
            f"| {row['task']} | {METHOD_LABELS[row['method']]} | {_frame_cells(row)} | "
            f"{row['ever_optimal']}/{row['runs']} | {row['lost']} | {row['budget'] / 1e6:g}M |"
        )
    return "\n".join(lines)


def robustness_rows(grouped: dict[tuple[str, str], list[dict[str, Any]]]) -> list[dict[str, Any]]:
    """Per (maze size, method): how many of the robustness layouts were solved, and the median frames."""
    pooled: dict[tuple[int, str], list[dict[str, Any]]] = defaultdict(list)
    for (task, method), results in grouped.items():
        spec = TASKS.get(task)
        if spec is not None and spec.robustness:
            pooled[(int(task.split("-")[0].removeprefix("maze")), method)].extend(results)
    rows = []
    for (size, method), results in sorted(pooled.items(), key=lambda item: (item[0][0], COMPARED.index(item[0][1]))):
        frames = _frames(results)
        rows.append(
            {
                "section": "robustness",
                "size": size,
                "method": method,
                "layouts": sorted({r["task"] for r in results}),
                "runs": len(results),
                "solved": int(np.isfinite(frames).sum()),
                "median": float(np.median(frames)),
                "per_layout": {r["task"]: r["frames_to_solve"] for r in results},
                "budget": max(r["budget"] for r in results),
            }
        )
    return rows


def robustness_table(rows: list[dict[str, Any]]) -> str:

    lines = [
        "| maze size | method | layouts solved (stays solved) | median frames to solve | budget |",
        "|---|---|---|---|---|",
    ]
    for row in rows:
        lines.append(
            f"| {row['size']}x{row['size']} | {METHOD_LABELS[row['method']]} | {row['solved']}/{row['runs']} | "
            f"{frames_text(row['median'])} | {row['budget'] / 1e6:g}M |"
        )
    seeds = "; ".join(f"{size}x{size}: {seeds[0]}-{seeds[-1]}" for size, seeds in ROBUSTNESS_SEEDS.items())
    return "\n".join(lines) + f"\n\nLayouts: `generate_maze(size, seed)` with the seeds {seeds} (one run each, seed 0)."


def shortest_path(task: str) -> int:
    spec = TASKS[task]
    return int(gym.make(spec.env_id, **spec.env_kwargs).unwrapped.shortest_path_length())  # type: ignore[attr-defined]


def run_profile(frames: np.ndarray, grid: np.ndarray, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """
    rliable's performance profile of one cell over runs (``library.score_distributions``): the
    fraction of runs solved within each frame count of ``grid``, and its 95% bootstrap band
    (``library.get_interval_estimates``, 2,000 resamples, seeded by
    :func:`~sb3_hacl_bench.stats.rliable_seeded`; ``create_performance_profile`` takes no seed).
    rliable counts scores above a threshold, so the score is minus the frames to solve (never
    solved: -1e150, below every threshold).
    """
    from rliable import library

    scores = np.where(np.isinf(frames), -_NEVER_SCORE, -np.asarray(frames, dtype=float))[:, None]
    thresholds = -np.nextafter(grid, np.inf)  # -frames > -x(1 + ulp): solved at or before x
    with rliable_seeded(seed):
        profiles, bands = library.get_interval_estimates(
            {"cell": scores}, lambda runs: library.score_distributions(runs, thresholds), method="percentile", reps=2000
        )
    return np.asarray(profiles["cell"]), np.asarray(bands["cell"])


#: never solved, as rliable's score is given it (finite: its bootstrap needs finite scores)
_NEVER_SCORE = 1e150


def performance_profiles(grouped: dict[tuple[str, str], list[dict[str, Any]]], img_dir: str) -> str:
    """One panel per headline task: the fraction of runs solved (and staying solved) by each frame count."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    os.makedirs(img_dir, exist_ok=True)
    tasks = [t for t in HEADLINE_TASKS if any((t, m) in grouped for m in COMPARED)]
    figure, axes = plt.subplots(1, max(1, len(tasks)), figsize=(5.2 * max(1, len(tasks)), 4.0), squeeze=False)
    for axis, task in zip(axes[0], tasks, strict=False):
        for method in COMPARED:
            results = grouped.get((task, method))
            if not results:
                continue
            budget = max(r["budget"] for r in results)
            grid = np.geomspace(1e4, budget, 300)
            fraction, band = run_profile(_frames(results), grid)
            colour = _COLOURS[method]
            axis.step(grid, fraction, where="post", color=colour, label=f"{METHOD_LABELS[method]} ({len(results)})")
            axis.fill_between(grid, band[0], band[1], step="post", color=colour, alpha=0.12, linewidth=0)
        axis.set_xscale("log")
        axis.set_ylim(-0.02, 1.02)
        axis.set_xlabel("frames (log scale; every environment step)")
        axis.set_ylabel("fraction of runs solved and staying solved")
        axis.set_title(task)
        axis.legend(fontsize=7, loc="upper left")
    figure.tight_layout()
    path = os.path.join(img_dir, "bench_profiles.png")
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path


def scaling_plot(grouped: dict[tuple[str, str], list[dict[str, Any]]], img_dir: str) -> tuple[str, list[dict[str, Any]]]:
    """Frames to solve against the maze's shortest path, one line per method (median, IQR bars)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = []
    figure, axis = plt.subplots(figsize=(6.5, 4.4))
    for method in COMPARED:
        points = []
        for task in SCALE_TASKS:
            results = grouped.get((task, method))
            if not results:
                continue
            frames = _frames(results)
            budget = max(r["budget"] for r in results)
            shown = np.where(np.isinf(frames), budget, frames)
            median = float(np.median(frames))
            row = {"section": "scale", "task": task, "method": method, "path": shortest_path(task), "runs": len(results)}
            row.update(solved=int(np.isfinite(frames).sum()), median=median, budget=budget)
            rows.append(row)
            points.append((row["path"], np.median(shown), np.percentile(shown, 25), np.percentile(shown, 75), median))
        if not points:
            continue
        x, y, low, high, median = np.array(points, dtype=float).T
        axis.errorbar(
            x, y, yerr=[y - low, high - y], color=_COLOURS[method], marker="o", capsize=3, label=METHOD_LABELS[method]
        )
        for xi, yi, mi in zip(x, y, median, strict=True):
            if not np.isfinite(mi):
                axis.annotate("unsolved", (xi, yi), fontsize=6, color=_COLOURS[method])
    ylabel = "frames to solve (median, IQR; unsolved at the budget)"
    return save_path_plot(figure, axis, ylabel, "How the cost grows with the maze", img_dir, "bench_scale.png"), rows


def scale_table(rows: list[dict[str, Any]]) -> str:

    lines = ["| maze | shortest path | method | solved | median frames to solve | budget |", "|---|---|---|---|---|---|"]
    for row in sorted(rows, key=lambda r: (r["path"], COMPARED.index(r["method"]))):
        lines.append(
            f"| {row['task']} | {row['path']} | {METHOD_LABELS[row['method']]} | {row['solved']}/{row['runs']} | "
            f"{frames_text(row['median'])} | {row['budget'] / 1e6:g}M |"
        )
    return "\n".join(lines)


def comparison_section(
    grouped: dict[tuple[str, str], list[dict[str, Any]]], img_dir: str, relative: str
) -> tuple[list[str], list[dict[str, Any]]]:
    """The page's comparison section and its summary rows (empty if no stays-solved cell exists)."""
    cells = stays_solved_cells(grouped)
    if not cells:
        return [], []
    headline = comparison_rows(cells, HEADLINE_TASKS)
    freqs = sorted({int(cell["check_freq"]) for runs in cells.values() for cell in runs if "check_freq" in cell})
    every = " or ".join(f"{freq:,}" for freq in freqs) or "12,000"
    lines = [
        "## HACL against the strongest baselines",
        "",
        "Solved means **optimal at a check and still optimal at the first check at least max(200k, 50% of",
        'the frames so far) later**; the frames are those of the first of the two checks. "Ever optimal"',
        'counts runs that were optimal at some check; "solves lost" counts first checks that the second',
        f"one did not confirm. Every method: the same budget, the same checks every {every} steps, every",
        "environment step counted (graph seeding and RND's warm-up included); seeds 0-9.",
        "",
        comparison_table(headline),
        "",
    ]
    if headline:
        profile = performance_profiles(cells, img_dir)
        lines += [
            f"![performance profiles]({os.path.join(relative, os.path.basename(profile))})",
            "",
            "Performance profiles (rliable's score distributions over runs): the fraction of runs solved, and staying",
            "solved, by each frame count; shaded, its 95% percentile-bootstrap band (2,000 resamples of the runs).",
            "",
        ]
    robust = robustness_rows(cells)
    if robust:
        lines += ["### Robustness: layouts no preset was tuned on", "", robustness_table(robust), ""]
    transfer = [{**row, "section": "transfer"} for row in comparison_rows(cells, TRANSFER_TASKS)]
    if transfer:
        lines += [
            "### A moved goal: a warm start against learning from scratch",
            "",
            "Maze15 with its goal moved to the far dead end of the top right (36 steps from the start, 59 from",
            "the old goal; `sb3_hacl_bench.tasks.MOVED_GOAL`). `hacl-warm` starts from the agent that the same",
            "preset and seed trained for 400,000 frames on Maze15 itself (`HACL.transfer_from`: its graph,",
            "targets, conductors and executor; the reward forgotten); those frames are not counted. The",
            "others learn from scratch. See [reuse.md](reuse.md).",
            "",
            comparison_table(transfer),
            "",
        ]
    minigrid = minigrid_rows(cells)
    if minigrid:
        lines += [
            "### MiniGrid on fixed layouts",
            "",
            "The layout of seed 0 of each task (`sb3_hacl.envs.minigrid`). Here solved means that the greedy agent",
            "**reaches the goal** within MiniGrid's step limit (its own notion of success) and still does at the",
            "confirming check, not that it takes the fewest steps; the last columns say how far from the fewest",
            "its way was. See [minigrid.md](minigrid.md).",
            "",
            minigrid_table(minigrid),
            "",
        ]
    pointmaze = pointmaze_rows(cells)
    if pointmaze:
        lines += [
            "### Continuous actions: PointMaze",
            "",
            "A ball pushed by a force in [-1, 1]^2 (Gymnasium-Robotics, `sb3_hacl.envs.pointmaze`); every method",
            "runs SAC with `EXECUTOR_DEFAULTS['sac']`. There is no exact optimum: a check plays 5 greedy episodes,",
            "and solved means **all 5 reach the goal** (a success rate of at least 0.9), at a check and still at",
            "the confirming one. The last columns give the best greedy success rate of any check, the rate at the",
            "end, how many of the checks after a run's first 5/5 were 5/5 too (a steady solve holds them all), the",
            "ball's path at the end against the shortest path in cells, and how near the goal (in cells) the ball came",
            "in the last check's episodes. See [pointmaze.md](pointmaze.md).",
            "",
            pointmaze_table(pointmaze),
            "",
        ]
    suite, suite_summary = suite_section(cells)
    lines += suite
    long, long_summary = long_section(cells, img_dir, relative)
    lines += long
    scale_path, scale_rows = scaling_plot(cells, img_dir)
    if any(row["task"] in ("maze30", "maze40") for row in scale_rows):
        lines += ["### Scale: bigger mazes", "", scale_table(scale_rows), ""]
        lines += [f"![frames against path length]({os.path.join(relative, os.path.basename(scale_path))})", ""]
    return lines, headline + robust + transfer + minigrid + pointmaze + scale_rows + suite_summary + long_summary


#: the methods of the MiniGrid cells: HACL (planner preset, with and without the explorers' count
#: bonus), PPO with the count bonus, plain PPO
MINIGRID_METHODS = ("hacl-explore", "hacl-plan", "hacl", "ppo-count", "ppo")


def minigrid_rows(grouped: dict[tuple[str, str], list[dict[str, Any]]]) -> list[dict[str, Any]]:
    """Per (MiniGrid task, method): the comparison row, with the greedy lengths at the end against the fewest steps."""
    from sb3_hacl_bench.tasks import MINIGRID_TASKS

    rows = []
    for task in MINIGRID_TASKS:
        methods = [m for m in MINIGRID_METHODS if (task, m) in grouped]
        if not methods:
            continue
        fewest = _fewest_steps(TASKS[task].env_id)
        for method in methods:
            results = grouped[(task, method)]
            frames = _frames(results)
            lengths = [r["curve"][-1].get("length") if r["curve"] else None for r in results]
            rows.append(
                {
                    **_row_head("minigrid", task, method, results, frames),
                    **_frame_stats(frames),
                    "shortest_at_end": int(sum(bool(r["optimal_at_end"]) for r in results)),
                    "lengths_at_end": lengths,
                    "fewest_steps": fewest,
                    **_row_tail(results),
                }
            )
    return rows


def pointmaze_rows(grouped: dict[tuple[str, str], list[dict[str, Any]]]) -> list[dict[str, Any]]:
    """Per (PointMaze task, method): the comparison row, with the greedy success rates and path lengths."""
    from sb3_hacl_bench.tasks import CONTINUOUS_METHODS, POINTMAZE_TASKS

    rows = []
    for task in POINTMAZE_TASKS:
        for method in CONTINUOUS_METHODS:
            results = grouped.get((task, method))
            if not results:
                continue
            frames = _frames(results)
            ends = [r["curve"][-1] if r["curve"] else {} for r in results]
            rows.append(
                {
                    **_row_head("pointmaze", task, method, results, frames),
                    **_frame_stats(frames),
                    "best_success": [max((p.get("success_rate", 0.0) for p in r["curve"]), default=0.0) for r in results],
                    "success_at_end": [end.get("success_rate") for end in ends],
                    "path_at_end": [end.get("path_length") for end in ends],
                    "closest_at_end": [end.get("closest_cells") for end in ends],
                    "held_after_first": [_held_after_first(r) for r in results],
                    "shortest_path": next((end["shortest_path"] for end in ends if end.get("shortest_path")), None),
                    **_row_tail(results),
                }
            )
    return rows


def _held_after_first(result: dict[str, Any]) -> Optional[list[int]]:
    """``[checks solved, checks]`` after the first solved one (``None``: never solved): how steady a solve was."""
    solved = [bool(p.get("solved", p["optimal"])) for p in result["curve"]]
    if True not in solved:
        return None
    after = solved[solved.index(True) + 1 :]
    return [sum(after), len(after)]


def pointmaze_table(rows: list[dict[str, Any]]) -> str:

    def rates(values: list[Any]) -> str:
        return ", ".join("-" if value is None else f"{value:.1f}" for value in values)

    lines = [
        "| task | method | solved (stays) | frames: median [IQR] | IQM [95% CI] | best success | success at the end | "
        "5/5 at the checks after the first | path at the end (shortest) | closest to the goal at the end (cells) | budget |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        paths = ", ".join("-" if value is None else f"{value:.0f}" for value in row["path_at_end"])
        shortest = "-" if row["shortest_path"] is None else f"{row['shortest_path']:.0f}"
        closest = ", ".join("-" if value is None else str(value) for value in row["closest_at_end"])
        held = ", ".join("-" if value is None else f"{value[0]}/{value[1]}" for value in row["held_after_first"])
        lines.append(
            f"| {row['task']} | {METHOD_LABELS[row['method']]} | {_frame_cells(row)} | {rates(row['best_success'])} | "
            f"{rates(row['success_at_end'])} | {held} | {paths} ({shortest}) | {closest} | {row['budget'] / 1e6:g}M |"
        )
    return "\n".join(lines)


def _fewest_steps(env_id: str) -> Optional[int]:
    import gymnasium as gym

    from sb3_hacl.envs.minigrid import minigrid_shortest_path

    return minigrid_shortest_path(gym.make(env_id))


def minigrid_table(rows: list[dict[str, Any]]) -> str:

    lines = [
        "| task | method | reached the goal (stays) | frames: median [IQR] | IQM [95% CI] | "
        "fewest steps at the end | greedy steps at the end (fewest) | budget |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        lengths = ", ".join("-" if length is None else str(length) for length in row["lengths_at_end"])
        lines.append(
            f"| {row['task']} | {METHOD_LABELS[row['method']]} | {_frame_cells(row)} | "
            f"{row['shortest_at_end']}/{row['runs']} | {lengths} ({row['fewest_steps']}) | {row['budget'] / 1e6:g}M |"
        )
    return "\n".join(lines)
