"""Fuzzing: random trajectories, event streams and option reports never crash but with the documented errors."""

import warnings

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from sb3_hacl import StateGraph, TargetSet
from sb3_hacl.config import HACLConfig
from sb3_hacl.high_level import EXPLOIT, EXPLORE, HighLevel
from sb3_hacl.type_aliases import OptionReport

coordinate = st.one_of(
    st.integers(-3, 3).map(float),  # small integers: duplicates and exact ties
    st.floats(-1e150, 1e150, allow_nan=False, allow_infinity=False),  # huge values
)


@st.composite
def trajectories(draw, dim=None):
    dim = draw(st.integers(1, 5)) if dim is None else dim
    length = draw(st.integers(1, 30))
    points = draw(st.lists(st.lists(coordinate, min_size=dim, max_size=dim), min_size=length, max_size=length))
    return np.array(points, dtype=float)


def check_graph_invariants(graph, used_points, capacity_hit):
    n = graph.n_macros
    assert n <= graph.max_macros
    macros = graph.positions
    if not capacity_hit:
        for point in used_points:
            distance = np.sqrt(np.min(np.sum((macros - point) ** 2, axis=1)))
            assert distance <= graph.delta
    for i in range(n):
        assert i not in graph.neighbours(i)  # no self-loops
        for j in graph.neighbours(i):
            assert i in graph.neighbours(j)  # symmetric


@given(
    st.integers(1, 5).flatmap(lambda dim: st.lists(trajectories(dim), min_size=1, max_size=4)),
    st.sampled_from([0.0, 0.5, 1.0, 2.5]),
    st.sampled_from([4, 64]),
    st.integers(0, 3),
)
def test_graph_survives_random_trajectories(batch, delta, max_macros, clip):
    graph = StateGraph(delta, max_macros=max_macros)
    used = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for trajectory in batch:
            graph.update(trajectory, clip_length=clip)
            used.extend(trajectory[: max(len(trajectory) - clip, 0)])
    capacity_hit = any("max_macros" in str(w.message) for w in caught)
    check_graph_invariants(graph, used, capacity_hit)


@given(trajectories(), st.integers(0, 29), st.sampled_from([np.nan, np.inf, -np.inf]))
def test_non_finite_positions_are_refused_and_leave_the_graph_unchanged(trajectory, index, bad):
    graph = StateGraph(1.0, max_macros=64)
    graph.update(trajectory)
    before = graph.state_dict()
    broken = trajectory.copy()
    broken[index % len(broken), 0] = bad
    with pytest.raises(ValueError, match="NaN or infinite"):
        graph.update(broken)
    after = graph.state_dict()
    assert np.array_equal(before["positions"], after["positions"]) and np.array_equal(before["edges"], after["edges"])


events = st.lists(
    st.one_of(
        st.tuples(st.just("attempt"), st.integers(0, 100), st.booleans()),
        st.tuples(st.just("decisions"), st.integers(1, 50), st.just(None)),
        st.tuples(st.just("expand"), st.just(0), st.just(None)),
        st.tuples(st.just("grow"), st.integers(0, 1000), st.just(None)),
    ),
    max_size=60,
)


@given(events, st.integers(1, 4), st.integers(1, 3), st.sampled_from([None, 5, 40]), st.booleans())
def test_curriculum_survives_random_event_streams(stream, initial, expand, budget, fill):
    rng = np.random.default_rng(0)
    graph = StateGraph(1.0, max_macros=400)
    graph.update(np.cumsum(rng.integers(-1, 2, size=(60, 2)), axis=0).astype(float))
    targets = TargetSet(initial, expand, sample_window=3, success_threshold=0.5, decision_budget=budget, fill_covered=fill)
    targets.initialize(graph)
    for kind, value, flag in stream:
        previous = list(targets.targets)
        if kind == "attempt":
            targets.record_attempt(targets.targets[value % len(targets)], flag)
        elif kind == "decisions":
            targets.record_decisions(value)
        elif kind == "expand":
            targets.maybe_expand(graph)
        else:
            walk = np.cumsum(np.random.default_rng(value).integers(-1, 2, size=(30, 2)), axis=0).astype(float) + 5
            graph.update(walk)
        assert targets.targets[: len(previous)] == previous  # only grows, never reorders
        assert len(set(targets.targets)) == len(targets.targets)
        assert all(0 <= t < graph.n_macros for t in targets.targets)
        assert targets.stage == len(targets.history) - 1
        rate = targets.success_rate
        assert np.isnan(rate) or 0.0 <= rate <= 1.0


@st.composite
def reports(draw, max_targets):
    valid = draw(st.booleans())
    # a valid report is drawn inside the ranges the learner accepts; an invalid one anywhere
    bound = max_targets if valid else 3 * max_targets
    n_live = draw(st.integers(1, 4 if valid else 12))
    role = draw(st.sampled_from([EXPLORE, EXPLOIT] if valid else [EXPLORE, EXPLOIT, "boss"]))
    action = draw(st.one_of(st.none(), st.integers(0, n_live - 1 if valid else 12)))
    target = 0 if valid and role == EXPLOIT else draw(st.integers(0, n_live - 1 if valid else 12))
    return OptionReport(
        role=role,
        target=target,
        target_macro=draw(st.integers(-1, 10)),
        previous=draw(st.integers(0, bound)),
        action=action,
        n_live=n_live,
        extrinsic=draw(st.floats(-10, 10) if valid else st.floats(allow_nan=True, allow_infinity=True)),
        reached=draw(st.booleans()),
        target_reached=draw(st.booleans()),
        steps=draw(st.integers(1, 50) if valid else st.integers(-2, 50)),
        hl_end=draw(st.booleans()),
        hl_terminal=draw(st.booleans()),
        next_previous=draw(st.integers(0, bound)),
    )


@given(st.lists(st.tuples(st.integers(0, 5), reports(max_targets=8)), max_size=40))
def test_learner_accepts_any_report_stream_or_refuses_a_report_by_name(stream):
    config = HACLConfig(delta=1.0, max_macros=64, max_targets=8, initial_targets=4, n_explore=1, decision_budget=10)
    learner = HighLevel(config)
    rng = np.random.default_rng(1)
    learner.seed([np.cumsum(rng.integers(-1, 2, size=(80, 2)), axis=0).astype(float)], frames=80)
    assume(len(learner.targets) >= 4)
    for env_index, report in stream:
        previous = list(learner.targets.targets)
        try:
            learner.apply_option(env_index, report)
        except ValueError as error:
            assert str(error).startswith("invalid option report")
            assert not _is_valid(report, len(learner.targets), config.max_targets)
        assert learner.targets.targets[: len(previous)] == previous
        assert len(learner.targets) <= config.max_targets
        for conductor in learner.conductors.values():
            assert np.all(np.isfinite(conductor.logits)) and np.all(np.isfinite(conductor.values))


def _is_valid(report, n_targets, max_targets):
    """What the learner promises to accept (the ranges its wrappers produce)."""
    in_range = 0 <= report.previous <= max_targets and 0 <= report.next_previous <= max_targets
    basic = report.role in (EXPLORE, EXPLOIT) and in_range and report.steps >= 1 and np.isfinite(report.extrinsic)
    if not basic or report.action is None:
        return basic
    target_ok = 0 <= report.target < n_targets if report.role == EXPLORE else report.target == 0
    return 1 <= report.n_live <= n_targets and 0 <= report.action < report.n_live and target_ok
