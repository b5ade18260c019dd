"""
What limits HACL on a long maze: a finished maze cell read against its layout (issue 40's diagnosis).

From a cell's JSON (its curve of graph and target-set sizes, its final tallies) and the graph saved
beside it (``seed<N>.graph.npz``), on the task's layout:

- **coverage**: the free cells within ``delta`` of a macro-state, and how far along the maze
  (shortest-path steps from the start) the graph and the target set reach, against the goal's;
- **growth**: the frames at which the graph and the target set last grew, and their sizes then;
- **targets**: HC-explore's attempts and successes at each target, by its distance from the start;
- **limits**: the step limit against the shortest path, and the option length against the
  spacing of the targets.

    python -m sb3_hacl_bench.horizon /tmp/tune_out/tune-maze30-s100/hacl-auto/seed100.json --img diag.png
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
from typing import Any, Optional

import gymnasium as gym
import numpy as np

from sb3_hacl.envs.maze_layout import MazeLayout
from sb3_hacl.graph import StateGraph
from sb3_hacl_bench.tasks import TASKS


def task_layout(task: str) -> tuple[MazeLayout, int]:
    """A maze task's layout and step limit, as its env has them (a generated layout's, or the shipped one)."""
    spec = TASKS[task]
    if spec.family != "maze":
        raise ValueError(f"{task!r} is not a maze task (its family is {spec.family!r})")
    env = gym.make(spec.env_id, **spec.env_kwargs)
    layout, limit = env.unwrapped.layout, env.spec.max_episode_steps  # type: ignore[attr-defined,union-attr]
    env.close()
    if limit is None:
        raise ValueError(f"{task!r} has no step limit")
    return layout, int(limit)


def _cell_distance(layout: MazeLayout, distances: np.ndarray, position: np.ndarray) -> int:
    """Shortest-path steps from the start to the free cell at (or nearest to) a ``(x, y)`` position."""
    free = np.argwhere(~layout.walls)
    row_col = np.array([position[1], position[0]])
    nearest = free[np.argmin(np.abs(free - row_col).sum(axis=1))]
    return int(distances[tuple(nearest)])


def diagnose(run: dict[str, Any], graph: StateGraph, layout: MazeLayout, step_limit: int) -> dict[str, Any]:
    """
    The diagnosis of one finished maze run.

    :param run: the cell's JSON
    :param graph: its final state graph
    :param layout: the task's layout
    :param step_limit: the task's step limit
    """
    distances = layout.distances_from(layout.start)
    goal_distance = int(distances[layout.goal])
    free = np.argwhere(~layout.walls)
    positions = graph.positions
    cells_xy = free[:, ::-1].astype(float)  # (x, y) = (column, row), as the maze env reports positions
    delta = float(graph.delta)
    if len(positions):
        gaps = np.sqrt(((cells_xy[:, None, :] - positions[None, :, :]) ** 2).sum(axis=2)).min(axis=1)
        covered = gaps <= delta + 1e-9
        reach = int(max(distances[tuple(cell)] for cell, hit in zip(free, covered, strict=True) if hit))
    else:
        covered, reach = np.zeros(len(free), dtype=bool), 0
    final = run.get("final", {})
    targets = [int(t) for t in final.get("targets", [])]
    target_distance = {t: _cell_distance(layout, distances, positions[t]) for t in targets if t < len(positions)}
    tallies = {int(t): tuple(v) for t, v in (final.get("tallies") or {}).items()}
    curve = run.get("curve", [])
    growth = {}
    for key in ("n_macros", "n_targets"):
        last, size, changed = None, None, False
        for before, point in zip([None, *curve], curve, strict=False):
            if before is None or point.get(key) != before.get(key):
                last, size, changed = point["frames"], point.get(key), before is not None
        # unchanged over the whole curve: it had stopped by the first check
        growth[key] = {"last_growth_frames": last, "size": size, "by_first_check": not changed}
    ordered = sorted(target_distance.items(), key=lambda item: item[1])
    spacing = [b - a for (_, a), (_, b) in itertools.pairwise(ordered)]
    config = run.get("config", {})
    return {
        "task": run.get("task"),
        "method": run.get("method"),
        "seed": run.get("seed"),
        "frames": run.get("frames"),
        "frames_to_solve": run.get("frames_to_solve"),
        "free_cells": len(free),
        "covered_cells": int(covered.sum()),
        "coverage": float(covered.mean()),
        "goal_distance": goal_distance,
        "graph_reach": reach,
        "target_reach": max(target_distance.values(), default=0),
        "n_macros": graph.n_macros,
        "n_targets": len(targets),
        "growth": growth,
        "targets": [
            {
                "target": t,
                "distance": d,
                "attempts": tallies.get(t, (0, 0))[0],
                "reached": tallies.get(t, (0, 0))[1],
            }
            for t, d in ordered
        ],
        "largest_target_gap": max(spacing, default=None),
        "step_limit": step_limit,
        "limit_over_path": step_limit / max(goal_distance, 1),
        "option_steps": config.get("option_steps"),
        "delta": delta,
    }


def diagnosis_markdown(found: dict[str, Any]) -> str:
    """A short account of :func:`diagnose`'s findings."""
    lines = [
        f"**{found['task']}, {found['method']}, seed {found['seed']}**: "
        + ("unsolved" if found["frames_to_solve"] is None else f"solved at {found['frames_to_solve']:,} frames")
        + f" after {found['frames']:,} frames.",
        f"- graph: {found['n_macros']} macro-states covering {found['covered_cells']} of {found['free_cells']} free cells "
        f"({100 * found['coverage']:.0f}%), reaching {found['graph_reach']} of the goal's {found['goal_distance']} steps; "
        f"last grew {_when(found['growth']['n_macros'])}",
        f"- targets: {found['n_targets']}, reaching {found['target_reach']} steps from the start; the set last grew "
        f"{_when(found['growth']['n_targets'])}; largest gap between consecutive targets "
        f"{found['largest_target_gap']} steps (options of {found['option_steps']} steps)",
        f"- step limit {found['step_limit']} = {found['limit_over_path']:.1f}x the shortest path",
    ]
    poor = [t for t in found["targets"] if t["attempts"] >= 5 and t["reached"] / t["attempts"] < 0.5]
    if poor:
        lines.append(
            "- targets HC-explore reaches in under half its attempts (distance: reached/attempts): "
            + ", ".join(f"{t['distance']}: {t['reached']}/{t['attempts']}" for t in poor)
        )
    return "\n".join(lines) + "\n"


