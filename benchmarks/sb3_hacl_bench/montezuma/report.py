"""The Montezuma report: the finished runs read back, their plot and their markdown table."""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from typing import Any, Optional

import numpy as np

from sb3_hacl.envs.montezuma import (
    KEYPOINTS,
)
from sb3_hacl.io_utils import atomic_write_text
from sb3_hacl_bench.montezuma.curve import WINDOW
from sb3_hacl_bench.montezuma.methods import LABELS, METHODS, MONTEZUMA_SETTINGS, RUN_FORMAT


def load_runs(*outs: str) -> list[dict[str, Any]]:
    """
    Every finished run under the folders ``outs``, by method (HACL first), then variant
    (:func:`run_variant`: the defaults first), then seed.
    """
    runs = []
    for out in outs:
        for method in METHODS:
            folder = os.path.join(out, method)
            if not os.path.isdir(folder):
                continue
            for name in sorted(os.listdir(folder)):
                if name.endswith(".json"):
                    with open(os.path.join(folder, name)) as stream:
                        run = json.load(stream)
                    if run.get("format") == RUN_FORMAT:
                        runs.append(run)
    return sorted(runs, key=lambda run: (METHODS.index(run["method"]), run_variant(run)[1], run["seed"]))


#: colour of each method's lines (its default settings; other settings take :data:`VARIANT_COLOURS`)
COLOURS = {"hacl": "tab:blue", "ppo": "tab:orange", "ppo-count": "tab:green", "ppo-rnd": "tab:red", "random": "tab:grey"}


#: colours of the settings other than a method's defaults, in the order they first appear
VARIANT_COLOURS = ("tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan", "black")


def run_variant(run: dict[str, Any]) -> tuple[str, tuple[tuple[str, str], ...]]:
    """
    A run's method and the settings in which it departs from the method's defaults
    (:data:`MONTEZUMA_SETTINGS`; a setting the run did not record had its default), as sorted
    ``(name, JSON value)`` pairs: the runs of one variant are the seeds of one line and one row group.
    """
    defaults = MONTEZUMA_SETTINGS.get(run["method"], {})
    params = run.get("params") or {}
    changed = {name: value for name, value in params.items() if name not in defaults or defaults[name] != value}
    return run["method"], tuple(sorted((name, json.dumps(value)) for name, value in changed.items()))


def variant_label(variant: tuple[str, tuple[tuple[str, str], ...]]) -> str:
    """A variant's name in the table and legend: the method's label, then its changed settings."""
    method, changed = variant
    return LABELS[method] + "".join(f", {name}={value}" for name, value in changed)


def _variant_colours(variants: Sequence[tuple[str, tuple[tuple[str, str], ...]]]) -> dict[Any, str]:
    colours: dict[Any, str] = {}
    extra = iter(VARIANT_COLOURS)
    for variant in variants:
        colours[variant] = COLOURS[variant[0]] if not variant[1] else next(extra, "black")
    return colours


def method_spread(runs: Sequence[dict[str, Any]], panel: str, points: int = 60) -> Optional[tuple[np.ndarray, ...]]:
    """
    One method's curve of ``panel`` over its seeds: frames, median, lowest and highest, with each
    run's curve interpolated onto a common grid up to the shortest run's end (``None``: no data).
    """
    curves = []
    for run in runs:
        xs = np.array([p["frames"] for p in run["curve"] if panel in p], dtype=float)
        ys = np.array([p[panel] for p in run["curve"] if panel in p], dtype=float)
        if len(xs) >= 2:
            curves.append((xs, ys))
    if not curves:
        return None
    end = min(xs[-1] for xs, _ in curves)
    start = max(xs[0] for xs, _ in curves)
    grid = np.linspace(start, end, points) if end > start else np.array([end])
    values = np.stack([np.interp(grid, xs, ys) for xs, ys in curves])
    return grid, np.median(values, axis=0), values.min(axis=0), values.max(axis=0)


