import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from sb3_hacl import ExponentialBudget, StateGraph, TargetSet, expand_targets
from sb3_hacl.analysis import full_curriculum


def graph_from_edges(n, edges, dim=1):
    """A hand-built graph: macro-state i at position i (1-d), with the given edges."""
    positions = np.arange(n, dtype=float)[:, None] if dim == 1 else np.zeros((n, dim))
    return StateGraph.from_state_dict(
        {
            "format": StateGraph.FORMAT,
            "format_version": StateGraph.FORMAT_VERSION,
            "delta": 0.5,
            "clip_length": 0,
            "max_macros": 100,
            "position_dim": dim,
            "positions": positions,
            "edges": np.array(edges, dtype=np.int64).reshape(-1, 2),
        }
    )


def path_graph(n, extra=()):
    return graph_from_edges(n, [(i, i + 1) for i in range(n - 1)] + list(extra))


def test_expand_on_a_path_skips_every_neighbour():
    graph = path_graph(6)
    assert expand_targets(graph, [], 1) == [0]
    assert expand_targets(graph, [0], 1) == [0, 2]
    assert expand_targets(graph, [0, 2], 1) == [0, 2, 4]
    assert expand_targets(graph, [0, 2, 4], 1) == [0, 2, 4]  # everything covered
    assert full_curriculum(graph, 1, 1) == [[0], [0, 2], [0, 2, 4]]


def test_one_call_adding_several_marks_each_addition_covered_before_the_next():
    graph = path_graph(8)
    # m1 = 3 from nothing: 0, then 2 (1 is 0's neighbour), then 4
    assert expand_targets(graph, [], 3) == [0, 2, 4]
    assert expand_targets(graph, [0, 2, 4], 2) == [0, 2, 4, 6]


def test_false_transition_marks_a_macro_state_covered_and_it_is_skipped():
    # Fig. 8c of the paper: a false edge 0-4 makes 4 look reachable from 0, so it is never added
    # and the next stage jumps from 2 to 5.
    graph = path_graph(7, extra=[(0, 4)])
    assert full_curriculum(graph, 1, 1) == [[0], [0, 2], [0, 2, 5]]
    # Fig. 8d: more false edges, larger gaps
    graph = path_graph(9, extra=[(0, 4), (2, 5)])
    assert full_curriculum(graph, 1, 1) == [[0], [0, 2], [0, 2, 6], [0, 2, 6, 8]]


def test_branching_graph_adds_in_index_order():
    # A T: 0-1-2, 2-3-4 (up), 2-5-6 (down); indices follow discovery along each branch.
    graph = graph_from_edges(7, [(0, 1), (1, 2), (2, 3), (3, 4), (2, 5), (5, 6)])
    assert full_curriculum(graph, 2, 2) == [[0, 2], [0, 2, 4, 6]]


def test_existing_targets_order_is_kept_and_bad_targets_rejected():
    graph = path_graph(5)
    assert expand_targets(graph, [3, 0], 1)[:2] == [3, 0]
    with pytest.raises(ValueError, match="not a macro-state"):
        expand_targets(graph, [7], 1)


@st.composite
def graphs_and_targets(draw):
    n = draw(st.integers(1, 30))
    pairs = draw(st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1)), max_size=3 * n))
    adjacency = np.zeros((n, n), dtype=bool)
    for a, b in pairs:
        if a != b:
            adjacency[a, b] = adjacency[b, a] = True
    targets = draw(st.lists(st.integers(0, n - 1), unique=True, max_size=n))
    return adjacency, targets, draw(st.integers(0, 6))


@given(graphs_and_targets())
def test_expansion_only_grows_and_never_adds_a_covered_macro_state(case):
    adjacency, targets, count = case
    expanded = expand_targets(adjacency, targets, count)
    assert expanded[: len(targets)] == targets
    added = expanded[len(targets) :]
    assert len(added) <= count
    covered = set(targets)
    for t in targets:
        covered |= set(np.flatnonzero(adjacency[t]).tolist())
    for index in added:
        assert index not in covered
        assert index == min(set(range(len(adjacency))) - covered)  # the smallest uncovered
        covered |= {index} | set(np.flatnonzero(adjacency[index]).tolist())
    if len(added) < count:
        assert covered == set(range(len(adjacency)))


