"""Pictures of state graphs and target sets (like the paper's Figs. 3 and 9), and of a run: curves, curriculum, success."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Optional

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure

from sb3_hacl.graph import StateGraph
from sb3_hacl.io_utils import PathLike, atomic_write

Background = tuple[np.ndarray, tuple[float, float, float, float]]


def _plane_points(graph: StateGraph) -> np.ndarray:
    """Macro-state positions on the picture's plane: 1-d ones on a horizontal line, the first two coordinates of others."""
    points = graph.positions
    if graph.position_dim == 1 or (len(points) and points.shape[1] == 1):
        return np.concatenate([points, np.zeros_like(points)], axis=1)
    return points[:, :2] if len(points) and points.shape[1] > 2 else points


def _draw_ground(axes: Any, graph: StateGraph, points: np.ndarray, background: Optional[Background], linewidth: float) -> None:
    """The task's picture (if any) and the graph's transitions as dotted lines."""
    if background is not None:
        image, extent = background
        axes.imshow(image, extent=extent, interpolation="nearest")
    edges = graph.edges()
    if len(edges):
        axes.add_collection(LineCollection(points[edges], colors="tab:blue", linestyles=":", linewidths=linewidth))


def plot_state_graph(
    graph: StateGraph,
    path: PathLike,
    targets: Sequence[int] = (),
    background: Optional[Background] = None,
    false_edges: Optional[np.ndarray] = None,
    title: Optional[str] = None,
    label_limit: int = 250,
) -> None:
    """
    Draw the graph and write it as a PNG (atomically).

    Macro-states are small grey dots with grey indices, transitions dotted lines, the target set
    large red dots with red indices, false transitions solid red lines. 1-d positions (the chain)
    are drawn on a horizontal line.

    :param graph: the state graph
    :param path: the PNG to write
    :param targets: the target set
    :param background: ``(image, extent)`` drawn under the graph, e.g. the env's
        ``background_image()``; positions are in the extent's coordinates
    :param false_edges: ``(f, 2)`` edges to highlight as false transitions
    :param title: the figure title
    :param label_limit: above this many macro-states, only targets are labelled
    """
    points = _plane_points(graph)
    figure = Figure(figsize=(7, 7) if graph.position_dim != 1 else (10, 2.2), dpi=110)
    FigureCanvasAgg(figure)
    axes = figure.add_subplot(1, 1, 1)
    _draw_ground(axes, graph, points, background, linewidth=1.0)
    if false_edges is not None and len(false_edges):
        axes.add_collection(LineCollection(points[np.asarray(false_edges)], colors="red", linewidths=2.0))
    if len(points):
        axes.scatter(points[:, 0], points[:, 1], s=12, c="grey", zorder=3)
    target_list = [int(t) for t in targets]
    if target_list:
        axes.scatter(points[target_list, 0], points[target_list, 1], s=60, c="red", zorder=4)
    label_all = graph.n_macros <= label_limit
    for index in range(graph.n_macros):
        is_target = index in target_list
        if is_target or label_all:
            axes.annotate(
                str(index),
                points[index],
                xytext=(3, 3),
                textcoords="offset points",
                fontsize=8 if is_target else 6,
                color="red" if is_target else "dimgrey",
                zorder=5,
            )
    _fit_view(axes, graph, background)
    if graph.position_dim == 1:
        axes.set_yticks([])
    if title:
        axes.set_title(title, fontsize=10)
    figure.tight_layout()
    _save(figure, path)


def _fit_view(axes: Any, graph: StateGraph, background: Optional[Background]) -> None:
    """Without a background, frame the graph: a margin, and a maze's orientation for 2-d positions."""
    if background is None:
        axes.autoscale()
        axes.margins(0.05)
        if graph.position_dim != 1:
            axes.set_aspect("equal")
            axes.invert_yaxis()


def _save(figure: Figure, path: Any) -> None:
    """Write the figure as a PNG: atomically to a path, or into a binary stream."""
    if hasattr(path, "write"):
        figure.savefig(path, format="png")
    else:
        atomic_write(path, lambda stream: figure.savefig(stream, format="png"))


def _figure(rows: int, columns: int, size: tuple[float, float]) -> tuple[Figure, Any]:
    figure = Figure(figsize=size, dpi=110)
    FigureCanvasAgg(figure)
    return figure, figure.subplots(rows, columns, squeeze=False)


def plot_target_success(
    graph: StateGraph,
    success: dict[int, float],
    path: PathLike,
    targets: Sequence[int] = (),
    background: Optional[Background] = None,
    title: Optional[str] = None,
) -> None:
    """
    The state graph with each target coloured by the executor's success rate at it (red 0 to
    green 1; hollow: a target never attempted); other macro-states are grey dots. Written as a PNG.

    :param graph: the state graph
    :param success: target -> success rate (:meth:`~sb3_hacl.curriculum.TargetSet.target_success_rates`)
    :param path: the PNG to write
    :param targets: the target set
    :param background: as :func:`plot_state_graph`'s
    :param title: the figure title
    """
    points = _plane_points(graph)
    figure, axes_grid = _figure(1, 1, (7.6, 7))
    axes = axes_grid[0, 0]
    _draw_ground(axes, graph, points, background, linewidth=0.8)
    if len(points):
        axes.scatter(points[:, 0], points[:, 1], s=10, c="grey", zorder=3)
    rated = [int(t) for t in targets if int(t) in success]
    unrated = [int(t) for t in targets if int(t) not in success]
    if rated:
        scatter = axes.scatter(
            points[rated, 0],
            points[rated, 1],
            s=80,
            c=[success[t] for t in rated],
            cmap="RdYlGn",
            vmin=0.0,
            vmax=1.0,
            edgecolors="black",
            linewidths=0.5,
            zorder=4,
        )
        figure.colorbar(scatter, ax=axes, fraction=0.046, pad=0.04, label="executor success rate at the target")
    if unrated:
        axes.scatter(points[unrated, 0], points[unrated, 1], s=80, facecolors="none", edgecolors="black", zorder=4)
    _fit_view(axes, graph, background)
    if title:
        axes.set_title(title, fontsize=10)
    figure.tight_layout()
    _save(figure, path)