def plot_runs(runs: Sequence[dict[str, Any]], path: str) -> None:
    """
    Key-point success rates, score and HACL's macro-states over training: one line per method
    (the median over its seeds) with the band from its lowest to its highest seed.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [*KEYPOINTS, "score", "n_macros"]
    titles = {
        "ladders": "down both ladders",
        "key": "key (+100)",
        "door": "door opened (+300)",
        "sword": "sword (+100, room below)",
        "score": "game score (mean, last 100 games)",
        "n_macros": "HACL macro-states",
    }
    figure, axes = plt.subplots(2, 3, figsize=(13, 7), sharex=True)
    groups: dict[Any, list[dict[str, Any]]] = {}
    for run in runs:
        groups.setdefault(run_variant(run), []).append(run)
    colours = _variant_colours(list(groups))
    for axis, panel in zip(axes.flat, panels, strict=True):
        for variant, mine in groups.items():
            spread = method_spread(mine, panel)
            if spread is None:
                continue
            grid, median, low, high = spread
            seeds = ",".join(str(run["seed"]) for run in mine)
            colour = colours[variant]
            axis.plot(grid / 1e6, median, color=colour, label=f"{variant_label(variant)} (seeds {seeds})")
            if len(mine) > 1:
                axis.fill_between(grid / 1e6, low, high, color=colour, alpha=0.2)
        axis.set_title(titles[panel])
        axis.grid(alpha=0.3)
        if panel in KEYPOINTS:
            axis.set_ylim(-0.03, 1.03)
            axis.set_ylabel(f"success rate, last {WINDOW} games")
    for axis in axes[1]:
        axis.set_xlabel("agent steps (M); x4 for emulator frames")
    axes.flat[0].legend(fontsize=7)
    figure.suptitle("Montezuma's Revenge on 2 CPU cores: key points of Fig. 5 (median over seeds, band: lowest to highest)")
    figure.tight_layout()
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    figure.savefig(path, dpi=90)
    plt.close(figure)


def report_markdown(runs: Sequence[dict[str, Any]], image: str) -> str:
    """The Montezuma section of docs/benchmarks.md."""

    def steps(value: Optional[int]) -> str:
        return "never" if value is None else f"{value / 1e3:,.0f}k"

    lines = [
        "| run | agent steps (emulator frames) | games | ladders | key | door | sword | best score | most rooms in a game "
        "| macro-states | agent steps/s |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for run in runs:
        last = run["curve"][-1]
        peaks = {k: max(point[k] for point in run["curve"]) for k in KEYPOINTS}
        name = f"{variant_label(run_variant(run))}, seed {run['seed']}"
        rates = " | ".join(f"{last[k]:.2f} / {peaks[k]:.2f} / {steps(run['first_reached'][k])}" for k in KEYPOINTS)
        lines.append(
            f"| {name} | {run['frames']:,} ({run['emulator_frames']:,}) | {run['games']:,} | {rates} | "
            f"{run['best_score']:.0f} | {run['most_rooms_in_a_game']} | {run.get('n_macros', '-')} | "
            f"{run['agent_steps_per_second']:.0f} |"
        )
    commands = sorted({run["command"] for run in runs})
    machine = runs[0]["machine"] if runs else ""
    dates = sorted(run["date"] for run in runs)
    text = [
        "Each key-point cell: the success rate over the last 100 games at the end of the run / its highest "
        "value during the run (measured every `record_every` agent steps) / the agent steps at the end of the "
        "first game that reached it (x4 for emulator frames). Frames count every env step, HACL's graph "
        "seeding included.",
        "",
        *lines,
        "",
        f"![Montezuma key points]({image})",
        "",
        f"Machine: {machine}; runs {dates[0]} to {dates[-1]}" if dates else "",
        "",
        "Commands:",
        "",
        *[f"    {command}" for command in commands],
    ]
    return "\n".join(text) + "\n"


def write_report(folders: Sequence[str], img: str, png: str, md: Optional[str]) -> int:
    if os.path.basename(png) != png or not png.endswith(".png"):
        raise SystemExit(f"--png must be a file name ending in .png (it goes into --img), got {png!r}")
    runs = load_runs(*folders)
    if not runs:
        raise SystemExit(f"no Montezuma runs under {' '.join(folders)}")
    image = os.path.join(img, png)
    plot_runs(runs, image)
    # the first folder's report.md goes into docs/benchmarks.md, whose images are under img/; a
    # table written elsewhere links the plot from where it lies
    link = f"img/{png}" if md is None else os.path.relpath(image, os.path.dirname(os.path.abspath(md)))
    md = md or os.path.join(folders[0], "report.md")
    atomic_write_text(md, report_markdown(runs, link))
    print(f"wrote {image} and {md}")
    return 0