# --- TargetSet ----------------------------------------------------------------------------------
def make_targets(**overrides):
    params = {"initial_size": 2, "expand_count": 1, "sample_window": 2, "success_threshold": 0.5, "success_window": 4}
    params.update(overrides)
    return TargetSet(**params)


def test_initialise_samples_from_the_last_n_targets():
    graph = path_graph(12)
    targets = make_targets(initial_size=4, sample_window=2)
    assert targets.initialize(graph, frames=123) == [0, 2, 4, 6]
    assert targets.explore_targets == [4, 6]
    rng = np.random.default_rng(0)
    draws = {targets.sample_target(rng) for _ in range(200)}
    assert draws == {4, 6}
    assert targets.history[0].reason == "initial" and targets.history[0].frames == 123
    assert targets.stage == 0
    with pytest.raises(RuntimeError, match="already"):
        targets.initialize(graph)


def test_success_rule_needs_a_full_window_at_threshold():
    graph = path_graph(12)
    targets = make_targets()
    targets.initialize(graph)  # [0, 2]
    for reached in (True, True, True):
        targets.record_attempt(2, reached)
    assert targets.expansion_reason() is None  # 3 of 4 attempts in the window
    targets.record_attempt(0, False)
    assert targets.success_rate == 0.75
    assert targets.expansion_reason() == "success"
    assert targets.maybe_expand(graph, frames=500) == (4,)
    record = targets.history[-1]
    assert (record.stage, record.targets, record.reason, record.attempts, record.frames) == (1, (0, 2, 4), "success", 4, 500)
    assert record.success_rate == 0.75
    assert targets.expansion_reason() is None  # the window restarts at each stage


def test_a_success_rate_exactly_at_the_threshold_expands():
    graph = path_graph(12)
    targets = make_targets(success_threshold=0.5, success_window=4)
    targets.initialize(graph)
    for reached in (True, False, True, False):
        targets.record_attempt(2, reached)
    assert targets.success_rate == 0.5
    assert targets.expansion_reason() == "success"  # "reaches p": at p, not only above it


def test_failures_below_threshold_do_not_expand_and_old_targets_are_ignored():
    graph = path_graph(12)
    targets = make_targets(sample_window=1)
    targets.initialize(graph)  # [0, 2], explore window [2]
    assert not targets.record_attempt(0, True)  # 0 is not among the last n = 1 targets
    for reached in (True, False, False, False, True, False):
        assert targets.record_attempt(2, reached)
    assert targets.success_rate == 0.25  # window of the 4 most recent
    assert targets.maybe_expand(graph) == ()


def test_fixed_decision_budget_expands_after_d_decisions():
    graph = path_graph(12)
    targets = make_targets(decision_budget=10)
    targets.initialize(graph)
    targets.record_decisions(9)
    assert targets.expansion_reason() is None
    targets.record_decisions()
    assert targets.maybe_expand(graph) == (4,)
    assert targets.history[-1].reason == "budget" and targets.history[-1].decisions == 10
    assert targets.decisions_since_expansion == 0


def test_exponential_budget_doubles_per_stage():
    budget = ExponentialBudget(base=10_000, factor=2)
    assert [budget(i) for i in range(4)] == [10_000, 20_000, 40_000, 80_000]
    graph = path_graph(20)
    targets = make_targets(decision_budget=ExponentialBudget(base=3, factor=2))
    targets.initialize(graph)
    spent = []
    for _ in range(3):
        count = 0
        while not targets.maybe_expand(graph):
            targets.record_decisions()
            count += 1
        spent.append(count)
    assert spent == [3, 6, 12]
    assert [r.stage for r in targets.history] == [0, 1, 2, 3]


def test_when_everything_is_covered_the_stage_waits_for_the_graph_to_grow():
    graph = path_graph(3)
    targets = make_targets(initial_size=1, decision_budget=2)
    targets.initialize(graph)  # [0]
    targets.record_decisions(2)
    assert targets.maybe_expand(graph) == (2,)
    targets.record_decisions(2)
    assert targets.maybe_expand(graph) == ()  # 0..2 all covered
    assert targets.stage == 1 and targets.decisions_since_expansion == 2
    grown = path_graph(5)
    assert targets.maybe_expand(grown) == (4,)  # at once, counters were kept
    assert targets.history[-1].decisions == 2


