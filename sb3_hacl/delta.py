"""
Choosing ``delta`` (Section 5.2): graphs for several thresholds from the same random walks.

The paper's recipe: run ~200 random-walk episodes, build the graph and its target set for each
candidate ``delta``, and balance the number of macro-states (a hard high-level problem when
large) against false transitions (an over-optimistic covered set when many).
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass
from typing import Any, Optional, Union

import gymnasium as gym

from sb3_hacl.analysis import false_transitions, full_curriculum
from sb3_hacl.envs import make_task_env
from sb3_hacl.envs.adapter import adapter_for
from sb3_hacl.graph import StateGraph
from sb3_hacl.io_utils import atomic_write_text
from sb3_hacl.plotting import plot_state_graph
from sb3_hacl.random_walk import collect_random_walks
from sb3_hacl.validation import check_float, check_int


@dataclass
class DeltaReport:
    """The graph one ``delta`` gives.

    :param delta: the threshold
    :param n_macros: macro-states
    :param n_edges: transitions
    :param n_targets: size of the target set once every macro-state is covered
    :param n_stages: curriculum stages to get there
    :param false_transitions: false edges, where the task knows its ground truth (else ``None``):
        edges whose regions are not connected by a free step
    :param false_transitions_strict: the same with regions cut down to the part connected to
        their macro-state (see :func:`~sb3_hacl.analysis.false_transitions`)
    :param image: the PNG written
    """

    delta: float
    n_macros: int
    n_edges: int
    n_targets: int
    n_stages: int
    false_transitions: Optional[int]
    false_transitions_strict: Optional[int]
    image: str


def task_background(task: gym.Env) -> Optional[Any]:
    """The picture to draw a task's graph over, from its family's adapter (a maze's walls, Montezuma's room 1), or ``None``."""
    adapter = adapter_for(task)
    return None if adapter is None or adapter.background is None else adapter.background(task)


def choose_delta(
    env: Union[str, gym.Env],
    deltas: list[float],
    out_dir: str,
    n_episodes: int = 200,
    seed: int = 0,
    clip_length: int = 0,
    initial_size: int = 6,
    expand_count: int = 3,
    max_macros: int = 5000,
) -> tuple[list[DeltaReport], int]:
    """
    Build one graph per ``delta`` from the same random-walk episodes and draw each with the
    full target set it allows (``m1``, then ``K`` at a time until everything is covered).
    Writes ``graph_delta_<delta>.png`` per delta and ``delta_report.json`` into ``out_dir``.

    :param env: a gymnasium id or an env
    :param deltas: the thresholds to try (each >= 0)
    :param out_dir: where the PNGs and the JSON report go (created if missing)
    :param n_episodes: random-walk episodes (the paper uses 200)
    :param seed: seed of the random walks
    :param clip_length: the graph's clip length ``l``
    :param initial_size: ``m1`` for the drawn target set
    :param expand_count: ``K`` for the drawn target set
    :param max_macros: graph capacity
    :return: one report per delta, and the random-walk frames used
    """
    if not deltas:
        raise ValueError("deltas must name at least one threshold")
    for value in deltas:
        check_float("delta", value, minimum=0.0)
    check_int("n_episodes", n_episodes, minimum=1)
    task = make_task_env(env) if isinstance(env, str) else env
    name = env if isinstance(env, str) else type(task.unwrapped).__name__
    adapter = adapter_for(task)
    if adapter is not None:
        task = adapter.wrap_walk(task)  # e.g. Montezuma: an episode is a life, and the clip applies
    walks = collect_random_walks(task, n_episodes, seed=seed)
    unwrapped = task.unwrapped
    background = task_background(task)
    truth = unwrapped.position_adjacency() if hasattr(unwrapped, "position_adjacency") else None
    os.makedirs(out_dir, exist_ok=True)
    reports = []
    for value in deltas:
        graph = StateGraph(value, clip_length=clip_length, max_macros=max_macros)
        for trajectory in walks.trajectories:
            graph.update(trajectory)
        stages = full_curriculum(graph, initial_size, expand_count)
        false = strict = None
        if truth is not None:
            cells, steps = truth
            false = false_transitions(graph, cells, steps)
            strict = false_transitions(graph, cells, steps, connected_regions=True)
        image = os.path.join(out_dir, f"graph_delta_{value:g}.png")
        title = (
            f"{name}: delta={value:g}, {graph.n_macros} macro-states, {graph.n_edges} edges, "
            f"{len(stages[-1])} targets"
            + ("" if false is None or strict is None else f",\n{len(false)} false transitions ({len(strict)} strict, red)")
            + f"\n{n_episodes} random-walk episodes ({walks.frames} frames), seed {seed}"
        )
        plot_state_graph(graph, image, targets=stages[-1], background=background, false_edges=strict, title=title)
        reports.append(
            DeltaReport(
                delta=value,
                n_macros=graph.n_macros,
                n_edges=graph.n_edges,
                n_targets=len(stages[-1]),
                n_stages=len(stages),
                false_transitions=None if false is None else len(false),
                false_transitions_strict=None if strict is None else len(strict),
                image=image,
            )
        )
    summary = {
        "env": name,
        "n_episodes": n_episodes,
        "seed": seed,
        "frames": walks.frames,
        "clip_length": clip_length,
        "initial_size": initial_size,
        "expand_count": expand_count,
        "reports": [asdict(report) for report in reports],
    }
    atomic_write_text(os.path.join(out_dir, "delta_report.json"), json.dumps(summary, indent=2) + "\n")
    return reports, walks.frames
