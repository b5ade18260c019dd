import math
import warnings

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from sb3_hacl import StateGraph


def reference_update(macros, edges, trajectory, delta, clip):
    """Algorithm 1 written as literally as possible, to compare against."""
    used = trajectory[: max(len(trajectory) - clip, 0)]
    for point in used:
        if not macros or min(math.dist(point, m) for m in macros) > delta:
            macros.append(tuple(point))
    if not len(used):
        return

    def nearest(point):
        dists = [math.dist(point, m) for m in macros]
        return dists.index(min(dists))

    k = nearest(used[0])
    for point in used[1:]:
        j = nearest(point)
        if j != k:
            edges.add((min(j, k), max(j, k)))
        k = j


def line(*xs):
    return np.array(xs, dtype=float)[:, None]


def edge_set(graph):
    return {tuple(e) for e in graph.edges().tolist()}


def test_delta_zero_makes_every_distinct_position_a_macro_state():
    graph = StateGraph(delta=0.0)
    graph.update(line(0, 1, 2, 1, 3, 3))
    assert graph.positions[:, 0].tolist() == [0, 1, 2, 3]
    assert edge_set(graph) == {(0, 1), (1, 2), (1, 3)}


def test_threshold_is_strict_and_ties_go_to_the_lower_index():
    graph = StateGraph(delta=1.5)
    graph.update(line(0, 1, 2, 3, 4))
    # 1 is within 1.5 of 0; 2 is 2 away -> new; 3 is 1 from 2; 4 is 2 from 2 -> new.
    assert graph.positions[:, 0].tolist() == [0, 2, 4]
    # 1 is equidistant from macros 0 and 1 (goes to 0); 3 from macros 1 and 2 (goes to 1).
    assert graph.nearest(line(1, 3))[0].tolist() == [0, 1]
    assert edge_set(graph) == {(0, 1), (1, 2)}


def test_a_position_exactly_delta_away_is_not_new_sqrt2_diagonal():
    graph = StateGraph(delta=math.sqrt(2))
    graph.update(np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]]))
    assert graph.n_macros == 2  # (1,1) is exactly sqrt(2) from (0,0); (2,2) is 2*sqrt(2) away


def test_second_pass_uses_macro_states_added_later_in_the_same_trajectory():
    # 1.5 is not new (exactly delta from 0), but after the first pass its nearest macro-state is
    # the one created later at 2.9. Assigning positions while walking (one pass) would link 0-1.
    graph = StateGraph(delta=1.5)
    graph.update(line(0, 1.5, -1.6, 2.9))
    assert graph.positions[:, 0].tolist() == [0, -1.6, 2.9]
    assert edge_set(graph) == {(0, 2), (1, 2)}


def test_clip_length_drops_the_last_positions_from_both_passes():
    graph = StateGraph(delta=0.0, clip_length=2)
    graph.update(line(0, 1, 2, 3, 4))
    assert graph.positions[:, 0].tolist() == [0, 1, 2]
    assert edge_set(graph) == {(0, 1), (1, 2)}
    assert graph.update(line(7, 8)) == 0  # fully clipped
    assert graph.n_macros == 3
    graph.update(line(5, 6, 7), clip_length=0)  # per-call override
    assert graph.n_macros == 6


def test_incremental_updates_keep_discovery_order_and_link_only_within_a_trajectory():
    graph = StateGraph(delta=0.0)
    graph.update(line(0, 1))
    graph.update(line(5, 6))
    assert graph.positions[:, 0].tolist() == [0, 1, 5, 6]
    assert edge_set(graph) == {(0, 1), (2, 3)}
    assert graph.neighbours(0).tolist() == [1]
    assert graph.neighbours(2).tolist() == [3]


def test_capacity_warns_once_and_assigns_to_the_nearest():
    graph = StateGraph(delta=0.0, max_macros=3)
    with pytest.warns(RuntimeWarning, match="max_macros=3"):
        graph.update(line(0, 1, 2, 3, 4))
    assert graph.n_macros == 3 and graph.capacity_reached
    assert edge_set(graph) == {(0, 1), (1, 2)}  # 3 and 4 map to macro 2
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        graph.update(line(9, 10))  # no second warning


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"delta": -1.0}, "delta"),
        ({"delta": float("nan")}, "delta"),
        ({"delta": 1.0, "clip_length": -1}, "clip_length"),
        ({"delta": 1.0, "max_macros": 0}, "max_macros"),
    ],
)
def test_bad_parameters_are_rejected_by_name(kwargs, match):
    with pytest.raises((ValueError, TypeError), match=match):
        StateGraph(**kwargs)


