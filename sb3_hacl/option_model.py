"""
A model of the options, for HC-exploit (``config.exploit_model``, our extension): what every
option so far did, explorers' and exploiters' alike, counted per HC-exploit context, and the
values that value iteration on those counts gives.

HC-exploit's context is the previous subgoal reached, ``m`` (a target slot, or ``START``); its
action is a subgoal slot ``g``. An option from ``(m, g)`` either reaches ``g`` (the next context is
``g``) or not (it stays ``m``), earns an extrinsic reward, and may end the episode for good. The
counts estimate, for each ``(m, g)``: the chance ``p`` of reaching ``g``, the mean reward ``r`` and
the chance ``e`` of a terminal end. The option-level Bellman equation on them,

``Q(m, g) = r + gamma * (1 - e) * (p * V(g) + (1 - p) * V(m))``, ``V(m) = max_g Q(m, g)``

over the pairs seen, is solved by value iteration. Every option counts, whoever chose it: the
explorers' options are samples of the same dynamics (the executor does not know the role), which
is what an exploiter whose reward is rare cannot learn from alone.

With ``optimism`` ``n`` > 0 (``config.exploit_optimism``) the model explores as R-max does (Brafman
and Tennenholtz, 2002): a pair counted fewer than ``n`` times is not yet known, and its ``Q`` is the
optimistic ``V_opt = R / (1 - gamma)``, with ``R`` the largest reward one option has earned so far.
HC-exploit then tries every subgoal of every context it reaches ``n`` times before it trusts the
counts, so the way back from a state the exploiters rarely reach (the chain's end) is tried as
soon as they reach it. Among equal values the greedy choice takes the pair counted least.
"""

from __future__ import annotations

from typing import Any, Optional

import numpy as np

from sb3_hacl.validation import check_float, check_int

#: the model's count tables, in :meth:`OptionModel.state_dict`
TABLES = ("count", "reached", "reward", "terminal")
#: with optimism: how much larger the known best's logit is than the optimistic best's
KNOWN_MARGIN = 1e-3