def _when(growth: dict[str, Any]) -> str:
    frames = growth["last_growth_frames"]
    if frames is None:
        return "never (no curve)"
    return f"by the first check ({frames:,} frames)" if growth["by_first_check"] else f"at {frames:,} frames"


def plot_diagnosis(run: dict[str, Any], graph: StateGraph, layout: MazeLayout, path: str) -> None:
    """The maze with the graph (by distance from the start) and the targets, beside the growth curves."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sb3_hacl.io_utils import atomic_write

    distances = layout.distances_from(layout.start)
    figure, (maze_axis, curve_axis) = plt.subplots(1, 2, figsize=(12, 5.5))
    maze_axis.imshow(layout.walls, cmap="Greys", origin="upper")
    positions = graph.positions
    if len(positions):
        steps = [_cell_distance(layout, distances, p) for p in positions]
        dots = maze_axis.scatter(positions[:, 0], positions[:, 1], c=steps, cmap="viridis", s=14, zorder=3)
        figure.colorbar(dots, ax=maze_axis, label="steps from the start")
    targets = [int(t) for t in run.get("final", {}).get("targets", []) if int(t) < len(positions)]
    if targets:
        maze_axis.scatter(positions[targets, 0], positions[targets, 1], s=70, facecolors="none", edgecolors="red", zorder=4)
    maze_axis.plot(layout.start[1], layout.start[0], "bs", layout.goal[1], layout.goal[0], "g*", markersize=10)
    maze_axis.set_title(f"{run.get('task')}: graph (dots) and targets (red)")
    curve = run.get("curve", [])
    frames = [point["frames"] for point in curve]
    curve_axis.plot(frames, [point["n_macros"] for point in curve], label="macro-states")
    curve_axis.plot(frames, [point["n_targets"] for point in curve], label="targets")
    curve_axis.set_xlabel("frames")
    curve_axis.legend()
    curve_axis.set_title("growth")
    figure.tight_layout()
    atomic_write(path, lambda stream: figure.savefig(stream, format="png", dpi=90))
    plt.close(figure)


def load_run(path: str) -> tuple[dict[str, Any], StateGraph]:
    """A cell's JSON and the graph saved beside it."""
    with open(path) as stream:
        run = json.load(stream)
    return run, StateGraph.load(path.replace(".json", ".graph.npz"))


def main(argv: Optional[list[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("cells", nargs="+", help="finished maze cells' JSON files (their graph.npz beside them)")
    parser.add_argument("--img", help="a PNG per cell: this path with the cell's task and seed before its suffix")
    parser.add_argument("--json", help="write every diagnosis to this JSON file")
    args = parser.parse_args(argv)
    found = []
    for path in args.cells:
        run, graph = load_run(path)
        layout, limit = task_layout(run["task"])
        found.append(diagnose(run, graph, layout, limit))
        print(diagnosis_markdown(found[-1]))
        if args.img:
            root, suffix = os.path.splitext(args.img)
            plot_diagnosis(run, graph, layout, f"{root}-{run['task']}-seed{run['seed']}{suffix or '.png'}")
    if args.json:
        from sb3_hacl.io_utils import atomic_write_text

        atomic_write_text(args.json, json.dumps(found, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
