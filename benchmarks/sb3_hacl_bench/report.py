"""
The benchmark report: a markdown table in the shape of the paper's Table 1, IQMs with bootstrap
confidence intervals, and plots, all regenerated from the per-cell JSON files.
"""

from __future__ import annotations

import json
import os
import warnings
from collections import defaultdict
from typing import Any, Optional

import numpy as np

from sb3_hacl.io_utils import atomic_write_text
from sb3_hacl_bench.cells import METHODS, load_cell_result
from sb3_hacl_bench.comparison import comparison_section, rule_of
from sb3_hacl_bench.stats import METHOD_LABELS, censored_frames, interquartile_mean, iqm_interval
from sb3_hacl_bench.tasks import TASKS

#: the paper's Table 1 (frames to the optimal policy, mean of 5 runs), or its text where the table has no
#: figure (Maze20 NoAbs: "fails in Maze20", Section 4.4.1); None: not reported
PAPER_TABLE1: dict[str, dict[str, Optional[str]]] = {
    "chain": {"hacl": "7M", "hacl-noabs": "5M", "hacl-no2hl": "inf", "hacl-nocl": "inf (HACL*: 7M)", "flat": "inf"},
    "maze15": {"hacl": "6.4M", "hacl-noabs": "13.1M", "hacl-no2hl": "6.8M", "hacl-nocl": "7.1M (HACL*: 5.9M)", "flat": "40M+"},
    "maze20": {
        "hacl": "15.2M",
        "hacl-noabs": "fails (Section 4.4.1)",
        "hacl-no2hl": "16.3M",
        "hacl-nocl": "14.8M (HACL*: 12.2M)",
        "flat": "60M+",
    },
}


def load_results(out: str) -> dict[tuple[str, str], list[dict[str, Any]]]:
    """
    Finished cells under ``out``, grouped by (task, method), in seed order: the method's plain
    folder and its ``~rule`` folder both count (the rule is in each result); sweep folders
    (``method@params``) do not.
    """
    grouped: dict[tuple[str, str], list[dict[str, Any]]] = defaultdict(list)
    for task in TASKS:
        task_folder = os.path.join(out, task)
        if not os.path.isdir(task_folder):
            continue
        for folder_name in sorted(os.listdir(task_folder)):
            method = folder_name.split("~")[0]
            folder = os.path.join(task_folder, folder_name)
            if method not in METHODS or not os.path.isdir(folder):
                continue
            for name in sorted(os.listdir(folder)):
                if name.endswith(".json"):
                    result = load_cell_result(os.path.join(folder, name))
                    if result is not None:
                        grouped[(task, method)].append(result)
    for results in grouped.values():
        results.sort(key=lambda r: r["seed"])
    return grouped


def _millions(value: float) -> str:
    return "never" if np.isinf(value) else f"{value / 1e6:.2f}M"


def summary_rows(grouped: dict[tuple[str, str], list[dict[str, Any]]]) -> list[dict[str, Any]]:
    rows = []
    for task in TASKS:
        for method in METHODS:
            results = grouped.get((task, method))
            if not results:
                continue
            frames = censored_frames(results)
            solved = int(np.isfinite(frames).sum())
            median = float(np.median(frames))  # unsolved runs count as never (inf)
            low, high = iqm_interval(frames)
            paper_key = {"ppo": "flat", "a2c": "flat", "dqn": "flat", "hacl-paper": "hacl"}.get(method, method)
            paper = PAPER_TABLE1.get(task, {}).get(paper_key)
            rows.append(
                {
                    "task": task,
                    "method": method,
                    "seeds": [r["seed"] for r in results],
                    "solved": solved,
                    "runs": len(results),
                    "budget": max(r["budget"] for r in results),
                    "median": median,
                    "q1": float(np.percentile(frames, 25, method="lower")),
                    "q3": float(np.percentile(frames, 75, method="higher")),
                    "iqm": interquartile_mean(frames),
                    "iqm_ci": [low, high],
                    "paper": paper,
                    "wall_seconds": float(sum(r["wall_seconds"] for r in results)),
                }
            )
    return rows


