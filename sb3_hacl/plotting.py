"""Pictures of state graphs and target sets (like the paper's Figs. 3 and 9)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Optional

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure

from sb3_hacl.graph import StateGraph
from sb3_hacl.io_utils import PathLike, atomic_write

Background = tuple[np.ndarray, tuple[float, float, float, float]]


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
    points = graph.positions
    if graph.position_dim == 1 or (len(points) and points.shape[1] == 1):
        points = np.concatenate([points, np.zeros_like(points)], axis=1)
    elif len(points) and points.shape[1] > 2:
        points = points[:, :2]
    figure = Figure(figsize=(7, 7) if graph.position_dim != 1 else (10, 2.2), dpi=110)
    FigureCanvasAgg(figure)
    axes = figure.add_subplot(1, 1, 1)
    if background is not None:
        image, extent = background
        axes.imshow(image, extent=extent, interpolation="nearest")
    edges = graph.edges()
    if len(edges):
        axes.add_collection(LineCollection(points[edges], colors="tab:blue", linestyles=":", linewidths=1.0))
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
    if background is None:
        axes.autoscale()
        axes.margins(0.05)
        if graph.position_dim != 1:
            axes.set_aspect("equal")
            axes.invert_yaxis()
    if graph.position_dim == 1:
        axes.set_yticks([])
    if title:
        axes.set_title(title, fontsize=10)
    figure.tight_layout()
    atomic_write(path, lambda stream: figure.savefig(stream, format="png"))
