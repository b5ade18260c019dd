"""Ground-truth checks of a state graph: regions, false transitions, the full curriculum."""

from __future__ import annotations

import numpy as np

from sb3_hacl.curriculum import expand_targets
from sb3_hacl.graph import StateGraph
from sb3_hacl.validation import check_int


def false_transitions(
    graph: StateGraph, positions: np.ndarray, step_pairs: np.ndarray, connected_regions: bool = False
) -> np.ndarray:
    """
    Edges between macro-states whose regions are not connected by a free step.

    The region of a macro-state is its coverage (the paper's Definition 2.1) over the whole
    position space: the positions whose nearest macro-state it is, under the final graph. An
    edge ``(a, b)`` is true when some position of ``a``'s region is one free step from some
    position of ``b``'s region, and false otherwise.

    :param graph: the state graph
    :param positions: ``(k, dim)`` every position of the task (e.g. every free maze cell)
    :param step_pairs: ``(m, 2)`` index pairs into ``positions`` one free step apart
    :param connected_regions: the stricter reading, closer to the paper's Fig. 9: a region keeps
        only the positions reachable from the macro-state's own position without leaving the
        region, so a Euclidean region split by a wall does not lend its far side to an edge
    :return: ``(f, 2)`` the false edges, ``i < j``, sorted
    """
    if graph.n_macros == 0:
        return np.zeros((0, 2), dtype=np.int64)
    region, _ = graph.nearest(np.asarray(positions, dtype=float))
    pairs = np.asarray(step_pairs, dtype=np.int64).reshape(-1, 2)
    if connected_regions:
        region = _anchored_regions(graph, np.asarray(positions, dtype=float), region, pairs)
        pairs = pairs[(region[pairs[:, 0]] >= 0) & (region[pairs[:, 1]] >= 0)]
    connected = np.zeros((graph.n_macros, graph.n_macros), dtype=bool)
    a, b = region[pairs[:, 0]], region[pairs[:, 1]]
    connected[a, b] = True
    connected[b, a] = True
    edges = graph.edges()
    return edges[~connected[edges[:, 0], edges[:, 1]]]


def _anchored_regions(graph: StateGraph, positions: np.ndarray, region: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """Keep each position's region only if it is connected, inside the region, to the macro's position."""
    same = pairs[region[pairs[:, 0]] == region[pairs[:, 1]]]
    neighbours: list[list[int]] = [[] for _ in range(len(positions))]
    for a, b in same:
        neighbours[a].append(int(b))
        neighbours[b].append(int(a))
    anchored = np.full(len(positions), -1, dtype=np.int64)
    for macro, macro_position in enumerate(graph.positions):
        anchor = int(np.argmin(np.sum((positions - macro_position) ** 2, axis=1)))
        if region[anchor] != macro or anchored[anchor] >= 0:
            continue
        anchored[anchor] = macro
        stack = [anchor]
        while stack:
            cell = stack.pop()
            for nxt in neighbours[cell]:
                if anchored[nxt] < 0:
                    anchored[nxt] = macro
                    stack.append(nxt)
    return anchored


def full_curriculum(graph: StateGraph, initial_size: int, expand_count: int) -> list[list[int]]:
    """
    The whole curriculum sequence this graph allows: ExpandT(m1), then ExpandT(K) until every
    macro-state is covered. The target set a run would reach if it never failed.

    :return: the target set after each stage
    """
    check_int("initial_size", initial_size, minimum=1)
    check_int("expand_count", expand_count, minimum=1)
    targets = expand_targets(graph, [], initial_size)
    stages = [targets]
    while True:
        expanded = expand_targets(graph, stages[-1], expand_count)
        if len(expanded) == len(stages[-1]):
            return stages
        stages.append(expanded)