def markdown_table(rows: list[dict[str, Any]]) -> str:
    lines = [
        "| task | method | solved | frames to solve: median [IQR] | IQM [95% CI] | budget | paper (Table 1) |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        lines.append(
            f"| {row['task']} | {METHOD_LABELS[row['method']]} | {row['solved']}/{row['runs']} | "
            f"{_millions(row['median'])} [{_millions(row['q1'])}, {_millions(row['q3'])}] | "
            f"{_millions(row['iqm'])} [{_millions(row['iqm_ci'][0])}, {_millions(row['iqm_ci'][1])}] | "
            f"{row['budget'] / 1e6:g}M | {row['paper'] or '-'} |"
        )
    return "\n".join(lines)


def plot(grouped: dict[tuple[str, str], list[dict[str, Any]]], img_dir: str) -> list[str]:
    """Per task: the fraction of runs whose policy is optimal by frames (learning curves), and frames to solve per method."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    os.makedirs(img_dir, exist_ok=True)
    written = []
    for task in TASKS:
        methods = [m for m in METHODS if grouped.get((task, m))]
        if not methods:
            continue
        figure, (curves, targets_axis, strips) = plt.subplots(1, 3, figsize=(17, 4.4))
        for method in methods:
            results = grouped[(task, method)]
            budget = max(r["budget"] for r in results)
            grid = np.linspace(0, budget, 200)
            solved_by = censored_frames(results)
            fraction = [(solved_by <= x).mean() for x in grid]
            curves.step(grid / 1e6, fraction, where="post", label=f"{METHOD_LABELS[method]} ({len(results)} runs)")
        curves.set_xlabel("frames (millions, graph seeding included)")
        curves.set_ylabel("fraction of runs with the optimal policy")
        curves.set_ylim(-0.02, 1.02)
        curves.set_title(f"{task}: learning curves")
        curves.legend(fontsize=7)
        for method in methods:  # curriculum progress: target-set size, median and IQR over runs
            runs = [r for r in grouped[(task, method)] if r["curve"] and "n_targets" in r["curve"][0]]
            if not runs:
                continue
            budget = max(r["budget"] for r in runs)
            grid = np.linspace(0, budget, 100)
            sizes = np.array([_step_values(r["curve"], "n_targets", grid) for r in runs])
            with warnings.catch_warnings():  # before the first check no run has a value: NaN there
                warnings.simplefilter("ignore", RuntimeWarning)
                median = np.nanmedian(sizes, axis=0)
                low, high = np.nanpercentile(sizes, 25, axis=0), np.nanpercentile(sizes, 75, axis=0)
            line = targets_axis.plot(grid / 1e6, median, label=METHOD_LABELS[method])[0]
            if len(runs) > 1:
                targets_axis.fill_between(grid / 1e6, low, high, color=line.get_color(), alpha=0.2)
        targets_axis.set_xlabel("frames (millions)")
        targets_axis.set_ylabel("target-set size (median, IQR band)")
        targets_axis.set_title(f"{task}: curriculum progress")
        if targets_axis.lines:
            targets_axis.legend(fontsize=7)
        for position, method in enumerate(methods):
            frames = censored_frames(grouped[(task, method)])
            budget = max(r["budget"] for r in grouped[(task, method)])
            shown = np.where(np.isinf(frames), budget * 1.05, frames) / 1e6
            jitter = np.linspace(-0.15, 0.15, len(shown)) if len(shown) > 1 else np.zeros(1)
            colours = ["tab:blue" if np.isfinite(f) else "tab:red" for f in frames]
            strips.scatter(np.full(len(shown), position) + jitter, shown, c=colours, s=18)
        strips.set_xticks(range(len(methods)), [METHOD_LABELS[m] for m in methods], rotation=30, ha="right", fontsize=7)
        strips.set_xlim(-0.5, len(methods) - 0.5)
        strips.set_ylim(bottom=0)
        strips.set_ylabel("frames to solve (millions; red: unsolved, at the budget)")
        strips.set_title(f"{task}: frames to solve per run")
        figure.tight_layout()
        path = os.path.join(img_dir, f"bench_{task}.png")
        figure.savefig(path, dpi=110)
        plt.close(figure)
        written.append(path)
    return written


def throughput_section(paths: list[str]) -> list[str]:
    """The throughput results of ``scripts/throughput.py`` (HACL against the same SB3 algorithm), if measured."""
    lines = ["## Throughput", ""]
    found = False
    for path in paths:
        try:
            with open(path) as stream:
                measured = json.load(stream)
        except (OSError, json.JSONDecodeError):
            continue
        found = True
        ratios = measured["ratio_per_repeat"]
        runs = "; ".join(
            f"{name} {', '.join(f'{r:.2f}' for r in values)} (mean {measured['ratio_mean'][name]:.2f})"
            for name, values in ratios.items()
        )
        lines.append(
            f"- {measured['env']}: HACL+PPO steps/s over plain PPO (same n_envs {measured['n_envs']}, network and settings), "
            f"{measured['repeats']} alternating repeats: {runs}. "
            f"Wrapper stack alone: {measured['wrapper_cost']['wrapped_us_per_step']:.1f} µs per step against "
            f"{measured['wrapper_cost']['raw_us_per_step']:.1f} µs for the raw env. `{measured['command']}` "
            f"({measured['date']}, {measured['machine']}; raw `{path}`)."
        )
    return [*lines, ""] if found else []


def montezuma_section(folder: str) -> list[str]:
    """The Montezuma benchmark's generated table and plot, and its hand-written findings, if run."""
    parts = [os.path.join(folder, name) for name in ("report.md", "analysis.md")]
    if not os.path.exists(parts[0]):
        return []
    lines = ["## Montezuma's Revenge on this machine's CPUs", ""]
    for part in parts:
        if os.path.exists(part):
            with open(part) as stream:
                lines += [stream.read().strip(), ""]
    return lines


