"""
The target set and its curriculum (Section 3.4.2, Algorithm 2).

:func:`expand_targets` is Algorithm 2 (ExpandT) exactly. :class:`TargetSet` adds the rule
around it: HC-explore targets are sampled from the last ``n`` targets; the set expands by ``K``
when those targets were reached with probability at least ``p`` over a window of attempts, or
after ``D`` high-level decisions since the last expansion. Every stage is kept in
:attr:`TargetSet.history`: the curriculum sequence.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any, Optional, Union

import numpy as np

from sb3_hacl.graph import StateGraph
from sb3_hacl.validation import check_float, check_int


def expand_targets(graph: Union[StateGraph, np.ndarray], targets: Sequence[int], count: int) -> list[int]:
    """
    Algorithm 2 (ExpandT): mark every target and its neighbours covered, then ``count`` times add
    the uncovered macro-state with the smallest index and mark it and its neighbours covered.

    A false transition in the graph marks a macro-state covered too early, so it is skipped
    (the paper's Fig. 8): that is the algorithm, not a bug.

    :param graph: a :class:`StateGraph` or a symmetric boolean adjacency matrix
    :param targets: the current target set (macro-state indices)
    :param count: how many macro-states to add (the paper's ``K``, or ``m1`` for the first call)
    :return: the expanded target set: ``targets`` followed by the added indices (fewer than
        ``count`` are added when every macro-state is covered)
    """
    adjacency = graph.adjacency if isinstance(graph, StateGraph) else np.asarray(graph, dtype=bool)
    check_int("count", count, minimum=0)
    n_macros = len(adjacency)
    covered = np.zeros(n_macros, dtype=bool)
    expanded = []
    for target in targets:
        if not 0 <= int(target) < n_macros:
            raise ValueError(f"target {target} is not a macro-state of the graph (0..{n_macros - 1})")
        expanded.append(int(target))
        covered[target] = True
        covered |= adjacency[target]
    for _ in range(count):
        uncovered = np.flatnonzero(~covered)
        if len(uncovered) == 0:
            break
        index = int(uncovered[0])
        expanded.append(index)
        covered[index] = True
        covered |= adjacency[index]
    return expanded


@dataclass(frozen=True)
class ExponentialBudget:
    """Decision budget ``D_i = base * factor**i`` for curriculum stage ``i`` (the paper's chain:
    ``10000 * 2**i``).

    :param base: decisions allowed in stage 0 (>= 1)
    :param factor: growth per stage (>= 1)
    """

    base: int = 10_000
    factor: float = 2.0

    def __post_init__(self) -> None:
        check_int("base", self.base, minimum=1)
        check_float("factor", self.factor, minimum=1.0)

    def __call__(self, stage: int) -> int:
        return round(self.base * self.factor**stage)


DecisionBudget = Union[None, int, Callable[[int], int]]


@dataclass(frozen=True)
class StageRecord:
    """One stage of the curriculum sequence.

    :param stage: 0 for the initial target set, then 1, 2, ...
    :param targets: the whole target set at this stage
    :param added: the macro-states added to reach it
    :param reason: ``"initial"``, ``"success"`` (the ``p`` rule), ``"budget"`` (the ``D`` rule) or
        ``"fixed"`` (NoCL)
    :param decisions: high-level decisions made in the previous stage
    :param attempts: target attempts counted in the previous stage's window
    :param success_rate: their success rate (``nan`` without attempts)
    :param n_macros: macro-states in the graph at the expansion
    :param frames: environment steps at the expansion, where the caller says
    """

    stage: int
    targets: tuple[int, ...]
    added: tuple[int, ...]
    reason: str
    decisions: int
    attempts: int
    success_rate: float
    n_macros: int
    frames: Optional[int] = None


class TargetSet:
    """
    The growing target set and its expansion rule.

    :param initial_size: macro-states in the first target set (the paper's ``m1``, >= 1)
    :param expand_count: macro-states added per expansion (``K``, >= 1)
    :param sample_window: HC-explore targets are drawn from the last ``n`` targets (``n``, >= 1)
    :param success_threshold: expand when the target success rate reaches ``p`` (in (0, 1])
    :param success_window: attempts the success rate is measured over (>= 1); the rule waits
        for this many attempts since the last expansion, then uses the most recent ones
    :param decision_budget: the paper's ``D``: ``None`` (no budget), a fixed number of
        decisions, or a callable ``stage -> decisions`` such as :class:`ExponentialBudget`
    :param fill_covered: our extension, off by default: when Algorithm 2 finds no uncovered
        macro-state, add the smallest-index macro-states that are not targets yet. Without it a
        macro-state that is only ever a neighbour of targets never becomes one: on the 17-state
        chain that is the rewarding end ``s16`` (targets ``s1, s3, ..., s15``)
    """

    def __init__(
        self,
        initial_size: int,
        expand_count: int,
        sample_window: int,
        success_threshold: float,
        success_window: int = 20,
        decision_budget: DecisionBudget = None,
        fill_covered: bool = False,
    ) -> None:
        self.initial_size = check_int("initial_size", initial_size, minimum=1)
        self.expand_count = check_int("expand_count", expand_count, minimum=1)
        self.sample_window = check_int("sample_window", sample_window, minimum=1)
        self.success_threshold = check_float(
            "success_threshold", success_threshold, minimum=0.0, maximum=1.0, min_inclusive=False
        )
        self.success_window = check_int("success_window", success_window, minimum=1)
        if decision_budget is not None and not callable(decision_budget):
            check_int("decision_budget", decision_budget, minimum=1)
        self.decision_budget = decision_budget
        self.fill_covered = bool(fill_covered)
        self.targets: list[int] = []
        self.history: list[StageRecord] = []
        self.decisions_since_expansion = 0
        self._attempts: deque[bool] = deque(maxlen=self.success_window)
        self._attempts_total = 0
        #: target -> ``[attempts, reached]`` over the whole run, window or not (what the plots show)
        self.tallies: dict[int, list[int]] = {}
        #: the rule held at its last test but nothing could be added: every macro-state is covered
        #: (and, with ``fill_covered``, a target); cleared by the next expansion
        self.saturated = False

    # --- queries -------------------------------------------------------------------------------
    @property
    def initialized(self) -> bool:
        return bool(self.history)

    @property
    def stage(self) -> int:
        """Current curriculum stage (0 after the initial ExpandT(m1))."""
        return len(self.history) - 1

    def __len__(self) -> int:
        return len(self.targets)

    def __contains__(self, index: object) -> bool:
        return index in self.targets

    @property
    def explore_targets(self) -> list[int]:
        """The last ``n`` targets: those HC-explore is sent to."""
        return self.targets[-self.sample_window :]

    @property
    def success_rate(self) -> float:
        """Success rate over the current window (``nan`` without attempts)."""
        return float(np.mean(self._attempts)) if self._attempts else float("nan")

    def current_budget(self) -> Optional[int]:
        """Decisions allowed in the current stage, or ``None`` without a budget."""
        if self.decision_budget is None:
            return None
        if callable(self.decision_budget):
            return check_int("decision_budget(stage)", self.decision_budget(self.stage), minimum=1)
        return int(self.decision_budget)

    # --- updates -------------------------------------------------------------------------------
    def initialize(self, graph: StateGraph, frames: Optional[int] = None) -> list[int]:
        """ExpandT(m1) on the empty set (Algorithm 3, line 3)."""
        if self.initialized:
            raise RuntimeError("the target set is already initialised")
        if graph.n_macros == 0:
            raise ValueError("the state graph is empty: seed it with random-walk trajectories first")
        self.targets = expand_targets(graph, [], self.initial_size)
        self._record(graph, tuple(self.targets), "initial", frames)
        return list(self.targets)

    def sample_target(self, rng: np.random.Generator) -> int:
        """Draw an HC-explore target uniformly from the last ``n`` targets."""
        self._require_initialized()
        window = self.explore_targets
        return window[int(rng.integers(len(window)))]

    def record_attempt(self, target: int, reached: bool) -> bool:
        """
        Count one high-level episode's attempt at ``target``.

        :return: whether it was counted: attempts at targets outside the current last-``n``
            window (e.g. drawn before an expansion) are ignored
        """
        self._require_initialized()
        tally = self.tallies.setdefault(int(target), [0, 0])
        tally[0] += 1
        tally[1] += int(bool(reached))
        if target not in self.explore_targets:
            return False
        self._attempts.append(bool(reached))
        self._attempts_total += 1
        return True

    def record_decisions(self, count: int = 1) -> None:
        """Count high-level decisions (subgoal choices) towards the budget ``D``."""
        self.decisions_since_expansion += check_int("count", count, minimum=0)

    def expansion_reason(self) -> Optional[str]:
        """``"success"`` or ``"budget"`` if the rule says expand now, else ``None``."""
        self._require_initialized()
        if len(self._attempts) >= self.success_window and self.success_rate >= self.success_threshold:
            return "success"
        budget = self.current_budget()
        if budget is not None and self.decisions_since_expansion >= budget:
            return "budget"
        return None

    def maybe_expand(self, graph: StateGraph, frames: Optional[int] = None, fill_newest: bool = False) -> tuple[int, ...]:
        """
        Apply the rule: if it holds, ExpandT(K). When nothing can be added (every macro-state is
        covered), the stage and its counters stay, so the set grows as soon as the graph does.

        :param fill_newest: when Algorithm 2 adds fewer than ``K``, add the newest macro-states
            that are not targets yet (the highest indices: where the graph last grew), as a frozen
            curriculum's ``stall_fill`` asks
        :return: the added macro-states (empty if none)
        """
        reason = self.expansion_reason()
        if reason is None:
            return ()
        expanded = expand_targets(graph, self.targets, self.expand_count)
        if (self.fill_covered or fill_newest) and len(expanded) - len(self.targets) < self.expand_count:
            chosen = set(expanded)
            spare = [i for i in range(graph.n_macros) if i not in chosen]
            if fill_newest and not self.fill_covered:
                spare.reverse()
            expanded += spare[: self.expand_count - (len(expanded) - len(self.targets))]
        added = tuple(expanded[len(self.targets) :])
        self.saturated = not added
        if not added:
            return ()
        self.targets = expanded
        self._record(graph, added, reason, frames)
        return added

    def fix(self, graph: StateGraph, targets: Sequence[int]) -> None:
        """
        A fixed target set (HACL-NoCL): ``targets`` as stage 0, recorded as ``"fixed"``; it never expands.

        :raises ValueError: for a target that is not a macro-state of ``graph``
        """
        for target in targets:
            if not 0 <= target < graph.n_macros:
                raise ValueError(f"fixed target {target} is not a macro-state of the fixed graph (0..{graph.n_macros - 1})")
        self.targets = [int(t) for t in targets]
        self.history = []
        self._record(graph, tuple(self.targets), "fixed", 0)

    def _record(self, graph: StateGraph, added: tuple[int, ...], reason: str, frames: Optional[int]) -> None:
        self.history.append(
            StageRecord(
                stage=len(self.history),
                targets=tuple(self.targets),
                added=added,
                reason=reason,
                decisions=self.decisions_since_expansion,
                attempts=len(self._attempts),
                success_rate=self.success_rate,
                n_macros=graph.n_macros,
                frames=frames,
            )
        )
        self.decisions_since_expansion = 0
        self._attempts.clear()

    def _require_initialized(self) -> None:
        if not self.initialized:
            raise RuntimeError("the target set is not initialised: call initialize(graph) first")

    # --- state ---------------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """The mutable state as plain values (the parameters are the constructor's)."""
        return {
            "targets": list(self.targets),
            "history": [asdict(record) for record in self.history],
            "decisions_since_expansion": self.decisions_since_expansion,
            "attempts": list(self._attempts),
            "attempts_total": self._attempts_total,
            "tallies": {str(target): list(tally) for target, tally in self.tallies.items()},
            "saturated": self.saturated,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` returned."""
        self.targets = [int(t) for t in state["targets"]]
        self.history = [
            StageRecord(**{**record, "targets": tuple(record["targets"]), "added": tuple(record["added"])})
            for record in state["history"]
        ]
        self.decisions_since_expansion = int(state["decisions_since_expansion"])
        self._attempts = deque((bool(a) for a in state["attempts"]), maxlen=self.success_window)
        self._attempts_total = int(state["attempts_total"])
        # files written before the tallies existed have none
        self.tallies = {int(target): [int(a), int(r)] for target, (a, r) in state.get("tallies", {}).items()}
        saturated = state.get("saturated", False)  # files written before it existed: not known to be saturated
        if not isinstance(saturated, bool):
            raise ValueError(f"the saved target set's saturated flag must be true or false, got {saturated!r}")
        self.saturated = saturated

    def target_success_rates(self) -> dict[int, float]:
        """Each target's success rate over all its attempts so far (targets never attempted are left out)."""
        return {target: reached / attempts for target, (attempts, reached) in self.tallies.items() if attempts}
