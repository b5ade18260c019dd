"""
What every part of the benchmark report shares: the methods' labels and the statistics over runs
(rliable's IQM and its bootstrap interval, with unsolved runs counted as never). A leaf module:
the report, the comparison and the suite sections all read it, and it reads none of them.
"""

from __future__ import annotations

import contextlib
import warnings
from collections.abc import Iterator
from typing import Any

import numpy as np

#: method -> the label the report gives it
METHOD_LABELS = {
    "hacl": "HACL (our preset)",
    "hacl-paper": "HACL (Table B.4 preset)",
    "hacl-noabs": "HACL-NoAbs",
    "hacl-no2hl": "HACL-No2hl",
    "hacl-nocl": "HACL*-NoCL",
    "hacl-random": "HACL-random",
    "ppo": "PPO",
    "a2c": "A2C",
    "dqn": "DQN",
    "hacl-auto": "HACL with no preset (auto: settings chosen from the env)",
    "hacl-plan": "HACL with the graph planner",
    "hacl-explore": "HACL with the graph planner and the explorers' count bonus",
    "hacl-warm": "HACL with the planner, warm-started from the trained agent of the same maze (its goal elsewhere)",
    "hacl-warm-map": "HACL with the planner, given that agent's graph and executor only (a new curriculum)",
    "hacl-warm-graph": "HACL with the planner, given that agent's graph only (a new curriculum, a new executor)",
    "ppo-count": "PPO + count bonus",
    "ppo-rnd": "PPO + RND",
    "dqn-her": "DQN + HER",
    "rppo-count": "RecurrentPPO + count bonus",
    "hacl-sac": "HACL + SAC",
    "hacl-sac-her": "HACL + SAC, HER over its subgoals",
    "hacl-tqc": "HACL + TQC",
    "sac": "SAC",
    "sac-her": "SAC + HER",
    "tqc-her": "TQC + HER",
    "sac-count": "SAC + count bonus",
}


def censored_frames(results: list[dict[str, Any]]) -> np.ndarray:
    """Frames to solve per run; an unsolved run counts as ``inf``."""
    return np.array([np.inf if r["frames_to_solve"] is None else float(r["frames_to_solve"]) for r in results])


_NEVER = 1e150


def interquartile_mean(values: np.ndarray) -> float:
    """rliable's IQM (``metrics.aggregate_iqm``: the mean of the middle 50% of runs), ``inf`` allowed."""
    from rliable import metrics

    return float(metrics.aggregate_iqm(np.asarray(values, dtype=float)))


@contextlib.contextmanager
def rliable_seeded(seed: int) -> Iterator[None]:
    """
    A repeatable rliable bootstrap: its ``StratifiedBootstrap`` draws the resampled runs from
    numpy's global generator (``np.random.choice``) whatever ``random_state`` it is given, so that
    generator is seeded for the call and put back as it was afterwards.
    """
    saved = np.random.get_state()
    np.random.seed(seed)
    try:
        with warnings.catch_warnings():  # arch's notice that it will change its own default generator
            warnings.filterwarnings("ignore", "random_state is deprecated", FutureWarning)
            yield
    finally:
        np.random.set_state(saved)


def iqm_interval(values: np.ndarray, seed: int = 0, resamples: int = 2000) -> tuple[float, float]:
    """
    95% percentile-bootstrap interval of the IQM, from rliable (``library.get_interval_estimates``,
    ``resamples`` resamples of the runs; infinite bounds stay infinite).
    """
    from rliable import library, metrics

    if len(values) < 2:
        return (float("nan"), float("nan"))
    # the bootstrap needs finite scores: never-solved runs become _NEVER, large enough to tell apart
    # from any real frame count, small enough that the resampled means do not overflow
    scores = np.where(np.isinf(values), _NEVER, values).astype(float)[:, None]  # rliable's (runs, tasks)
    with rliable_seeded(seed):
        _, intervals = library.get_interval_estimates(
            {"cell": scores},
            lambda runs: np.array([metrics.aggregate_iqm(runs)]),
            method="percentile",
            reps=resamples,
            confidence_interval_size=0.95,
        )
    low, high = (float(bound) for bound in intervals["cell"][:, 0])
    cap = _NEVER / (2 * len(values))  # an IQM with any never-solved run in it
    return (np.inf if low > cap else low, np.inf if high > cap else high)


def frames_text(value: float) -> str:
    """Frames as the report's tables write them: ``62k``, ``1.25M``, ``never`` (unsolved), ``-`` (no value)."""
    if np.isnan(value):  # no interval from fewer than two runs
        return "-"
    if np.isinf(value):
        return "never"
    return f"{value / 1e6:.2f}M" if value >= 1e6 else f"{value / 1e3:.0f}k"


def save_path_plot(figure: Any, axis: Any, ylabel: str, title: str, img_dir: str, name: str) -> str:
    """Finish a frames-against-path-length plot (log frames, labels, legend) and write it as ``img_dir/name``."""
    import os

    import matplotlib.pyplot as plt

    axis.set_yscale("log")
    axis.set_xlabel("shortest path from start to goal (steps)")
    axis.set_ylabel(ylabel)
    axis.set_title(title)
    axis.legend(fontsize=7)
    figure.tight_layout()
    os.makedirs(img_dir, exist_ok=True)
    path = os.path.join(img_dir, name)
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path