def test_state_dict_round_trip():
    graph = path_graph(12)
    targets = make_targets(decision_budget=5)
    targets.initialize(graph)
    targets.record_attempt(2, True)
    targets.record_decisions(5)
    targets.maybe_expand(graph)
    targets.record_attempt(4, False)
    targets.record_decisions(2)
    clone = make_targets(decision_budget=5)
    clone.load_state_dict(targets.state_dict())
    assert clone.targets == targets.targets and clone.history == targets.history
    assert clone.decisions_since_expansion == 2 and clone.success_rate == 0.0


@pytest.mark.parametrize(
    "overrides, match",
    [
        ({"initial_size": 0}, "initial_size"),
        ({"expand_count": 0}, "expand_count"),
        ({"sample_window": 0}, "sample_window"),
        ({"success_threshold": 0.0}, "success_threshold"),
        ({"success_threshold": 1.5}, "success_threshold"),
        ({"success_window": 0}, "success_window"),
        ({"decision_budget": 0}, "decision_budget"),
        ({"decision_budget": 2.5}, "decision_budget"),
    ],
)
def test_bad_parameters_are_rejected_by_name(overrides, match):
    with pytest.raises((ValueError, TypeError), match=match):
        make_targets(**overrides)


def test_use_before_initialise_and_empty_graph_are_clear_errors():
    targets = make_targets()
    with pytest.raises(RuntimeError, match="initialize"):
        targets.sample_target(np.random.default_rng(0))
    with pytest.raises(ValueError, match="empty"):
        targets.initialize(StateGraph(delta=1.0))
    with pytest.raises(ValueError, match="base"):
        ExponentialBudget(base=0)


def test_fill_covered_adds_covered_macro_states_once_nothing_is_uncovered():
    graph = path_graph(6)  # 0-1-2-3-4-5: Algorithm 2 stops at [0, 2, 4]
    plain = make_targets(initial_size=3, decision_budget=1)
    plain.initialize(graph)
    plain.record_decisions(1)
    assert plain.targets == [0, 2, 4] and plain.maybe_expand(graph) == ()
    filled = make_targets(initial_size=3, expand_count=2, decision_budget=1, fill_covered=True)
    filled.initialize(graph)
    filled.record_decisions(1)
    assert filled.maybe_expand(graph) == (1, 3)  # smallest non-target indices
    filled.record_decisions(1)
    assert filled.maybe_expand(graph) == (5,)
    filled.record_decisions(1)
    assert filled.maybe_expand(graph) == ()


def test_fill_newest_adds_the_newest_non_targets_once_nothing_is_uncovered():
    graph = path_graph(6)  # 0-1-2-3-4-5: Algorithm 2 stops at [0, 2, 4]
    targets = make_targets(initial_size=3, expand_count=2, decision_budget=1)
    targets.initialize(graph)
    targets.record_decisions(1)
    assert targets.maybe_expand(graph) == () and targets.saturated  # without it: nothing
    targets.record_decisions(1)
    assert targets.maybe_expand(graph, fill_newest=True) == (5, 3)  # where the graph last grew first
    assert not targets.saturated
    targets.record_decisions(1)
    assert targets.maybe_expand(graph, fill_newest=True) == (1,)
    targets.record_decisions(1)
    assert targets.maybe_expand(graph, fill_newest=True) == () and targets.saturated


def test_on_the_17_chain_the_rewarding_end_is_a_target_only_with_fill_covered():
    # discovery order from the start s1: s1 -> index 0, s0 -> 1, s_k -> k for k >= 2
    index = {1: 0, 0: 1, **{k: k for k in range(2, 17)}}
    chain = graph_from_edges(17, [(index[k], index[k + 1]) for k in range(16)])
    assert index[16] not in full_curriculum(chain, 2, 1)[-1]  # targets s1, s3, ..., s15
    targets = make_targets(initial_size=2, expand_count=1, decision_budget=1, fill_covered=True)
    targets.initialize(chain)
    while True:
        targets.record_decisions(1)
        if not targets.maybe_expand(chain):
            break
    assert sorted(targets.targets) == list(range(17))


def test_a_fixed_target_set_is_stage_zero_and_refuses_a_target_outside_the_graph():
    graph = path_graph(6)
    targets = make_targets()
    targets.fix(graph, [4, 1])
    assert targets.targets == [4, 1] and [(r.stage, r.reason, r.targets) for r in targets.history] == [(0, "fixed", (4, 1))]
    with pytest.raises(ValueError, match="fixed target 6 is not a macro-state of the fixed graph"):
        make_targets().fix(graph, [0, 6])
