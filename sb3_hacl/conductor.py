"""
High-level conductors (Section 3.2): HC-explore, HC-exploit and the random one.

A conductor picks the next subgoal among the target set. Tables are indexed by *slots*, the
positions of macro-states in the target set (append-only, so a slot always means the same
macro-state), not by macro-state index, which keeps tables small: ``max_targets`` slots instead
of ``max_macros``. Only the first ``n_t`` slots (the live target set) can be chosen.

The context of a decision is ``(target slot, previous-subgoal slot)``: the paper's
``A(t, m1, m2)`` for HC-explore. HC-exploit has no target and uses target slot 0 (its
``A(m1, m2)``). The previous subgoal ``m1`` is the last subgoal *reached* in the episode, or
``START`` (slot ``max_targets``) before any.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Optional

import numpy as np

from sb3_hacl.validation import check_float, check_int


@dataclass(frozen=True)
class Decision:
    """One high-level decision and what it earned.

    :param target: target slot of the context (0 for HC-exploit)
    :param previous: previous-subgoal slot of the context (``START`` before any)
    :param action: the chosen subgoal slot
    :param n_live: target-set size when it was taken (the action mask)
    :param reward: the conductor's reward for it (Eq. 2 for HC-explore, extrinsic for HC-exploit)
    """

    target: int
    previous: int
    action: int
    n_live: int
    reward: float


class TabularConductor:
    """
    A tabular actor-critic over target-set slots, trained with A2C-style updates: discounted
    returns over a high-level episode (bootstrapped by the critic if it did not end), advantage
    ``R - V``, a softmax policy-gradient step on the logits with an entropy bonus ``beta``
    (Eqs. 3-5), and a step of the critic towards ``R``.

    :param max_targets: slots (the table size ``T``)
    :param n_target_contexts: ``T`` for HC-explore (conditioned on the target), 1 for HC-exploit
    :param learning_rate: step size of both tables
    :param gamma: discount per decision
    :param entropy: entropy weight ``beta``
    :param normalize_advantage: divide the actor's advantage by its running RMS, so that the step
        size does not depend on the reward scale (rewards of 10 on the chain, 1 in the mazes)
    """

    def __init__(
        self,
        max_targets: int,
        n_target_contexts: int,
        learning_rate: float,
        gamma: float,
        entropy: float,
        normalize_advantage: bool = False,
    ) -> None:
        self.max_targets = check_int("max_targets", max_targets, minimum=1)
        self.n_target_contexts = check_int("n_target_contexts", n_target_contexts, minimum=1)
        self.learning_rate = check_float("learning_rate", learning_rate, minimum=0.0, min_inclusive=False)
        self.gamma = check_float("gamma", gamma, minimum=0.0, maximum=1.0)
        self.entropy = check_float("entropy", entropy, minimum=0.0)
        shape = (self.n_target_contexts, self.max_targets + 1)
        self.logits = np.zeros((*shape, self.max_targets))
        self.values = np.zeros(shape)
        self.updates = 0
        self.normalize_advantage = bool(normalize_advantage)
        self.advantage_rms = 1.0

    @property
    def start(self) -> int:
        """The previous-subgoal slot before any subgoal was reached."""
        return self.max_targets

    def probabilities(self, target: int, previous: int, n_live: int) -> np.ndarray:
        """The policy over the first ``n_live`` slots in a context."""
        logits = self.logits[target, previous, :n_live]
        shifted = np.exp(logits - logits.max())
        return shifted / shifted.sum()

    def act(self, target: int, previous: int, n_live: int, rng: np.random.Generator, deterministic: bool = False) -> int:
        """Choose a subgoal slot among the first ``n_live``."""
        if n_live < 1:
            raise ValueError("the target set is empty: nothing to choose from")
        if deterministic:
            return int(np.argmax(self.logits[target, previous, :n_live]))
        probs = self.probabilities(target, previous, n_live)
        return int(min(np.searchsorted(np.cumsum(probs), rng.random() * probs.sum(), side="right"), n_live - 1))

    def value(self, target: int, previous: int) -> float:
        return float(self.values[target, previous])

    def update(self, decisions: Sequence[Decision], bootstrap: float = 0.0) -> None:
        """
        One A2C update from a high-level episode (or a segment of one).

        :param decisions: the decisions in order, with their rewards
        :param bootstrap: value of the state after the last decision (0 if the episode ended)
        """
        running = float(bootstrap)
        for decision in reversed(decisions):
            running = decision.reward + self.gamma * running
            t, m, a, n = decision.target, decision.previous, decision.action, decision.n_live
            advantage = running - self.values[t, m]
            if self.normalize_advantage:
                self.advantage_rms = float(np.sqrt(0.99 * self.advantage_rms**2 + 0.01 * advantage**2))
            self._step(t, m, a, n, advantage, self.entropy)
        self.updates += 1

    def _step(self, t: int, m: int, a: int, n: int, advantage: float, entropy_weight: float) -> None:
        """One actor step towards action ``a`` in context ``(t, m)`` (its entropy bonus weighted) and one critic step."""
        actor_advantage = advantage / max(self.advantage_rms, 1e-3) if self.normalize_advantage else advantage
        probs = self.probabilities(t, m, n)
        gradient = -actor_advantage * probs
        gradient[a] += actor_advantage
        if entropy_weight:
            log_probs = np.log(np.maximum(probs, 1e-300))
            entropy = -float(np.sum(probs * log_probs))
            gradient += entropy_weight * (-probs * (log_probs + entropy))
        self.logits[t, m, :n] += self.learning_rate * gradient
        self.values[t, m] += self.learning_rate * advantage

    def imitate(self, decisions: Sequence[Decision], bootstrap: float = 0.0) -> int:
        """
        Self-imitation (Oh et al., 2018) from someone else's episode: for each decision whose
        discounted return ``R`` beat the critic, ``R > V``, a policy-gradient step towards it with
        advantage ``R - V`` (no entropy term) and a critic step towards ``R``; the others are left.

        :param decisions: the episode's decisions in order, with their rewards
        :param bootstrap: value of the state after the last decision (0 if the episode ended)
        :return: how many decisions were imitated
        """
        running, imitated = float(bootstrap), 0
        for decision in reversed(decisions):
            running = decision.reward + self.gamma * running
            t, m, a, n = decision.target, decision.previous, decision.action, decision.n_live
            advantage = running - self.values[t, m]
            if advantage > 0:
                self._step(t, m, a, n, advantage, 0.0)
                imitated += 1
        return imitated

    # --- the live block: snapshots for other processes, and what a file stores -----------------------
    def live_block(self, n_live: int) -> tuple[np.ndarray, np.ndarray]:
        """
        Copies of the part of the tables the first ``n_live`` slots use: the logits
        ``(min(n_live, T_ctx), n_live + 1, n_live)`` and the values ``(min(n_live, T_ctx), n_live + 1)``,
        whose last row is the START context. Every decision so far had at most ``n_live`` live
        slots (the target set only grows), so nothing outside it ever left its initial zero.
        """
        rows = np.r_[0:n_live, self.start]
        targets = min(n_live, self.n_target_contexts)
        return self.logits[:targets][:, rows, :n_live], self.values[:targets][:, rows]

    def block_is_whole(self, n_live: int) -> bool:
        """Whether every non-zero entry of the tables lies in :meth:`live_block` (what a file may then store alone)."""
        logits, values = self.live_block(n_live)
        return bool(
            np.count_nonzero(logits) == np.count_nonzero(self.logits)
            and np.count_nonzero(values) == np.count_nonzero(self.values)
        )

    def live_state_dict(self, n_live: int) -> dict[str, Any]:
        """The live block in float32 (for pushing to worker envs)."""
        logits, values = self.live_block(n_live)
        return {"n_live": n_live, "logits": logits.astype(np.float32), "values": values.astype(np.float32)}

    def load_live_state_dict(self, state: dict[str, Any]) -> None:
        """Write a live block (:meth:`live_state_dict`, or a file's float64 one) into the tables."""
        n_live = int(state["n_live"])
        rows = np.r_[0:n_live, self.start]
        targets = state["logits"].shape[0]
        self.logits[:targets][:, rows, :n_live] = state["logits"]
        self.values[:targets][:, rows] = state["values"]

    def state_dict(self) -> dict[str, Any]:
        return {
            "logits": self.logits.copy(),
            "values": self.values.copy(),
            "updates": self.updates,
            "advantage_rms": self.advantage_rms,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state["logits"].shape != self.logits.shape or state["values"].shape != self.values.shape:
            raise ValueError(
                f"conductor tables have shape {state['logits'].shape}, expected {self.logits.shape}; "
                "max_targets differs from the saved one"
            )
        logits, values = np.array(state["logits"], dtype=float), np.array(state["values"], dtype=float)
        if not (np.all(np.isfinite(logits)) and np.all(np.isfinite(values))):
            raise ValueError("conductor tables hold NaN or infinite values")
        self.logits, self.values = logits, values
        self.updates = check_int("conductor updates", state.get("updates", 0), minimum=0)
        rms = state.get("advantage_rms", 1.0)
        self.advantage_rms = check_float("conductor advantage_rms", rms, minimum=0.0)


def expand_live_block(
    logits: np.ndarray, values: np.ndarray, n_live: int, n_target_contexts: int, max_targets: int
) -> tuple[np.ndarray, np.ndarray]:
    """
    Whole tables from a :meth:`TabularConductor.live_block` (zeros elsewhere, as they were).

    :raises ValueError: if the block's shapes are not those of ``n_live`` live slots
    """
    targets = min(n_live, n_target_contexts)
    if logits.shape != (targets, n_live + 1, n_live) or values.shape != (targets, n_live + 1):
        raise ValueError(
            f"a live block of {n_live} slots has shapes ({targets}, {n_live + 1}, {n_live}) and ({targets}, {n_live + 1}), "
            f"got {logits.shape} and {values.shape}"
        )
    full_logits = np.zeros((n_target_contexts, max_targets + 1, max_targets))
    full_values = np.zeros((n_target_contexts, max_targets + 1))
    rows = np.r_[0:n_live, max_targets]
    full_logits[:targets][:, rows, :n_live] = logits
    full_values[:targets][:, rows] = values
    return full_logits, full_values


class RandomConductor(TabularConductor):
    """The paper's HACL-random: a uniform choice among the live slots; learns nothing."""

    def act(self, target: int, previous: int, n_live: int, rng: np.random.Generator, deterministic: bool = False) -> int:
        if n_live < 1:
            raise ValueError("the target set is empty: nothing to choose from")
        return int(rng.integers(n_live))

    def update(self, decisions: Sequence[Decision], bootstrap: float = 0.0) -> None:
        self.updates += 1


def make_conductor(
    kind: str,
    max_targets: int,
    explore: bool,
    learning_rate: float,
    gamma: float,
    entropy: float,
    normalize_advantage: bool = False,
) -> TabularConductor:
    """HC-explore (``explore=True``, conditioned on the target) or HC-exploit, tabular or random."""
    cls: Optional[type[TabularConductor]] = {"tabular": TabularConductor, "random": RandomConductor}.get(kind)
    if cls is None:
        raise ValueError(f"conductor must be 'tabular' or 'random', got {kind!r}")
    return cls(max_targets, max_targets if explore else 1, learning_rate, gamma, entropy, normalize_advantage)