#: the curves of :func:`plot_curves`: (column of metrics.csv, panel title); absent columns are skipped
CURVES = (
    (("rollout/success_rate", "hacl/optimal"), "success rate (training episodes) and greedy optimal"),
    (("hacl/ep_return", "rollout/ep_rew_mean"), "return (task, executor)"),
    (("hacl/n_macros",), "macro-states"),
    (("hacl/n_targets",), "target-set size"),
    (("hacl/stage",), "curriculum stage"),
    (("hacl/target_success_rate", "hacl/subgoal_success_rate"), "target and subgoal success rates"),
)


def plot_curves(columns: dict[str, np.ndarray], path: PathLike, title: Optional[str] = None) -> None:
    """
    The learning curves of a run over frames, one panel per :data:`CURVES` entry, from the
    columns of its ``metrics.csv`` (``hacl/frames`` is the x axis; NaN entries are skipped).

    :param columns: column name -> values (as read from ``metrics.csv``)
    :param path: the PNG to write
    :param title: the figure title
    """
    if "hacl/frames" not in columns:
        raise ValueError("plot_curves: the metrics have no hacl/frames column (is this an sb3-hacl run's metrics.csv?)")
    frames = columns["hacl/frames"]
    figure, axes = _figure(3, 2, (11, 9))
    for panel, (names, panel_title) in zip(axes.reshape(-1), CURVES, strict=True):
        for name in names:
            if name in columns:
                values = columns[name]
                keep = np.isfinite(values) & np.isfinite(frames)
                if keep.any():
                    panel.plot(frames[keep], values[keep], label=name, marker="." if keep.sum() < 30 else None)
        panel.set_title(panel_title, fontsize=9)
        panel.set_xlabel("frames", fontsize=8)
        panel.grid(alpha=0.3)
        if panel.lines:
            panel.legend(fontsize=7)
    if title:
        figure.suptitle(title, fontsize=10)
    figure.tight_layout()
    _save(figure, path)


def plot_curriculum(
    history: Sequence[Any],
    path: PathLike,
    title: Optional[str] = None,
    label_limit: int = 40,
    end_frames: Optional[int] = None,
) -> None:
    """
    The curriculum's timeline: the target-set size over frames, a step per expansion, each marked
    by why it came (the ``p`` rule, the budget ``D``) and labelled with the macro-states it added.

    :param history: the target set's :class:`~sb3_hacl.curriculum.StageRecord` list
    :param path: the PNG to write
    :param title: the figure title
    :param label_limit: above this many stages, only every few stages are labelled
    :param end_frames: the run's frames at the end, where the last stage's line stops
    """
    if not history:
        raise ValueError("plot_curriculum: the run has no curriculum stages yet")
    frames = [0 if record.frames is None else int(record.frames) for record in history]
    sizes = [len(record.targets) for record in history]
    figure, axes_grid = _figure(1, 1, (11, 5))
    axes = axes_grid[0, 0]
    line_frames, line_sizes = list(frames), list(sizes)
    if end_frames is not None and end_frames > frames[-1]:
        line_frames.append(int(end_frames))
        line_sizes.append(sizes[-1])
    axes.step(line_frames, line_sizes, where="post", color="tab:blue")
    colours = {"initial": "black", "success": "tab:green", "budget": "tab:orange"}
    for reason, colour in colours.items():
        chosen = [i for i, record in enumerate(history) if record.reason == reason]
        if chosen:
            axes.scatter([frames[i] for i in chosen], [sizes[i] for i in chosen], c=colour, s=25, zorder=3, label=reason)
    every = max(1, len(history) // label_limit)
    for index, record in enumerate(history):
        if index % every == 0 and record.added:
            added = ",".join(str(t) for t in record.added[:4]) + ("..." if len(record.added) > 4 else "")
            axes.annotate(f"+{added}", (frames[index], sizes[index]), xytext=(2, 4), textcoords="offset points", fontsize=6)
    axes.set_xlabel("frames")
    axes.set_ylabel("targets")
    axes.grid(alpha=0.3)
    axes.legend(fontsize=8, title="expansion by", title_fontsize=8)
    if title:
        axes.set_title(title, fontsize=10)
    figure.tight_layout()
    _save(figure, path)


def figure_array(draw: Any) -> np.ndarray:
    """The ``(H, W, 3)`` uint8 picture a plotting function writes (``draw(path)``), for TensorBoard."""
    import io

    from matplotlib.image import imread

    buffer = io.BytesIO()
    draw(buffer)
    buffer.seek(0)
    image = imread(buffer, format="png")
    return (np.asarray(image)[..., :3] * 255).astype(np.uint8)
