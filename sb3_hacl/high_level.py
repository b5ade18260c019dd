"""
The high level of the paper: the high-level conductors (HC-explore and HC-exploit) with the
state graph and the target set they act on, and how reports from the envs change them.

One :class:`HighLevel` is authoritative (the one :class:`~sb3_hacl.callbacks.HACLCallback`
owns: the single writer). Envs in the same process hold a reference to it; envs in other
processes hold a replica refreshed from :meth:`HighLevel.snapshot`. Macro-state indices and
target slots are the owner's, so every env agrees on them.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import warnings
from collections import deque
from collections.abc import Sequence
from typing import Any, Optional

import numpy as np

from sb3_hacl.conductor import Decision, TabularConductor, make_conductor
from sb3_hacl.config import HACLConfig
from sb3_hacl.curriculum import TargetSet
from sb3_hacl.graph import StateGraph
from sb3_hacl.option_model import OptionModel
from sb3_hacl.rewards import explore_reward
from sb3_hacl.type_aliases import EXPLOIT, EXPLORE, OptionReport

#: with ``config.exploit_model``: options counted between two refreshes of HC-exploit's choices
MODEL_REFRESH = 50
#: ... and the probability that a training HC-exploit takes its context's best subgoal
MODEL_GREEDY_SHARE = 0.9


class HighLevel:
    """
    :param config: the hyperparameters
    :param graph: a graph to start from (NoCL passes the saved one); a new empty graph otherwise
    """

    def __init__(self, config: HACLConfig, graph: Optional[StateGraph] = None) -> None:
        self.config = config
        if graph is None and config.fixed_graph is not None:
            graph = StateGraph.load(config.fixed_graph)
        self.graph = graph if graph is not None else StateGraph(config.delta, config.clip_length, config.max_macros)
        self.targets = TargetSet(
            config.initial_targets,
            config.expand_count,
            config.sample_window,
            config.success_threshold,
            config.success_window,
            config.budget(),
            config.fill_covered,
        )
        self.fixed_targets = config.fixed_targets is not None
        if self.fixed_targets:
            self._install_fixed_targets(config.fixed_targets)  # type: ignore[arg-type]
        kind, lr = config.conductor, config.conductor_lr
        self.conductors: dict[str, TabularConductor] = {
            EXPLORE: make_conductor(
                kind, config.max_targets, True, lr, config.gamma, config.entropy, config.normalize_advantage
            ),
            EXPLOIT: make_conductor(
                kind, config.max_targets, False, lr, config.gamma, config.entropy, config.normalize_advantage
            ),
        }
        #: HC-exploit's model of the options (``config.exploit_model``), else ``None``
        self.option_model = _option_model(config)
        self._model_records = 0
        self.seed_frames = 0
        #: frames of the explorers' random walks (``config.probe_walk``): environment steps that are not SB3 steps
        self.walk_frames = 0
        #: the best one-step extrinsic reward reported so far and where the agent was (the planner's destination)
        self.best_reward = 0.0
        self.best_reward_position: Optional[tuple[float, ...]] = None
        #: HC-explore's arrivals at each target slot (``target_sampling="count"`` draws by them)
        self.arrivals = np.zeros(config.max_targets, dtype=np.int64)
        self._pending: dict[tuple[int, str], list[Decision]] = {}  # by (env, role): a conductor trains on its own decisions
        #: by env: an explorer's decisions in its real episode so far, for HC-exploit (``config.exploit_imitation``)
        self._imitation: dict[int, list[Decision]] = {}
        self._option_stats: deque[tuple[bool, int]] = deque(maxlen=500)
        self._capacity_warned = False
        #: how far probes reach, in units of ``probe_distance`` (``config.probe_widening``)
        self.probe_scale = 1
        #: HC-explore arrivals at their targets since the graph last grew (``probe_widening``, ``stall_draw``)
        self._arrivals_since_growth = 0
        #: HC-explore draws any live target (``config.stall_draw``); the owner sets it, replicas load it
        self.stalled = False

    # --- read access used by the wrappers ------------------------------------------------------------
    @property
    def ready(self) -> bool:
        """Whether there is a target set to choose subgoals from."""
        return len(self.targets.targets) > 0

    @property
    def n_live(self) -> int:
        return min(len(self.targets), self.config.max_targets)

    def macro_of_slot(self, slot: int) -> int:
        return self.targets.targets[slot]

    def explore_slots(self) -> list[int]:
        """Slots HC-explore draws its target from: the last ``n`` of the live target set."""
        n_live = self.n_live
        return list(range(max(0, n_live - self.config.sample_window), n_live))

    def draw_explore_target(self, rng: np.random.Generator) -> int:
        """HC-explore's next target slot, by ``config.target_sampling``."""
        sampling = self.config.target_sampling
        after_reward = sampling == "count-after-reward" and self.best_reward_position is not None
        if sampling == "count" or after_reward or self.stalled:
            weights = 1.0 / np.sqrt(1.0 + self.arrivals[: self.n_live])
            return int(rng.choice(self.n_live, p=weights / weights.sum()))
        slots = self.explore_slots()
        return slots[int(rng.integers(len(slots)))]

    def slot_of(self, macro: int) -> Optional[int]:
        """The live target slot holding macro-state ``macro`` (``None`` if it is not a live target)."""
        targets = self.targets.targets
        for slot in range(self.n_live):
            if targets[slot] == macro:
                return slot
        return None

    # --- the planner (config.planning) ------------------------------------------------------------------
    def reward_macro(self) -> int:
        """The macro-state nearest where the best extrinsic reward was seen (-1 before any)."""
        if self.best_reward_position is None or self.graph.n_macros == 0:
            return -1
        return self.graph.nearest_index(np.asarray(self.best_reward_position, dtype=float))

    def next_on_path(self, start: int, destination: int, first_hop: bool = False) -> int:
        """
        The first live target, or ``destination`` itself, after ``start`` on a shortest path of
        transitions from ``start`` to ``destination`` (``destination`` when they coincide; -1 when
        no path joins them). Among equally short continuations the nearest macro-state is taken.

        :param first_hop: the very next macro-state on the path instead, target or not
        """
        graph = self.graph
        hops = graph.hops_to(destination)
        if hops[start] < 0:
            return -1
        live = set(self.targets.targets[: self.n_live])
        current = start
        while current != destination:
            current = graph.step_towards(current, destination)
            if current in live or first_hop:
                return current
        return destination

    # --- seeding -----------------------------------------------------------------------------------
    def seed(self, trajectories: Sequence[np.ndarray], frames: int) -> None:
        """Algorithm 3, lines 1-3: build the first graph from random walks, then ExpandT(m1)."""
        if not self.fixed_targets:
            for trajectory in trajectories:
                self.graph.update(trajectory)
        self.seed_frames += int(frames)
        if not self.targets.initialized and not self.fixed_targets:
            self.targets.initialize(self.graph, frames=self.seed_frames)

    def _install_fixed_targets(self, targets: Sequence[int]) -> None:
        self.targets.fix(self.graph, targets)

    # --- reports from the envs ------------------------------------------------------------------------
    def apply_trajectory(self, positions: np.ndarray, clip_length: int) -> int:
        """
        A trajectory chunk from a :class:`~sb3_hacl.wrappers.GraphRecorder`; returns macro-states
        added. Without seeding walks (``seed_episodes=0``) the first chunk seeds the graph instead:
        ``ExpandT(m1)`` runs on the executor's own first steps.
        """
        if self.fixed_targets:
            return 0
        added = self.graph.update(positions, clip_length=clip_length)
        if self.config.seed_episodes == 0 and not self.ready and self.graph.n_macros > 0:
            self.targets.initialize(self.graph)
        if added:
            self.probe_scale, self._arrivals_since_growth, self.stalled = 1, 0, False
        return added

    def apply_option(self, env_index: int, report: OptionReport, frames: Optional[int] = None) -> tuple[int, ...]:
        """
        An option's outcome from an env: train the conductor at the end of its high-level episode
        (or every ``conductor_n_steps`` decisions), count the decision, and on HC-explore episode
        ends record the target attempt and apply the expansion rule.

        :return: macro-states added to the target set (usually none)
        """
        self._check_report(report)
        self._option_stats.append((bool(report.reached), int(report.steps)))
        if self.config.exploit_imitation and report.role == EXPLORE:
            self._collect_for_imitation(env_index, report)
        if self.option_model is not None and report.subgoal is not None and 0 <= report.subgoal < report.n_live:
            self._record_option(report)
        if report.reward > self.best_reward and report.reward_position is not None:
            self.best_reward, self.best_reward_position = float(report.reward), tuple(report.reward_position)
        if report.action is not None:
            self._train_conductor(env_index, report)
        elif report.planned:
            self.targets.record_decisions(1)
        else:  # no target set yet: nothing was decided
            return ()
        role = report.role
        added: tuple[int, ...] = ()
        widening = self.config.probe_widening
        if report.target_reached:
            self._arrivals_since_growth += 1
            if widening:
                self.probe_scale = 2 ** min(self._arrivals_since_growth // widening, 3)
        if role == EXPLORE and report.target_reached:
            self.arrivals[report.target] += 1
        if role == EXPLORE and report.hl_end and not self.fixed_targets and report.target_macro >= 0:
            self.targets.record_attempt(report.target_macro, bool(report.target_reached))
            added = self._maybe_expand(frames)
            stall_draw = self.config.stall_draw
            self.stalled = bool(stall_draw) and self.targets.saturated and self._arrivals_since_growth >= stall_draw
        elif role == EXPLOIT and report.hl_end and not self.fixed_targets and self.config.n_explore == 0:
            added = self._maybe_expand(frames)  # No2hl: only the decision budget can expand
        return added

    def _collect_for_imitation(self, env_index: int, report: OptionReport) -> None:
        """An explorer's option as an HC-exploit decision; at its real episode's end, HC-exploit imitates the good ones."""
        episode = self._imitation.setdefault(env_index, [])
        if report.subgoal is not None and 0 <= report.subgoal < report.n_live:
            episode.append(Decision(0, report.previous, report.subgoal, report.n_live, float(report.extrinsic)))
        elif episode:  # no slot to imitate (a probe, a walk's end): its reward still counts for the one before
            episode[-1] = dataclasses.replace(episode[-1], reward=episode[-1].reward + float(report.extrinsic))
        if report.episode_end:
            if episode:
                self.conductors[EXPLOIT].imitate(episode)
            self._imitation.pop(env_index, None)

    def _record_option(self, report: OptionReport) -> None:
        """Count an option in the model (``config.exploit_model``); HC-exploit follows it every ``MODEL_REFRESH``."""
        assert self.option_model is not None
        self.option_model.record(report.previous, report.subgoal, report.reached, report.extrinsic, report.terminated)  # type: ignore[arg-type]
        self._model_records += 1
        if self._model_records % MODEL_REFRESH == 0:
            self.refresh_exploit_from_model()

    def refresh_exploit_from_model(self) -> None:
        """Write the option model's choices into HC-exploit's tables (its live block), which the envs act on."""
        if self.option_model is None:
            return
        n_live = self.n_live
        rows = np.r_[0:n_live, self.config.max_targets]
        conductor = self.conductors[EXPLOIT]
        q = self.option_model.q_values(n_live)  # value iteration once, for both tables
        conductor.logits[0][np.ix_(rows, np.arange(n_live))] = self.option_model.greedy_logits(n_live, MODEL_GREEDY_SHARE, q)
        conductor.values[0, rows] = np.where(np.isfinite(q).any(axis=1), q.max(axis=1, initial=-np.inf), 0.0)
        conductor.updates += 1

    def _train_conductor(self, env_index: int, report: OptionReport) -> None:
        """Queue the decision; update the conductor at the end of its high-level episode or every ``conductor_n_steps``."""
        role = report.role
        if role == EXPLOIT and self.option_model is not None:
            self.targets.record_decisions(1)  # HC-exploit follows the option model, which counted the option already
            return
        reward = float(
            explore_reward(report.target_reached, report.extrinsic, self.config.c1) if role == EXPLORE else report.extrinsic
        )
        decision = Decision(report.target, report.previous, report.action, report.n_live, reward)  # type: ignore[arg-type]
        pending = self._pending.setdefault((env_index, role), [])
        pending.append(decision)
        self.targets.record_decisions(1)
        conductor = self.conductors[role]
        if report.hl_end or len(pending) >= self.config.conductor_n_steps:
            bootstrap = 0.0 if report.hl_terminal else conductor.value(report.target, report.next_previous)
            conductor.update(pending, bootstrap)
            pending.clear()

    def _check_report(self, report: OptionReport) -> None:
        """Reports come from our wrappers; one that cannot be theirs is refused, naming the field."""
        max_targets = self.config.max_targets
        problem = None
        if report.role not in (EXPLORE, EXPLOIT):
            problem = f"role {report.role!r}"
        elif not 0 <= report.previous <= max_targets or not 0 <= report.next_previous <= max_targets:
            problem = f"previous {report.previous} / next_previous {report.next_previous} outside 0..{max_targets}"
        elif report.steps < 1:
            problem = f"steps {report.steps}"
        elif not math.isfinite(report.extrinsic):
            problem = f"extrinsic {report.extrinsic}"
        elif report.action is not None:
            n_live = len(self.targets)
            if not 1 <= report.n_live <= n_live:
                problem = f"n_live {report.n_live} outside 1..{n_live} (the target-set size)"
            elif not 0 <= report.action < report.n_live:
                problem = f"action {report.action} outside 0..{report.n_live - 1}"
            elif report.role == EXPLORE and not 0 <= report.target < n_live:
                problem = f"target {report.target} outside 0..{n_live - 1}"
            elif report.role == EXPLOIT and report.target != 0:
                problem = f"target {report.target} for HC-exploit, which has no target (0)"
        if problem is not None:
            raise ValueError(f"invalid option report: {problem}")

    def _maybe_expand(self, frames: Optional[int]) -> tuple[int, ...]:
        if len(self.targets) >= self.config.max_targets:
            if not self._capacity_warned:
                warnings.warn(
                    f"the target set reached max_targets={self.config.max_targets} and stops growing; raise max_targets",
                    RuntimeWarning,
                    stacklevel=3,
                )
                self._capacity_warned = True
            return ()
        # a frozen curriculum (stall_draw's stall) with stall_fill: the newest covered macro-states become targets
        fill = self.config.stall_fill and self.stalled
        return self.targets.maybe_expand(self.graph, frames=frames, fill_newest=fill)

    # --- statistics -------------------------------------------------------------------------------------
    def option_statistics(self) -> tuple[float, float]:
        """Subgoal success rate and mean option length over the last 500 options."""
        if not self._option_stats:
            return float("nan"), float("nan")
        reached, steps = zip(*self._option_stats, strict=True)
        return float(np.mean(reached)), float(np.mean(steps))

    # --- snapshots ----------------------------------------------------------------------------------------
    def live_state_dict(self) -> dict[str, Any]:
        """What a worker env needs to act: graph, targets, and the live part of the conductors."""
        n_live = self.n_live
        return {
            "graph": self.graph.state_dict(),
            "targets": list(self.targets.targets),
            "conductors": {role: c.live_state_dict(n_live) for role, c in self.conductors.items()},
            "reward": self._reward_state_dict(),
            "arrivals": self.arrivals[:n_live].tolist(),
            "probe_scale": self.probe_scale,
            "stalled": self.stalled,
        }

    def load_live_state_dict(self, snapshot: dict[str, Any]) -> None:
        """Replace this replica's state by the owner's snapshot."""
        self.graph = StateGraph.from_state_dict(snapshot["graph"])
        self.targets.targets = list(snapshot["targets"])
        for role, state in snapshot["conductors"].items():
            self.conductors[role].load_live_state_dict(state)
        self._load_reward_state_dict(snapshot.get("reward"))
        self.probe_scale = int(snapshot.get("probe_scale", 1))
        self.stalled = bool(snapshot.get("stalled", False))
        arrivals = snapshot.get("arrivals", [])
        self.arrivals[:] = 0
        self.arrivals[: len(arrivals)] = arrivals

    def _reward_state_dict(self) -> dict[str, Any]:
        """The best reward seen and where, as JSON-able values."""
        position = None if self.best_reward_position is None else [float(v) for v in self.best_reward_position]
        return {"value": self.best_reward, "position": position}

    def _load_reward_state_dict(self, state: Optional[dict[str, Any]]) -> None:
        """Restore :meth:`_reward_state_dict` (``None``: files written before it existed, no reward known)."""
        if state is None or state.get("position") is None:
            self.best_reward, self.best_reward_position = 0.0, None
            return
        position = tuple(float(v) for v in state["position"])
        if not all(math.isfinite(v) for v in position) or not math.isfinite(float(state["value"])):
            raise ValueError(f"the saved best reward {state!r} is not finite")
        self.best_reward, self.best_reward_position = float(state["value"]), position

    def fingerprint(self) -> str:
        """A short digest of the graph, the target set and the conductor tables (to compare two learners)."""
        digest = hashlib.sha256()
        graph = self.graph.state_dict()
        digest.update(np.ascontiguousarray(graph["positions"], dtype=float).tobytes())
        digest.update(np.ascontiguousarray(graph["edges"], dtype=np.int64).tobytes())
        digest.update(repr((self.targets.targets, self.targets.stage, self.targets.decisions_since_expansion)).encode())
        for role in sorted(self.conductors):
            for table in self.conductors[role].state_dict().values():
                if isinstance(table, np.ndarray):
                    digest.update(np.ascontiguousarray(table, dtype=float).tobytes())
        return digest.hexdigest()[:16]

    def _statistics_state_dict(self) -> dict[str, Any]:
        """The running statistics (the last options' outcomes, the capacity warning), as JSON values."""
        return {
            "option_stats": [[bool(reached), int(steps)] for reached, steps in self._option_stats],
            "capacity_warned": bool(self._capacity_warned),
            "probe_scale": self.probe_scale,
            "arrivals_since_growth": self._arrivals_since_growth,
            "stalled": self.stalled,
            **(
                {}
                if self.option_model is None
                else {"option_model": self.option_model.state_dict(self.n_live), "model_records": self._model_records}
            ),
        }

    def _load_statistics_state_dict(self, state: Optional[dict[str, Any]]) -> None:
        """Restore :meth:`_statistics_state_dict` (``None``: files written before it existed; nothing is known)."""
        if state is None:
            return
        self._option_stats.clear()
        self._option_stats.extend((bool(reached), int(steps)) for reached, steps in state["option_stats"])
        self._capacity_warned = bool(state["capacity_warned"])
        scale, since = state.get("probe_scale", 1), state.get("arrivals_since_growth", 0)
        if scale not in (1, 2, 4, 8) or isinstance(since, bool) or not isinstance(since, int) or since < 0:
            raise ValueError(f"the saved probe scale {scale!r} must be 1, 2, 4 or 8 and its arrival count >= 0")
        self.probe_scale, self._arrivals_since_growth = int(scale), since
        stalled = state.get("stalled", False)
        if not isinstance(stalled, bool):
            raise ValueError(f"the saved stall flag must be true or false, got {stalled!r}")
        self.stalled = stalled
        model = state.get("option_model")
        if model is not None and self.option_model is None:
            raise ValueError("the saved learner has an option model, but its config's exploit_model is off")
        if model is not None and self.option_model is not None:
            self.option_model.load_state_dict(model)
        records = state.get("model_records", 0)
        if isinstance(records, bool) or not isinstance(records, int) or records < 0:
            raise ValueError(f"the saved model_records must be an integer >= 0, got {records!r}")
        self._model_records = records

    def state_dict(self) -> dict[str, Any]:
        """Everything, for saving (graph and tables in full)."""
        return {
            "statistics": self._statistics_state_dict(),
            "config": self.config.to_dict(),
            "graph": self.graph.state_dict(),
            "targets": self.targets.state_dict(),
            "conductors": {role: c.state_dict() for role, c in self.conductors.items()},
            "seed_frames": self.seed_frames,
            "walk_frames": self.walk_frames,
            "reward": self._reward_state_dict(),
            "arrivals": self.arrivals.tolist(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """
        Restore :meth:`state_dict` into this learner: its config, graph, target set, conductors and
        statistics; everything is checked before use.

        :raises ValueError: naming the part of ``state`` that is invalid or does not fit
        """
        config = HACLConfig.from_dict(state["config"])
        if config.max_targets != self.config.max_targets:
            raise ValueError(f"saved max_targets={config.max_targets} differs from this learner's {self.config.max_targets}")
        self.config = config
        self.fixed_targets = config.fixed_targets is not None
        self.option_model = _option_model(config)
        self.graph = StateGraph.from_state_dict(state["graph"])
        self.targets.load_state_dict(state["targets"])
        targets = self.targets.targets
        n_macros = self.graph.n_macros
        if len(targets) > config.max_targets or len(set(targets)) != len(targets):
            raise ValueError(f"saved targets {targets} must be at most max_targets={config.max_targets} distinct macro-states")
        if any(not 0 <= target < n_macros for target in targets):
            raise ValueError(f"saved targets {targets} name macro-states the {n_macros}-macro graph does not have")
        for role, conductor_state in state["conductors"].items():
            self.conductors[role].load_state_dict(conductor_state)
        self.seed_frames = int(state["seed_frames"])
        walk_frames = state.get("walk_frames", 0)  # files written before probe walks: none
        if isinstance(walk_frames, bool) or not isinstance(walk_frames, int) or walk_frames < 0:
            raise ValueError(f"saved walk_frames must be an integer >= 0, got {walk_frames!r}")
        self.walk_frames = walk_frames
        self._load_reward_state_dict(state.get("reward"))
        self._load_statistics_state_dict(state.get("statistics"))
        arrivals = state.get("arrivals")
        if arrivals is not None:
            if len(arrivals) != config.max_targets or min(arrivals, default=0) < 0:
                raise ValueError(f"saved arrivals must be {config.max_targets} counts >= 0, got {len(arrivals)} values")
            self.arrivals = np.asarray(arrivals, dtype=np.int64)

    @classmethod
    def from_state_dict(cls, state: dict[str, Any]) -> HighLevel:
        """A learner built from the config in ``state``, then :meth:`load_state_dict`."""
        config = HACLConfig.from_dict(state["config"])
        learner = cls(config.replace(fixed_targets=None, fixed_graph=None))
        learner.load_state_dict(state)
        return learner


def _option_model(config: HACLConfig) -> Optional[OptionModel]:
    """HC-exploit's model of the options (``config.exploit_model``), else ``None``."""
    return OptionModel(config.max_targets, config.gamma, config.exploit_optimism) if config.exploit_model else None
