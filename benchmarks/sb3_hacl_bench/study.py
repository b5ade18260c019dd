"""
The executor's success per target over a run, from the cumulative tallies of its curve points.

A Montezuma run's curve (:class:`~sb3_hacl_bench.montezuma.KeyPointCurve`) records, at every
point, HACL's per-target tallies ``[attempts, reached]`` since the start: HC-explore's attempts at
each target and how many reached it. Their differences between points are the executor's success
rate at each target in each window, which shows what a run learned, when a target joined the set,
and what it unlearned (a high window rate that later falls).

    python -m sb3_hacl_bench.montezuma study docs/results/montezuma/hacl/seed1.json --img study.png
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any, NamedTuple, Optional

import numpy as np


class TargetWindows(NamedTuple):
    """
    Per-window tallies of a run's targets.

    :param frames: ``(P,)`` the frames at each curve point (each window ends there)
    :param targets: the targets, in the order they first appear in a tally
    :param attempts: ``(T, P)`` HC-explore's attempts at each target in each window
    :param reached: ``(T, P)`` how many of them reached it
    """

    frames: np.ndarray
    targets: list[int]
    attempts: np.ndarray
    reached: np.ndarray

    def rates(self, min_attempts: int = 1) -> np.ndarray:
        """``(T, P)`` success rate per window; ``nan`` where fewer than ``min_attempts`` attempts."""
        rate = np.full(self.attempts.shape, np.nan)
        enough = self.attempts >= max(1, min_attempts)
        rate[enough] = self.reached[enough] / self.attempts[enough]
        return rate


def target_windows(curve: Sequence[dict[str, Any]]) -> TargetWindows:
    """
    The differences of the cumulative ``tallies`` between consecutive curve points.

    :param curve: curve points, each with ``frames`` and ``tallies`` (``{target: [attempts,
        reached]}`` since the start of the run)
    :raises ValueError: a point without tallies, or a tally that decreases (not cumulative)
    """
    targets: list[int] = []
    for index, point in enumerate(curve):
        if "tallies" not in point:
            raise ValueError(f"curve point {index} (frames {point.get('frames')}) has no 'tallies': not a HACL run's curve")
        for key in point["tallies"]:
            if int(key) not in targets:
                targets.append(int(key))
    row = {target: i for i, target in enumerate(targets)}
    totals = np.zeros((len(targets), len(curve), 2), dtype=np.int64)
    for column, point in enumerate(curve):
        for key, (attempts, reached) in point["tallies"].items():
            totals[row[int(key)], column] = (attempts, reached)
    steps = np.diff(totals, axis=1, prepend=0)
    if (steps < 0).any():
        target, column = (int(i) for i in np.argwhere(steps < 0)[0][:2])
        raise ValueError(f"the tally of target {targets[target]} falls at curve point {column}: tallies must be cumulative")
    frames = np.array([int(point["frames"]) for point in curve], dtype=np.int64)
    return TargetWindows(frames, targets, steps[..., 0], steps[..., 1])


def _position(run: dict[str, Any], target: int) -> str:
    positions = run.get("macro_positions")
    if not positions or target >= len(positions):
        return "-"
    return "(" + ", ".join(f"{value:g}" for value in positions[target]) + ")"


def study_rows(run: dict[str, Any], min_attempts: int = 5) -> list[dict[str, Any]]:
    """
    One row per target: where it is, when it was first attempted, its attempts and successes in
    all, its best window rate and its last one (windows with fewer than ``min_attempts`` attempts
    are left out), and whether it was unlearned (a best rate of at least 0.5 that the last
    rated window halves).

    :param run: a run's result JSON (``curve`` with tallies; ``macro_positions`` if recorded)
    :param min_attempts: the fewest attempts for a window's rate to count
    """
    windows = target_windows(run["curve"])
    rates = windows.rates(min_attempts)
    rows = []
    for index, target in enumerate(windows.targets):
        tried = np.flatnonzero(windows.attempts[index])
        rated = rates[index][~np.isnan(rates[index])]
        best = float(rated.max()) if rated.size else None
        last = float(rated[-1]) if rated.size else None
        attempts, reached = int(windows.attempts[index].sum()), int(windows.reached[index].sum())
        rows.append(
            {
                "target": target,
                "position": _position(run, target),
                "first_attempted": int(windows.frames[tried[0]]) if tried.size else None,
                "attempts": attempts,
                "reached": reached,
                "rate": reached / attempts if attempts else None,
                "best_window": best,
                "last_window": last,
                "unlearned": best is not None and last is not None and best >= 0.5 and last <= best / 2,
            }
        )
    return rows


def study_markdown(run: dict[str, Any], min_attempts: int = 5) -> str:
    """:func:`study_rows` as a markdown table, with the run's curriculum stages if recorded."""

    def rate(value: Optional[float]) -> str:
        return "-" if value is None else f"{value:.2f}"

    lines = [
        f"Run: {run.get('method', '?')}, seed {run.get('seed', '?')}; {len(run['curve'])} curve points; "
        f"window rates need at least {min_attempts} attempts.",
        "",
        "| target | position | first attempted (frames) | attempts | reached | rate | best window | last window | unlearned |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for row in study_rows(run, min_attempts):
        first = "-" if row["first_attempted"] is None else f"{row['first_attempted']:,}"
        lines.append(
            f"| {row['target']} | {row['position']} | {first} | {row['attempts']:,} | {row['reached']:,} | "
            f"{rate(row['rate'])} | {rate(row['best_window'])} | {rate(row['last_window'])} | "
            f"{'yes' if row['unlearned'] else ''} |"
        )
    history = run.get("history")
    if history:
        lines += ["", "| stage | frames | reason | added |", "|---|---|---|---|"]
        for record in history:
            frames = "-" if record.get("frames") is None else f"{record['frames']:,}"
            lines.append(f"| {record['stage']} | {frames} | {record['reason']} | {', '.join(map(str, record['added']))} |")
    return "\n".join(lines) + "\n"


def plot_study(run: dict[str, Any], path: str, min_attempts: int = 5) -> None:
    """A heat map of the window success rates: a row per target, a column per curve point."""
    from sb3_hacl.plotting import _figure, _save

    windows = target_windows(run["curve"])
    if not windows.targets:
        raise ValueError("the run's tallies hold no target: nothing to plot")
    rates = windows.rates(min_attempts)
    figure, grid = _figure(1, 1, (9, 1.5 + 0.25 * max(1, len(windows.targets))))
    axes = grid[0, 0]
    image = axes.imshow(
        np.ma.masked_invalid(rates),
        aspect="auto",
        cmap="viridis",
        vmin=0.0,
        vmax=1.0,
        interpolation="nearest",
        extent=(0, len(windows.frames), len(windows.targets), 0),
    )
    ticks = np.linspace(0, len(windows.frames) - 1, min(8, len(windows.frames))).astype(int)
    axes.set_xticks(ticks + 0.5, [f"{windows.frames[i] / 1e3:,.0f}k" for i in ticks])
    axes.set_yticks(np.arange(len(windows.targets)) + 0.5, [f"{t} {_position(run, t)}" for t in windows.targets], fontsize=7)
    axes.set_xlabel("frames at the end of the window")
    name = f"{run.get('method', '?')} seed {run.get('seed', '?')}"
    axes.set_title(f"{name}: success per target (blank: < {min_attempts} attempts)", fontsize=10)
    figure.colorbar(image, ax=axes, label="reached / attempts")
    figure.tight_layout()
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    _save(figure, path)