def test_bad_trajectories_are_rejected():
    graph = StateGraph(delta=1.0)
    with pytest.raises(ValueError, match="shape"):
        graph.update(np.zeros(4))
    with pytest.raises(ValueError, match="NaN"):
        graph.update(np.array([[0.0, np.nan]]))
    graph.update(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="dimension"):
        graph.update(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="no macro-states"):
        StateGraph(delta=1.0).nearest(np.zeros((1, 2)))


def test_views_are_read_only():
    graph = StateGraph(delta=0.0)
    graph.update(line(0, 1))
    with pytest.raises(ValueError):
        graph.positions[0, 0] = 5.0
    with pytest.raises(ValueError):
        graph.adjacency[0, 1] = False


@st.composite
def trajectory_batches(draw):
    dim = draw(st.integers(1, 3))
    grid = draw(st.booleans())  # integer grids produce many exact ties and exact-delta distances
    elements = st.integers(-6, 6).map(float) if grid else st.floats(-50, 50, allow_nan=False, width=32).map(float)
    batch = draw(
        st.lists(arrays(np.float64, st.tuples(st.integers(1, 25), st.just(dim)), elements=elements), min_size=1, max_size=5)
    )
    delta = draw(st.sampled_from([0.0, 1.0, math.sqrt(2), 2.5, 7.0]))
    clip = draw(st.integers(0, 3))
    return batch, delta, clip


@given(trajectory_batches())
def test_matches_the_literal_algorithm_1(case):
    batch, delta, clip = case
    graph = StateGraph(delta=delta, clip_length=clip)
    macros, edges = [], set()
    for trajectory in batch:
        graph.update(trajectory)
        reference_update(macros, edges, trajectory, delta, clip)
    assert [tuple(p) for p in graph.positions.tolist()] == macros
    assert edge_set(graph) == edges


@given(trajectory_batches())
def test_invariants(case):
    batch, delta, clip = case
    graph = StateGraph(delta=delta, clip_length=clip)
    seen = []
    for trajectory in batch:
        before = graph.positions.copy()
        graph.update(trajectory)
        if len(before):
            assert np.array_equal(graph.positions[: len(before)], before)  # macro-states never move
        seen.extend(trajectory[: max(len(trajectory) - clip, 0)].tolist())
    adjacency = graph.adjacency
    assert np.array_equal(adjacency, adjacency.T)
    assert not adjacency.diagonal().any()
    if not seen:
        assert graph.n_macros == 0
        return
    points = np.array(seen)
    _, dist = graph.nearest(points)
    assert np.all(dist <= delta + 1e-12)  # every used position is within delta of a macro-state
    # discovery order: each macro-state is a visited position, first visited in index order
    first_visit = [next(i for i, p in enumerate(seen) if tuple(p) == tuple(m)) for m in graph.positions.tolist()]
    assert first_visit == sorted(first_visit)
    if delta == 0.0:
        assert graph.n_macros == len({tuple(p) for p in seen})
    # replaying what it has seen adds no macro-state; it may add edges (an old position can now
    # be nearest to a macro-state created after it was first seen) but never removes one
    n, e = graph.n_macros, edge_set(graph)
    for trajectory in batch:
        graph.update(trajectory)
    assert graph.n_macros == n and edge_set(graph) >= e


@given(trajectory_batches(), st.integers(0, 2**31 - 1))
def test_vectorised_nearest_matches_brute_force(case, seed):
    batch, delta, _ = case
    graph = StateGraph(delta=delta)
    for trajectory in batch:
        graph.update(trajectory)
    queries = np.random.default_rng(seed).uniform(-60, 60, size=(40, graph.position_dim))
    indices, dist = graph.nearest(queries)
    brute = np.array([[math.dist(q, m) for m in graph.positions] for q in queries])
    assert np.allclose(dist, brute.min(axis=1))
    assert np.array_equal(indices, brute.argmin(axis=1))
    assert [graph.nearest_index(q) for q in queries] == brute.argmin(axis=1).tolist()  # the per-step fast path


def test_nearest_of_one_position_returns_scalars():
    graph = StateGraph(delta=0.0)
    graph.update(line(0, 4))
    index, distance = graph.nearest(np.array([3.0]))
    assert int(index) == 1 and float(distance) == 1.0


# --- save / load --------------------------------------------------------------------------------
def build_graph():
    graph = StateGraph(delta=math.sqrt(2), clip_length=1, max_macros=50)
    rng = np.random.default_rng(0)
    for _ in range(5):
        graph.update(np.cumsum(rng.integers(-1, 2, size=(30, 2)), axis=0).astype(float))
    return graph