def _step_values(curve: list[dict[str, Any]], key: str, grid: np.ndarray) -> np.ndarray:
    """A run's ``key`` at each grid frame count: the last check at or before it (nan before the first)."""
    frames = np.array([point["frames"] for point in curve], dtype=float)
    values = np.array([point[key] for point in curve], dtype=float)
    index = np.searchsorted(frames, grid, side="right") - 1
    return np.where(index >= 0, values[np.clip(index, 0, None)], np.nan)


def write_report(
    out: str,
    markdown_path: str,
    img_dir: str,
    command: str = "",
    throughput: Optional[list[str]] = None,
    montezuma: Optional[str] = None,
) -> str:
    """
    Write the markdown page (and its plots) from the cells under ``out``; returns the page.

    :param throughput: result files of ``scripts/throughput.py`` to show (default: none)
    :param montezuma: folder of the Montezuma benchmark (:mod:`sb3_hacl_bench.montezuma`), whose
        ``report.md`` and hand-written ``analysis.md`` become the page's last section, if it has a
        report (default: none)
    """
    everything = load_results(out)
    if not everything:
        raise ValueError(f"no finished benchmark cells under {out}")
    grouped = reproduction_cells(everything)
    rows = summary_rows(grouped)
    images = plot(grouped, img_dir)
    versions = next(iter(everything.values()))[0]["versions"]
    machines = sorted({r["machine"] for results in everything.values() for r in results})
    dates = sorted(r["date"] for results in everything.values() for r in results)
    relative = os.path.relpath(img_dir, os.path.dirname(os.path.abspath(markdown_path)))
    comparison, comparison_summary = comparison_section(everything, img_dir, relative)
    page = [
        "# Benchmarks",
        "",
        "Generated by `sb3-hacl bench report` from the per-cell JSON files in "
        f"`{os.path.relpath(out, os.path.dirname(os.path.abspath(markdown_path)))}`; do not edit by hand.",
        "",
        f"- Cells run with: `{command}`"
        if command
        else "- Cells run with: `bash scripts/bench_compare.sh` (the comparison) and `bash scripts/bench_grid.sh` "
        "(the reproduction); each JSON's `command` reruns its cell",
        f"- Machines: {', '.join(machines)}",
        f"- Dates: {dates[0]} to {dates[-1]}",
        f"- Software: {', '.join(f'{k} {v}' for k, v in versions.items())}",
        "- Frames count every environment step, graph seeding included. Unsolved runs count as never",
        "  (infinite) in medians, IQRs and IQMs. IQM: mean of the middle 50% of runs; its 95% interval is",
        "  a percentile bootstrap over runs, 2,000 resamples; both from rliable (Agarwal et al. 2021), given",
        "  frames to solve as the score, lower is better, never solved as 1e150 (reported as never). The",
        "  scipy statistics they replaced agree: `python scripts/rliable_agreement.py` compares both on every",
        "  cell group (`results/bench/rliable-agreement.json`).",
        "",
        *comparison,
        *_analysis(out, "analysis.md"),
    ]
    if not rows:  # a page of comparison cells only (e.g. a re-measurement): no reproduction, no extras
        text = "\n".join(page)
        atomic_write_text(markdown_path, text)
        atomic_write_text(os.path.join(out, "summary.json"), json.dumps(comparison_summary, indent=1, default=float) + "\n")
        return text
    page += [
        "## The paper's Table 1, reproduced (first-optimal rule)",
        "",
        "The reproduction grid of the paper's Table 1 and ablations, 5 seeds for HACL's variants and 3",
        "for the flat agents, run before the stays-solved rule existed: a run is solved at its first",
        "optimal check (checked every `check_freq` executor steps). Plots: the fraction of runs solved",
        "by each frame count; the target-set size (median and IQR band over runs; a run that stopped,",
        "solved, keeps its last value); each run's frames to solve. HACL*-NoCL starts from HACL*'s graph",
        "and final target set (as in the paper), so its frames do not include the frames that built",
        "them. The flat baselines (PPO, A2C, DQN) use SB3's `MlpPolicy` with the executor settings of",
        "`sb3_hacl.hacl.EXECUTOR_DEFAULTS` on the raw task.",
        "",
        markdown_table(rows),
        "",
        "## How to run it",
        "",
        "```bash",
        "pip install -e '.[bench]'                       # Ray and scipy",
        "bash scripts/sweep_baselines.sh                  # the baselines' tuning sweeps (tuning seeds 100+)",
        "bash scripts/bench_compare.sh                    # the comparison; rerun to resume",
        "bash scripts/bench_grid.sh                       # the reproduction grid; rerun to resume",
        "sb3-hacl bench run --tasks maze15 --methods hacl ppo --seeds 0 1 2 3 4   # any sub-grid",
        "sb3-hacl bench run --address 10.0.0.5:6379 --tasks maze15 --methods hacl ppo   # on a `ray start --head` cluster",
        "sb3-hacl bench report docs/results/bench        # this page",
        "```",
        "",
        "Cells run as Ray tasks (one CPU each; `--max-parallel` caps them), on a local Ray started in",
        "the command's process unless `--address` names a cluster; without Ray installed, or with",
        "`--no-ray`, they run one after another. Each cell writes one JSON when it ends (atomically):",
        "finished cells are skipped, and a crashed or interrupted one is rerun. HACL*-NoCL takes the",
        "graph and final targets of HACL* (the solved `hacl` run of its task with the fewest",
        "macro-states), so it waits until those runs have finished.",
        "",
    ]
    page += _analysis(out, "reproduction.md")
    for image in images:
        page += [f"![{os.path.basename(image)}]({os.path.join(relative, os.path.basename(image))})", ""]
    page += throughput_section(throughput or [])
    if montezuma is not None:
        page += montezuma_section(montezuma)
    text = "\n".join(page)
    atomic_write_text(markdown_path, text)
    summary = comparison_summary + [{"section": "reproduction", **row} for row in rows]
    atomic_write_text(os.path.join(out, "summary.json"), json.dumps(summary, indent=1, default=float) + "\n")
    return text


def _analysis(out: str, name: str) -> list[str]:
    """A hand-written findings file kept beside the raw results, if there is one."""
    path = os.path.join(out, name)
    if not os.path.exists(path):
        return []
    with open(path) as stream:
        return [stream.read().strip(), ""]


def reproduction_cells(grouped: dict[tuple[str, str], list[dict[str, Any]]]) -> dict[tuple[str, str], list[dict[str, Any]]]:
    """The reproduction grid: cells run under the first-optimal rule."""
    kept = {key: [r for r in results if rule_of(r) == "first-optimal"] for key, results in grouped.items()}
    return {key: results for key, results in kept.items() if results}