class OptionModel:
    """
    :param max_targets: target slots ``T``; contexts are the ``T`` slots and ``START`` (row ``T``)
    :param gamma: discount per decision (the conductors' ``gamma``)
    :param optimism: ``n``: a pair counted fewer times is valued at ``V_opt`` (R-max); 0: off, a
        pair never seen is not a choice
    """

    def __init__(self, max_targets: int, gamma: float, optimism: int = 0) -> None:
        self.max_targets = check_int("max_targets", max_targets, minimum=1)
        self.gamma = check_float("gamma", gamma, minimum=0.0, maximum=1.0)
        self.optimism = check_int("optimism", optimism, minimum=0)
        shape = (self.max_targets + 1, self.max_targets)
        self.count = np.zeros(shape)
        self.reached = np.zeros(shape)
        self.reward = np.zeros(shape)
        self.terminal = np.zeros(shape)
        #: the largest extrinsic reward one option has earned (``R`` of ``V_opt``); 0 before any
        self.best_reward = 0.0

    @property
    def start(self) -> int:
        return self.max_targets

    def record(self, previous: int, subgoal: int, reached: bool, extrinsic: float, terminal: bool) -> None:
        """
        One option's outcome.

        :param previous: the context ``m`` it was chosen in
        :param subgoal: its subgoal slot ``g``
        :param reached: whether it reached ``g``
        :param extrinsic: the extrinsic reward it earned
        :param terminal: whether the episode ended for good with it (a step limit is not an end)
        """
        self.count[previous, subgoal] += 1
        self.reached[previous, subgoal] += bool(reached)
        self.reward[previous, subgoal] += float(extrinsic)
        self.terminal[previous, subgoal] += bool(terminal)
        self.best_reward = max(self.best_reward, float(extrinsic))

    def optimistic_value(self, n_live: int) -> float:
        """``V_opt = R / (1 - gamma)`` (``R * (n_live + 1)`` decisions' worth when ``gamma`` is 1)."""
        horizon = 1.0 / (1.0 - self.gamma) if self.gamma < 1.0 else float(n_live + 1)
        return self.best_reward * horizon

    def q_values(self, n_live: int, sweeps: int = 0, optimistic: bool = True) -> np.ndarray:
        """
        ``Q`` over the contexts ``(n_live + 1, n_live)`` (the last row is ``START``), ``-inf`` where
        no option was seen, by value iteration from zero values. With ``optimism``, a pair counted
        fewer than ``optimism`` times is ``V_opt`` instead (:meth:`optimistic_value`).

        :param optimistic: ``False``: the counts alone, every pair seen once known (what the model
            knows, without its exploration)

        :param n_live: the live target slots
        :param sweeps: Bellman sweeps (0: ``4 * (n_live + 1)``, enough for a value to cross the live set)
        """
        rows = np.r_[0:n_live, self.start]
        count = self.count[rows, :n_live]
        optimism = self.optimism if optimistic else 0
        seen = count >= max(optimism, 1)
        unseen = -np.inf if optimism == 0 else self.optimistic_value(n_live)
        safe = np.maximum(count, 1)
        p, r, e = self.reached[rows, :n_live] / safe, self.reward[rows, :n_live] / safe, self.terminal[rows, :n_live] / safe
        values = np.zeros(n_live + 1)  # by row: slot k is row k, START is row n_live
        q = np.full((n_live + 1, n_live), -np.inf)
        for _ in range(sweeps or 4 * (n_live + 1)):
            stay = values[:, None]
            q = np.where(seen, r + self.gamma * (1 - e) * (p * values[None, :n_live] + (1 - p) * stay), unseen)
            new = np.where(np.isfinite(q).any(axis=1), q.max(axis=1, initial=-np.inf), 0.0)
            if np.allclose(new, values, rtol=0.0, atol=1e-9):
                values = new
                break
            values = new
        return q

    def greedy_logits(self, n_live: int, greedy_share: float, q: Optional[np.ndarray] = None) -> np.ndarray:
        """
        Conductor logits ``(n_live + 1, n_live)`` that choose each context's best subgoal with
        probability ``greedy_share`` and the others uniformly (a context with nothing seen: uniform).
        Of equal best values the lowest slot is the best.

        With ``optimism`` there are two bests: the optimistic one (of equal values, the pair counted
        least, so that untried pairs are tried in turn) and the known one, by the counts alone.
        Where they differ, each takes half of ``greedy_share`` while training, and the known one
        has the (slightly) larger logit, so that the greedy policy (evaluation) takes what the
        model knows and only training explores.

        :param q: :meth:`q_values` of ``n_live``, where the caller has them already (else computed)
        """
        q = self.q_values(n_live) if q is None else q
        logits = np.zeros_like(q)
        if n_live < 2:
            return logits
        boost = np.log(greedy_share * (n_live - 1) / (1.0 - greedy_share))
        known = np.isfinite(q).any(axis=1)
        if not self.optimism:
            best = np.argmax(q, axis=1)
            logits[np.flatnonzero(known), best[known]] = boost
            return logits
        rows = np.r_[0:n_live, self.start]
        tied = np.isfinite(q) & (q >= q.max(axis=1, keepdims=True, initial=-np.inf) - 1e-12)
        explore = np.argmin(np.where(tied, self.count[rows, :n_live], np.inf), axis=1)
        plain = self.q_values(n_live, optimistic=False)
        best = np.where(np.isfinite(plain).any(axis=1), np.argmax(plain, axis=1), explore)
        # two bests: each takes half the greedy share (with two slots, half each)
        split = np.log(greedy_share * (n_live - 2) / (2.0 * (1.0 - greedy_share))) if n_live > 2 else 0.0
        for row in np.flatnonzero(known):
            if explore[row] == best[row]:
                logits[row, best[row]] = boost
            else:
                logits[row, explore[row]] = split
                logits[row, best[row]] = split + KNOWN_MARGIN
        return logits

    # --- persistence: the live block, as JSON lists ---------------------------------------------------
    def state_dict(self, n_live: int) -> dict[str, Any]:
        """The counts of the first ``n_live`` slots' contexts and subgoals (nothing else was ever counted)."""
        rows = np.r_[0:n_live, self.start]
        tables = {name: getattr(self, name)[rows, :n_live].tolist() for name in TABLES}
        return {"n_live": n_live, "best_reward": self.best_reward, **tables}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`; every table is checked (shape, finite, counts within counts)."""
        n_live = state.get("n_live")
        if isinstance(n_live, bool) or not isinstance(n_live, int) or not 0 <= n_live <= self.max_targets:
            raise ValueError(f"the option model's n_live must be an integer in 0..{self.max_targets}, got {n_live!r}")
        tables = {}
        for name in TABLES:
            try:
                table = np.asarray(state[name], dtype=float)
            except (KeyError, TypeError, ValueError):
                raise ValueError(f"the option model's {name!r} table is missing or not numbers") from None
            if table.shape != (n_live + 1, n_live) and not (n_live == 0 and table.size == 0):
                raise ValueError(f"the option model's {name!r} table has shape {table.shape}, expected {(n_live + 1, n_live)}")
            tables[name] = table.reshape(n_live + 1, n_live)
        count = tables["count"]
        if not all(np.all(np.isfinite(t)) for t in tables.values()):
            raise ValueError("the option model's tables hold NaN or infinite values")
        if np.any(count < 0) or np.any(count != np.round(count)):
            raise ValueError("the option model's counts must be whole numbers >= 0")
        for name in ("reached", "terminal"):
            if np.any(tables[name] < 0) or np.any(tables[name] > count):
                raise ValueError(f"the option model's {name!r} counts must lie between 0 and the option counts")
        best_reward = state.get("best_reward", 0.0)  # absent in files of the first model (no optimism)
        if isinstance(best_reward, bool) or not isinstance(best_reward, (int, float)) or not 0 <= best_reward < np.inf:
            raise ValueError(f"the option model's best_reward must be a finite number >= 0, got {best_reward!r}")
        rows = np.r_[0:n_live, self.start]
        for name in TABLES:
            full = np.zeros((self.max_targets + 1, self.max_targets))
            full[rows, :n_live] = tables[name]
            setattr(self, name, full)
        self.best_reward = float(best_reward)