def test_save_load_round_trip(tmp_path):
    graph = build_graph()
    path = tmp_path / "graph.npz"
    graph.save(path)
    loaded = StateGraph.load(path)
    assert loaded == graph
    assert loaded.delta == graph.delta and loaded.clip_length == 1 and loaded.max_macros == 50
    queries = np.random.default_rng(1).uniform(-10, 10, size=(100, 2))
    assert np.array_equal(loaded.nearest(queries)[0], graph.nearest(queries)[0])
    # it keeps growing the same way as the original
    extra = np.random.default_rng(2).integers(-8, 8, size=(40, 2)).astype(float)
    graph.update(extra)
    loaded.update(extra)
    assert loaded == graph
    assert [p.name for p in tmp_path.iterdir()] == ["graph.npz"]  # no temporary left behind


def test_empty_graph_round_trip(tmp_path):
    StateGraph(delta=2.0).save(tmp_path / "g.npz")
    assert StateGraph.load(tmp_path / "g.npz") == StateGraph(delta=2.0)


def test_state_dict_round_trip_and_copy_are_independent():
    graph = build_graph()
    clone = graph.copy()
    assert clone == graph
    clone.update(np.array([[100.0, 100.0]]), clip_length=0)
    assert clone != graph


def test_truncated_file_is_rejected(tmp_path):
    path = tmp_path / "graph.npz"
    build_graph().save(path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match="not a readable sb3-hacl state graph"):
        StateGraph.load(path)


def test_corrupt_and_foreign_files_are_rejected(tmp_path):
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"\x00\x01 definitely not a zip file" * 10)
    with pytest.raises(ValueError, match="state graph"):
        StateGraph.load(garbage)
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, weights=np.ones(3))
    with pytest.raises(ValueError, match="missing"):
        StateGraph.load(foreign)


def test_wrong_format_or_version_is_rejected(tmp_path):
    state = build_graph().state_dict()
    for key, value, match in [("format", "something-else", "format"), ("format_version", 99, "version 99")]:
        bad = dict(state, **{key: value})
        bad["format"] = np.array(bad["format"])
        path = tmp_path / f"{key}.npz"
        np.savez(path, **bad)
        with pytest.raises(ValueError, match=match):
            StateGraph.load(path)
    broken = dict(state, edges=np.array([[0, 999]]))
    with pytest.raises(ValueError, match="edges"):
        StateGraph.from_state_dict(broken)


def test_missing_file_raises_file_not_found(tmp_path):
    with pytest.raises(FileNotFoundError):
        StateGraph.load(tmp_path / "nope.npz")


def test_load_state_dict_replaces_a_graph_in_place_and_moves_its_generation():
    source = StateGraph(1.0, max_macros=50)
    source.update(np.array([[0.0, 0.0], [2.0, 0.0], [4.0, 0.0]]))
    target = StateGraph(2.0, max_macros=10)
    target.update(np.array([[5.0, 5.0], [7.0, 5.0]]))
    before = target.generation
    target.load_state_dict(source.state_dict())
    assert target.generation == before + 1
    assert target.delta == 1.0 and target.max_macros == 50 and target.n_macros == 3
    np.testing.assert_array_equal(target.positions, source.positions)
    assert target.edges().tolist() == source.edges().tolist()
    assert target.nearest_index(np.array([4.1, 0.0])) == 2  # no stale cache of the old content
    broken = {**source.state_dict(), "edges": np.array([[0, 9]])}
    with pytest.raises(ValueError, match="missing macro-states"):
        target.load_state_dict(broken)
    assert target.n_macros == 3  # nothing was set


def test_step_towards_takes_the_nearest_closer_neighbour_and_forgets_when_the_graph_grows():
    graph = StateGraph(0.5, max_macros=20)
    # a square 0-1-2-3 around, 0 to 2 two ways: via 1 (1 away) or via 3 (2 away)
    graph.update(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 2.0]]))
    graph.update(np.array([[0.0, 0.0], [0.0, 2.0], [1.0, 2.0]]))
    assert graph.n_macros == 4
    assert graph.step_towards(0, 2) == 1  # both neighbours are one hop from 2; 1 is nearer
    assert graph.step_towards(1, 2) == 2
    with pytest.raises(ValueError, match="no step"):
        graph.step_towards(2, 2)
    # a shortcut from 0 straight to 2 appears: the remembered step is dropped
    graph.update(np.array([[0.0, 0.0], [1.0, 2.0]]))
    assert graph.step_towards(0, 2) == 2
