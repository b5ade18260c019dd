"""HACL hyperparameters, the paper's presets (Table B.4) and the ablation flags."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Optional, Union

from sb3_hacl.curriculum import ExponentialBudget
from sb3_hacl.validation import check_float, check_int

GOAL_ENCODINGS = ("onehot", "relative", "absolute")
CONDUCTORS = ("tabular", "random")
OBSERVATION_LAYOUTS = ("auto", "dict", "flat")
TARGET_SAMPLING = ("window", "count", "count-after-reward")
#: Fields the envs' wrappers and the learner must share: they shape the executor's observation and options.
SHARED_FIELDS = ("goal_encoding", "max_macros", "max_targets", "option_steps", "goal_scale", "goal_clip", "observation_layout")


@dataclass(frozen=True)
class HACLConfig:
    """
    Every HACL hyperparameter, with the paper's symbols.

    :param delta: state-graph threshold (``delta``)
    :param clip_length: trailing positions dropped before a death (``l``)
    :param max_macros: graph capacity and one-hot size (``M``)
    :param initial_targets: first target-set size (``m1``)
    :param expand_count: macro-states added per expansion (``K``)
    :param sample_window: HC-explore targets come from the last ``n`` targets (``n``)
    :param success_threshold: expansion success rate (``p``)
    :param success_window: attempts the success rate is measured over
    :param decision_budget: ``D``: ``None``, a number, or ``{"base": b, "factor": f}`` for
        ``b * f**stage``
    :param fill_covered: once every macro-state is covered, keep adding non-target macro-states
        in index order (our extension; see :class:`~sb3_hacl.curriculum.TargetSet`)
    :param max_targets: conductor table size: the target set never grows beyond it
    :param n_explore: how many of the training envs run HC-explore (the rest run HC-exploit)
    :param alpha: executor reward mix (``alpha``, Eq. 6)
    :param gamma: conductor discount per high-level decision (``gamma``)
    :param entropy: conductor entropy weight (``beta``)
    :param c1: HC-explore target bonus (Eq. 2)
    :param c2: executor subgoal reward and extrinsic clip (Eq. 6)
    :param c3: executor step cost (Eq. 6)
    :param conductor_lr: conductor learning rate (tabular: a step on the logits and values)
    :param normalize_advantage: conductor actor steps use the advantage over its running RMS
    :param option_steps: executor step limit per option (``s``)
    :param penalize_termination: our fix of an escape hatch in Eq. 6: an option that the real episode
        *terminates* before its subgoal is reached is a failure (``-c2``) like an exceeded one.
        Without it, ending the episode (falling into the chain's ``s0``, dying in Montezuma) is the
        executor's cheapest way out of a hard option; the paper presets keep Eq. 6 as printed
    :param terminal_step_cost: our extension, for ``penalize_termination``: a terminated option
        also pays the step cost ``c3`` of every step it had left (``option_steps`` minus the steps
        taken), so ending the episode is never cheaper than running out of steps. Without it, an
        executor near a terminal state (the chain's ``s0``) saves the step costs of a long failure
        by ending the episode at once. ``auto`` takes it on a line of states
    :param terminal_timeout: our extension: an option that runs out of its ``option_steps`` ends the
        executor's episode as *terminated*, not truncated, so SB3 bootstraps no value past it
        (on a truncation it adds ``gamma * V(last observation)``, the value of failing on towards
        the same subgoal). Without it, for a subgoal the executor cannot reach, a timeout costs
        ``c2`` plus the failures it bootstraps, and ending the episode (the chain's ``s0``) costs
        ``c2`` alone: the executor learns to end the episode. The real episode's own truncation
        stays a truncation. Off; in no preset; ``auto`` takes it on a line of states (with
        ``progress_reward`` and a one-state ``goal_clip``: docs/long-horizon.md)
    :param progress_reward: our extension (shaping of Eq. 6): each executor step also earns
        ``alpha * progress_reward * (d - d')``, where ``d`` and ``d'`` are the agent's distances to
        the option's subgoal (in position units) before and after the step. A step towards a far
        subgoal then pays at once, however far it is, where Eq. 6 pays only its arrival: the
        chain's executor, whose options never reached subgoals 5 or more states away, pressed LEFT
        for them. Over an option the terms sum to the distance covered, so no loop pays. Not in
        :meth:`~sb3_hacl.wrappers.HACLOptionWrapper.compute_reward` (HER's relabelling cannot
        recompute it): refused with a HER executor. 0 (the default) is off; in no preset; ``auto``
        takes ``c3`` per state on a line of states (docs/long-horizon.md)
    :param goal_encoding: ``"onehot"`` (the paper), ``"relative"`` (subgoal position minus
        agent position, times ``goal_scale``) or ``"absolute"`` (the subgoal's and the agent's
        positions, times ``goal_scale``: HER's relabelling applies, as with one-hot)
    :param goal_scale: scale of the relative and absolute encodings
    :param goal_clip: our extension, for the relative encoding: the longest subgoal offset the
        executor sees, in position units (before ``goal_scale``). A subgoal farther away is given
        in its direction at this distance, where the executor has learnt what to do; without it,
        an executor whose options rarely reach far subgoals has no signal for large offsets and
        may act against them (the chain's far subgoals). 0 (the default) is off
    :param observation_layout: ``"dict"`` (``Dict(observation, desired_goal, achieved_goal)``, for
        ``MultiInputPolicy`` and HER), ``"flat"`` (one ``Box``: ``achieved_goal``, ``desired_goal``,
        then the flattened task observation, for ``MlpPolicy``: the very input vector
        ``MultiInputPolicy`` builds from the Dict, so training is identical, without SB3's per-key
        Dict overhead), or ``"auto"``: ``"flat"`` for vector task observations (``Discrete``,
        ``MultiDiscrete``, ``MultiBinary``, 1-d ``Box``), ``"dict"`` otherwise (images) and whenever
        :class:`~sb3_hacl.hacl.HACL` is given a ``HerReplayBuffer``
    :param conductor: ``"tabular"`` or ``"random"`` (the paper's HACL-random)
    :param seed_episodes: random-walk episodes that seed the graph before training; 0: none, and
        the executor's first trajectory chunk seeds the graph and ``ExpandT(m1)`` instead
    :param conductor_n_steps: conductor updates at least every this many decisions per env
    :param sync_interval: steps between state pushes to out-of-process envs
    :param fixed_targets: NoCL: a fixed target set (macro indices of ``fixed_graph``), never expanded
    :param fixed_graph: NoCL: path of a saved state graph providing the hierarchy
    :param planning: our extension: the high level plans on the state graph instead of asking the
        tabular conductors. An option's subgoal is the first target (or the destination) on a
        shortest path of transitions from the agent's macro-state to the destination: HC-explore's
        target, or, for HC-exploit, the macro-state of the best extrinsic reward seen so far
        (before any, HC-exploit envs head for random frontier targets while training, and the
        conductor decides at evaluation). It assumes that the reward depends on where the agent
        is (goal-reaching navigation), which is not true of the chain
    :param aim_at_target: our extension, for ``planning`` off: an HC-explore option's subgoal is
        the explorer's target itself (where the graph knows a way there), not its conductor's
        choice; HC-exploit keeps its conductor, whose memory of the previous subgoal represents a
        reward that depends on the way (the chain's). An explorer on its target asks its conductor.
        ``auto`` takes it on a line of states, with ``terminal_step_cost``
    :param exploit_imitation: our extension: HC-exploit's conductor also learns from the
        explorers' real episodes, by self-imitation (Oh et al., 2018): each explorer decision whose
        discounted extrinsic return beat HC-exploit's value in its context pulls HC-exploit's
        policy towards it (:meth:`~sb3_hacl.conductor.TabularConductor.imitate`). Explorers find
        the rewards that an exploiter's stochastic policy reaches too rarely to learn from
    :param exploit_model: our extension: HC-exploit decides from a model of the options instead of
        its actor-critic. Every option, an explorer's or an exploiter's, is counted in HC-exploit's
        context (the previous subgoal reached): how often it reached its subgoal, what extrinsic
        reward it earned, whether it ended the episode. Value iteration on those counts gives each
        context's best subgoal, which HC-exploit takes with probability 0.9 while training and
        always at evaluation (:class:`~sb3_hacl.option_model.OptionModel`). A reward the
        exploiters reach too rarely to learn from by their own returns is then learnt from
        whoever found it
    :param exploit_on_arrival: our extension: an explorer that reaches its HC-explore target hands
        the rest of its real episode to HC-exploit, which decides (and is trained) from there on.
        The explorers bring the agent to the frontier, and a reward that lies beyond it, or that
        needs the way back from it, is then tried from where it is nearest (e.g. the chain's
        return to ``s0`` after its end)
    :param exploit_optimism: our extension, with ``exploit_model``: ``n`` > 0 makes the model
        optimistic, as R-max is. A context's subgoal counted fewer than ``n`` times is valued at the
        largest reward one option has earned, over ``1 - gamma``, so HC-exploit tries every subgoal of
        every context it reaches ``n`` times before it trusts the counts; 0 (the default) is off
    :param probe_steps: with ``planning``, an env that has reached its frontier target explores
        next: its following option's subgoal is a *probe*, a point ``probe_distance * delta`` from
        the agent in a random direction, reached within ``delta`` or given up after
        ``probe_steps`` steps (Go-Explore's "return, then explore"; a planner that only walks to
        known targets finds nothing new). 0 turns probes off; they need the relative encoding
    :param probe_distance: a probe's distance from the agent, in units of ``delta``
    :param probe_widening: our extension against a stalled graph: after this many explorer
        arrivals at their targets with no new macro-state, probes go twice as far and last twice
        as long, again after as many more, up to 8x, back to 1x when the graph grows. 0: off
    :param probe_walk: our extension, Go-Explore's explore step: an explorer that has reached its
        HC-explore target then takes this many uniformly random actions before its next option.
        The executor neither chooses nor learns from them (they are not SB3 steps), their
        positions grow the graph, a reward they find is reported as the option's, and their
        frames count (``HighLevel.walk_frames``). A random walk leaves a frontier through the
        corridor or the door that a probe, steered at a point behind a wall, does not find. 0: off
    :param stall_draw: our extension against a frozen curriculum: once the expansion rule holds
        but Algorithm 2 has nothing to add (the targets and their neighbours cover the graph) and
        HC-explore has reached its targets this many times without a new macro-state, HC-explore
        draws any live target as ``target_sampling="count"`` does, until the graph grows again
        (the newest ``n`` may all lie on a branch that leads nowhere). 0: off
    :param stall_fill: our extension, with ``stall_draw``: while the curriculum is frozen, each
        expansion that Algorithm 2 leaves short adds the newest macro-states that are not targets
        yet, the newest first (covered ones: a neighbour of targets never becomes one otherwise,
        though it may be the stepping stone to a target the explorers never reach)
    :param walk_after_reward: with ``probe_walk``, keep walking once an extrinsic reward has been
        found (``False``: the walks stop then, and the frames go to the executor's training)
    :param wanderer_attempts: with ``planning``, count the target arrivals of HC-exploit envs that
        explore before any reward as HC-explore attempts too (they are then reported as HC-explore
        options), so that the curriculum's expansion rule sees every explorer
    :param target_sampling: how HC-explore draws its target: ``"window"`` (the paper: uniformly
        among the last ``n`` targets) or ``"count"`` (our extension, for the planner: any live
        target, with probability proportional to ``1 / sqrt(1 + arrivals there)``, so that
        exploration leaves dead ends; the last ``n`` still decide the expansion rule) or
        ``"count-after-reward"`` (``"window"`` until the first extrinsic reward, ``"count"`` after
        it: the curriculum grows as in the paper, then the executor keeps practising every branch
        of the map, which is what :meth:`HierarchicalAgent.predict` with ``goal=`` needs)
    :param explore_bonus: our extension, ``beta`` of a count bonus ``beta / sqrt(n(cell))`` added
        to the executor's reward on the steps of the explorers (HC-explore envs, and the planner's
        HC-exploit envs while they explore before any reward: their options and probes), where
        ``n`` counts every env's visits to the cell (:class:`~sb3_hacl.exploration.VecCountBonus`);
        it pays the explorers for going where nobody has been, e.g. through a door that no subgoal
        is behind yet. 0: off (the paper)
    :param explore_bonus_cell: the side of that bonus's cells, in position units
    """

    delta: float = math.sqrt(2)
    clip_length: int = 0
    max_macros: int = 256
    initial_targets: int = 6
    expand_count: int = 3
    sample_window: int = 6
    success_threshold: float = 0.5
    success_window: int = 20
    decision_budget: Union[int, dict[str, float], None] = None
    fill_covered: bool = False
    max_targets: int = 64
    n_explore: int = 2
    alpha: float = 0.5
    gamma: float = 0.99
    entropy: float = 0.02
    c1: float = 2.0
    c2: float = 5.0
    c3: float = 0.1
    conductor_lr: float = 0.5
    normalize_advantage: bool = True
    option_steps: int = 40
    penalize_termination: bool = True
    terminal_step_cost: bool = False
    terminal_timeout: bool = False
    progress_reward: float = 0.0
    goal_encoding: str = "relative"
    goal_scale: float = 0.1
    goal_clip: float = 0.0
    observation_layout: str = "auto"
    conductor: str = "tabular"
    seed_episodes: int = 200
    conductor_n_steps: int = 20
    sync_interval: int = 256
    fixed_targets: Optional[tuple[int, ...]] = None
    fixed_graph: Optional[str] = None
    planning: bool = False
    aim_at_target: bool = False
    exploit_imitation: bool = False
    exploit_model: bool = False
    exploit_on_arrival: bool = False
    exploit_optimism: int = 0
    probe_steps: int = 10
    probe_distance: float = 2.0
    probe_widening: int = 0
    probe_walk: int = 0
    stall_draw: int = 0
    stall_fill: bool = False
    walk_after_reward: bool = True
    target_sampling: str = "window"
    wanderer_attempts: bool = False
    explore_bonus: float = 0.0
    explore_bonus_cell: float = 1.0

    def __post_init__(self) -> None:
        check_float("delta", self.delta, minimum=0.0)
        check_int("clip_length", self.clip_length, minimum=0)
        check_int("max_macros", self.max_macros, minimum=2, maximum=MAX_MACROS)
        check_int("initial_targets", self.initial_targets, minimum=1)
        check_int("expand_count", self.expand_count, minimum=1)
        check_int("sample_window", self.sample_window, minimum=1)
        check_float("success_threshold", self.success_threshold, minimum=0.0, maximum=1.0, min_inclusive=False)
        check_int("success_window", self.success_window, minimum=1)
        if isinstance(self.decision_budget, dict):
            unknown = set(self.decision_budget) - {"base", "factor"}
            if unknown:
                raise ValueError(f"decision_budget accepts keys 'base' and 'factor', got {sorted(unknown)}")
            check_int("decision_budget['base']", self.decision_budget.get("base", 10_000), minimum=1)
            check_float("decision_budget['factor']", self.decision_budget.get("factor", 2.0), minimum=0.0, min_inclusive=False)
        elif self.decision_budget is not None:
            check_int("decision_budget", self.decision_budget, minimum=1)
        check_int("max_targets", self.max_targets, minimum=1)
        table_bytes = 8 * self.max_targets**2 * (self.max_targets + 1)
        if table_bytes > CONDUCTOR_TABLE_BYTES:
            raise ValueError(
                f"max_targets={self.max_targets} needs HC-explore tables of {table_bytes / 2**30:.3g} GiB "
                f"(8 * max_targets**2 * (max_targets + 1) bytes); at most {CONDUCTOR_TABLE_BYTES // 2**30} GiB, "
                f"i.e. max_targets <= {max_targets_within(CONDUCTOR_TABLE_BYTES)}"
            )
        if self.initial_targets > self.max_targets:
            raise ValueError(f"initial_targets ({self.initial_targets}) must be <= max_targets ({self.max_targets})")
        if self.max_targets > self.max_macros:
            raise ValueError(f"max_targets ({self.max_targets}) must be <= max_macros ({self.max_macros})")
        check_int("n_explore", self.n_explore, minimum=0)
        check_float("alpha", self.alpha, minimum=0.0, maximum=1.0, min_inclusive=False)
        check_float("gamma", self.gamma, minimum=0.0, maximum=1.0)
        check_float("entropy", self.entropy, minimum=0.0)
        check_float("c1", self.c1, minimum=0.0, min_inclusive=False)
        check_float("c2", self.c2, minimum=0.0, min_inclusive=False)
        check_float("c3", self.c3, minimum=0.0)
        check_float("conductor_lr", self.conductor_lr, minimum=0.0, min_inclusive=False)
        check_int("option_steps", self.option_steps, minimum=1)
        if self.goal_encoding not in GOAL_ENCODINGS:
            raise ValueError(f"goal_encoding must be one of {GOAL_ENCODINGS}, got {self.goal_encoding!r}")
        check_float("goal_scale", self.goal_scale, minimum=0.0, min_inclusive=False)
        if self.observation_layout not in OBSERVATION_LAYOUTS:
            raise ValueError(f"observation_layout must be one of {OBSERVATION_LAYOUTS}, got {self.observation_layout!r}")
        if self.conductor not in CONDUCTORS:
            raise ValueError(f"conductor must be one of {CONDUCTORS}, got {self.conductor!r}")
        check_int("seed_episodes", self.seed_episodes, minimum=0)
        check_int("conductor_n_steps", self.conductor_n_steps, minimum=1)
        check_int("sync_interval", self.sync_interval, minimum=1)
        for flag in (
            "planning",
            "terminal_step_cost",
            "terminal_timeout",
            "aim_at_target",
            "exploit_imitation",
            "exploit_model",
            "exploit_on_arrival",
            "wanderer_attempts",
            "walk_after_reward",
            "stall_fill",
        ):
            if not isinstance(getattr(self, flag), bool):
                raise TypeError(f"{flag} must be True or False, got {getattr(self, flag)!r}")
        self._check_pairings()
        check_int("probe_steps", self.probe_steps, minimum=0)
        check_float("probe_distance", self.probe_distance, minimum=0.0, min_inclusive=False)
        check_int("probe_widening", self.probe_widening, minimum=0)
        check_int("probe_walk", self.probe_walk, minimum=0)
        check_int("stall_draw", self.stall_draw, minimum=0)
        if self.target_sampling not in TARGET_SAMPLING:
            raise ValueError(f"target_sampling must be one of {TARGET_SAMPLING}, got {self.target_sampling!r}")
        check_float("explore_bonus", self.explore_bonus, minimum=0.0)
        check_float("explore_bonus_cell", self.explore_bonus_cell, minimum=0.0, min_inclusive=False)
        if (self.fixed_targets is None) != (self.fixed_graph is None):
            raise ValueError("fixed_targets and fixed_graph (NoCL) must be given together")

    def _check_pairings(self) -> None:
        """The fields that only make sense with another one."""
        check_float("goal_clip", self.goal_clip, minimum=0.0)
        check_float("progress_reward", self.progress_reward, minimum=0.0)
        if self.progress_reward and self.goal_encoding == "onehot":
            raise ValueError(
                f"progress_reward={self.progress_reward} needs a subgoal position: "
                "goal_encoding 'relative' or 'absolute', not 'onehot'"
            )
        if self.goal_clip and self.goal_encoding != "relative":
            raise ValueError(f"goal_clip={self.goal_clip} needs goal_encoding='relative', got {self.goal_encoding!r}")
        if self.terminal_step_cost and not self.penalize_termination:
            raise ValueError("terminal_step_cost=True needs penalize_termination=True (it adds to that penalty)")
        check_int("exploit_optimism", self.exploit_optimism, minimum=0)
        if self.stall_fill and not self.stall_draw:
            raise ValueError("stall_fill=True needs stall_draw > 0 (it acts while stall_draw's stall lasts)")
        if self.exploit_optimism and not self.exploit_model:
            raise ValueError(f"exploit_optimism={self.exploit_optimism} needs exploit_model=True (the model's exploration)")

    def budget(self) -> Union[int, ExponentialBudget, None]:
        """The decision budget as :class:`~sb3_hacl.curriculum.TargetSet` takes it."""
        if isinstance(self.decision_budget, dict):
            return ExponentialBudget(
                int(self.decision_budget.get("base", 10_000)), float(self.decision_budget.get("factor", 2.0))
            )
        return self.decision_budget

    def replace(self, **changes: Any) -> HACLConfig:
        """A copy with some fields changed (validated again)."""
        self._check_known(changes)
        return dataclasses.replace(self, **changes)

    def mismatch(self, other: HACLConfig) -> Optional[tuple[str, Any, Any]]:
        """The first of :data:`SHARED_FIELDS` on which two configs differ, as ``(name, mine, theirs)``."""
        for name in SHARED_FIELDS:
            mine, theirs = getattr(self, name), getattr(other, name)
            if mine != theirs:
                return name, mine, theirs
        return None

    @classmethod
    def _check_known(cls, names: Any) -> None:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = set(names) - known
        if unknown:
            raise TypeError(f"unknown HACL parameter(s) {sorted(unknown)}; known: {sorted(known)}")

    def to_dict(self) -> dict[str, Any]:
        values = dataclasses.asdict(self)
        if values["fixed_targets"] is not None:
            values["fixed_targets"] = list(values["fixed_targets"])
        return values

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> HACLConfig:
        cls._check_known(values)
        values = dict(values)
        if values.get("fixed_targets") is not None:
            values["fixed_targets"] = tuple(int(t) for t in values["fixed_targets"])
        return cls(**values)


#: the most memory HC-explore's tables (``max_targets x (max_targets + 1) x max_targets`` floats) may take
CONDUCTOR_TABLE_BYTES = 4 * 2**30
#: the largest graph capacity (the one-hot goal is this wide)
MAX_MACROS = 2**20


def max_targets_within(limit: int) -> int:
    """The largest ``max_targets`` whose HC-explore tables fit in ``limit`` bytes."""
    size = int((limit / 8) ** (1 / 3))
    while 8 * (size + 1) ** 2 * (size + 2) <= limit:
        size += 1
    while 8 * size**2 * (size + 1) > limit:
        size -= 1
    return size


ABLATIONS = ("none", "noabs", "no2hl", "random")


def ablation_overrides(ablation: str) -> dict[str, Any]:
    """:func:`apply_ablation`'s changes as config fields (for ``auto``, which chooses the rest)."""
    if ablation not in ABLATIONS:
        raise ValueError(f"ablation must be one of {ABLATIONS}, got {ablation!r}")
    changes: dict[str, dict[str, Any]] = {
        "noabs": {"delta": 0.0},
        "no2hl": {"n_explore": 0},
        "random": {"conductor": "random"},
    }
    return changes.get(ablation, {})


def apply_ablation(config: HACLConfig, ablation: str) -> HACLConfig:
    """
    The paper's ablations as flags: ``noabs`` (``delta = 0``), ``no2hl`` (no HC-explore envs),
    ``random`` (random high level). NoCL needs a saved graph: set ``fixed_graph`` and
    ``fixed_targets`` instead.
    """
    return config.replace(**ablation_overrides(ablation))
