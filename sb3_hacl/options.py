"""
Options: one high-level decision and the executor's run towards it.

Shared by the training wrapper (:class:`~sb3_hacl.wrappers.HACLOptionWrapper`) and the trained
agent (:class:`~sb3_hacl.policy.HierarchicalPolicy`), so both follow the same rules:

- an option lasts at least one executor step, and ends when the agent's nearest macro-state is the
  subgoal (reached), after ``option_steps`` steps (exceeded), or when the real episode ends;
- the context of the next decision is the last subgoal *reached* (``START`` before any): after an
  exceeded option the conductor decides again from the same context.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Optional

import numpy as np
from gymnasium import spaces

from sb3_hacl.graph import StateGraph
from sb3_hacl.learner import EXPLORE, HACLLearner

#: Bound of the relative goal boxes (positions are scaled; anything sane is far inside).
_GOAL_BOUND = 1e6
#: ``OptionState.subgoal_macro`` of a probe: a point beyond the known graph, not a macro-state
PROBE = -2
#: ``OptionState.subgoal_macro`` of the planner's last approach: the very point where the best reward was
REWARD = -3


@dataclass(frozen=True)
class OptionReport:
    """What an env reports at an option's end (``info["hacl"]``), for the learner.

    :param role: ``"explore"`` or ``"exploit"``
    :param target: HC-explore's target slot (0 for HC-exploit)
    :param target_macro: the target's macro-state (-1 for HC-exploit)
    :param previous: the context's previous-subgoal slot
    :param action: the subgoal slot chosen (``None`` before the target set existed)
    :param n_live: target-set size at the decision
    :param extrinsic: extrinsic reward accumulated during the option
    :param reached: the subgoal was reached
    :param target_reached: HC-explore's target was reached during the option
    :param steps: executor steps of the option
    :param hl_end: the high-level episode ended with this option
    :param hl_terminal: ... and ended for good (no bootstrap)
    :param next_previous: the previous-subgoal slot for the next decision
    :param planned: the subgoal came from the graph planner (``config.planning``), not a conductor
    :param reward: the largest positive extrinsic reward of one step of the option (0 without one)
    :param reward_position: the agent's position at that step (``None`` without one)
    """

    role: str
    target: int
    target_macro: int
    previous: int
    action: Optional[int]
    n_live: int
    extrinsic: float
    reached: bool
    target_reached: bool
    steps: int
    hl_end: bool
    hl_terminal: bool
    next_previous: int
    planned: bool = False
    reward: float = 0.0
    reward_position: Optional[tuple[float, ...]] = None

    def __deepcopy__(self, memo: dict) -> OptionReport:
        # immutable: SB3's DummyVecEnv deep-copies every info each step, and a copy buys nothing
        return self


@dataclass
class OptionState:
    """Where one env stands in the hierarchy.

    :param previous: slot of the last reached subgoal (``max_targets`` = START before any)
    :param subgoal: target slot of the current subgoal (``None`` before the target set exists, and
        for a planned subgoal outside the target set)
    :param subgoal_macro: the current subgoal's macro-state (-1 without a subgoal)
    :param target: HC-explore's target slot (``None`` for HC-exploit, but for the frontier target
        of a planning HC-exploit env before any reward)
    :param steps: executor steps in the current option
    :param extrinsic: extrinsic reward accumulated in the current option
    :param target_hit: HC-explore's target was reached during the current option
    :param planned: the graph planner chose the current subgoal
    :param reward: the largest positive one-step extrinsic reward of the current option
    :param reward_position: where the agent was at that step
    :param probe: the probe point while ``subgoal_macro == PROBE``
    :param probe_due: the next option probes (the env has just reached its frontier target)
    """

    previous: int
    subgoal: Optional[int] = None
    subgoal_macro: int = -1
    target: Optional[int] = None
    steps: int = 0
    extrinsic: float = 0.0
    target_hit: bool = False
    planned: bool = False
    reward: float = 0.0
    reward_position: Optional[tuple[float, ...]] = None
    probe: Optional[np.ndarray] = None
    probe_due: bool = False


def new_episode(learner: HACLLearner, role: str, rng: np.random.Generator) -> OptionState:
    """State at a real episode start; HC-explore draws a target from the last ``n`` targets."""
    state = OptionState(previous=learner.config.max_targets)
    if role == EXPLORE and learner.ready:
        state.target = learner.draw_explore_target(rng)
    return state


def decide(
    learner: HACLLearner,
    role: str,
    state: OptionState,
    rng: np.random.Generator,
    deterministic: bool,
    nearest: int = -1,
    position: Optional[np.ndarray] = None,
) -> None:
    """
    Start an option: the graph planner (``config.planning``) or the conductor of ``role`` picks the
    subgoal (none without targets).

    :param nearest: the agent's macro-state (the planner's start; -1 if unknown)
    :param position: the agent's position (where a probe starts; ``None``: no probe)
    """
    state.steps, state.extrinsic, state.target_hit = 0, 0.0, False
    state.reward, state.reward_position, state.planned = 0.0, None, False
    if not learner.ready:
        state.subgoal, state.subgoal_macro = None, -1
        return
    n_live = learner.n_live
    config = learner.config
    if config.planning and role != EXPLORE and state.target is not None and nearest == learner.targets.targets[state.target]:
        state.target, state.probe_due = None, True  # a frontier target reached before any reward: explore there
    if config.planning and state.probe_due:
        state.probe_due = False
        if _start_probe(learner, state, rng, position):
            return
    if state.target is None and role == EXPLORE:
        state.target = learner.draw_explore_target(rng)
    if config.planning and _plan(learner, role, state, rng, deterministic, nearest):
        if state.subgoal_macro == nearest and state.target is not None:
            _start_probe(learner, state, rng, position)  # an explorer already at its target: explore around it
        return
    target = 0 if role != EXPLORE else state.target
    state.subgoal = learner.conductors[role].act(target, state.previous, n_live, rng, deterministic)  # type: ignore[arg-type]
    state.subgoal_macro = learner.macro_of_slot(state.subgoal)


def _start_probe(learner: HACLLearner, state: OptionState, rng: np.random.Generator, position: Optional[np.ndarray]) -> bool:
    """Make the option a probe (see ``HACLConfig.probe_steps``); ``False`` where probes are off or impossible."""
    config = learner.config
    if position is None or config.probe_steps == 0 or config.goal_encoding != "relative":
        return False
    direction = rng.normal(size=len(position))
    distance = config.probe_distance * config.delta
    norm = max(float(np.linalg.norm(direction)), 1e-12)
    state.probe = np.asarray(position, dtype=float) + direction * (distance / norm)
    state.subgoal, state.subgoal_macro, state.planned = None, PROBE, True
    return True


def _plan(
    learner: HACLLearner, role: str, state: OptionState, rng: np.random.Generator, deterministic: bool, nearest: int
) -> bool:
    """
    The planner's subgoal: the first target (or the destination) on a shortest path from
    ``nearest`` to HC-explore's target or to HC-exploit's best reward. Returns ``False`` where it
    has no answer (no path, or HC-exploit at evaluation before any reward): the conductor decides.
    """
    if nearest < 0:
        return False
    targets = learner.targets.targets
    if role == EXPLORE:
        destination = targets[state.target]  # type: ignore[index]
    else:
        destination = learner.reward_macro()
        if destination >= 0:
            state.target = None  # no more frontier targets for this env: it exploits
        else:
            if deterministic:
                return False
            # no reward seen yet: head for the frontier like HC-explore (these envs explore too)
            if state.target is None:
                state.target = learner.draw_explore_target(rng)
            destination = targets[state.target]
    macro = learner.next_on_path(nearest, destination)
    if macro < 0:
        if role != EXPLORE:
            state.target = None  # the conductor decides: this option is HC-exploit's, not an exploration
        return False
    if macro == nearest and state.target is None and _relative(learner):
        # HC-exploit in the reward's macro-state: the last approach aims at the reward's very point
        # (the macro-state itself would be "reached" by staying put, a reward for not finishing)
        state.subgoal, state.subgoal_macro, state.planned = None, REWARD, True
        return True
    state.subgoal, state.subgoal_macro, state.planned = learner.slot_of(macro), macro, True
    return True


def _relative(learner: HACLLearner) -> bool:
    """A point subgoal (a probe, the reward's point) needs the relative encoding."""
    return learner.config.goal_encoding == "relative"


def _point_subgoal(learner: HACLLearner, state: OptionState) -> tuple[np.ndarray, float, int]:
    """``(point, reach radius, step limit)`` of a point subgoal."""
    config = learner.config
    if state.subgoal_macro == PROBE:
        return state.probe, config.delta, config.probe_steps  # type: ignore[return-value]
    return np.asarray(learner.best_reward_position, dtype=float), config.delta / 2, config.option_steps


def subgoal_point(learner: HACLLearner, subgoal: int, probe: Optional[np.ndarray]) -> Optional[np.ndarray]:
    """The position of a subgoal: a macro-state's, a probe's, the reward's (``None`` without a subgoal)."""
    if subgoal >= 0:
        return learner.graph.position_of(subgoal)
    if subgoal == PROBE:
        return probe
    if subgoal == REWARD and learner.best_reward_position is not None:
        return np.asarray(learner.best_reward_position, dtype=float)
    return None


def advance(
    learner: HACLLearner, state: OptionState, nearest: int, extrinsic: float, position: Optional[np.ndarray] = None
) -> tuple[bool, bool]:
    """
    Account for one executor step that ended with the agent nearest to macro-state ``nearest``
    (at ``position``, which a probe needs).

    :return: ``(reached, exceeded)`` for this step
    """
    state.steps += 1
    state.extrinsic += extrinsic
    config = learner.config
    if state.subgoal_macro < -1:  # a point: a probe (reached within delta) or the reward's (within delta / 2)
        point, radius, limit = _point_subgoal(learner, state)
        offset = np.asarray(position, dtype=float) - point if position is not None else None
        reached = offset is not None and float(offset @ offset) <= radius**2
        return reached, not reached and state.steps >= limit
    reached = False
    if nearest >= 0:
        reached = state.subgoal_macro >= 0 and nearest == state.subgoal_macro
        if state.target is not None and nearest == learner.targets.targets[state.target]:
            state.target_hit = True
    exceeded = not reached and state.steps >= config.option_steps
    return reached, exceeded


def resolve_observation_layout(layout: str, task_space: spaces.Space) -> str:
    """
    The layout ``"auto"`` stands for with this task observation space: ``"flat"`` for vectors
    (one-hot or concatenated, the same network input as the Dict's, cheaper per step), ``"dict"``
    for anything else (images keep their shape for a CNN). ``"dict"`` and ``"flat"`` stay as asked.
    """
    if layout != "auto":
        return layout
    vector = isinstance(task_space, (spaces.Discrete, spaces.MultiDiscrete, spaces.MultiBinary)) or (
        isinstance(task_space, spaces.Box) and len(task_space.shape) <= 1
    )
    return "flat" if vector else "dict"


class ExecutorObservation:
    """
    The executor's observation in the configured layout (``"auto"`` resolved by
    :func:`resolve_observation_layout`; :attr:`layout` is the one in use): ``"dict"`` keeps SB3's goal-env keys,
    ``"flat"`` concatenates ``achieved_goal, desired_goal, flatten(observation)`` into one Box
    (gymnasium's ``flatten``: a ``Discrete`` becomes one-hot, as SB3 would encode it).

    The flat order is the Dict space's sorted key order, which is the order SB3's
    ``CombinedExtractor`` concatenates the keys in: an ``MlpPolicy`` on the flat layout sees the
    very input vector a ``MultiInputPolicy`` builds from the Dict layout, so the two train alike.
    """

    def __init__(self, layout: str, task_space: spaces.Space, goal_spaces: tuple[spaces.Box, spaces.Box]) -> None:
        if layout not in ("auto", "dict", "flat"):
            raise ValueError(f"observation_layout must be 'auto', 'dict' or 'flat', got {layout!r}")
        layout = resolve_observation_layout(layout, task_space)
        self.layout = layout
        self.task_space = task_space
        desired, achieved = goal_spaces
        self._discrete_n = int(task_space.n) if isinstance(task_space, spaces.Discrete) and task_space.start == 0 else None
        if layout == "dict":
            self.space: spaces.Space = spaces.Dict(
                {"observation": task_space, "desired_goal": desired, "achieved_goal": achieved}
            )
        elif layout == "flat":
            flat = spaces.flatten_space(task_space)
            if not isinstance(flat, spaces.Box):
                raise ValueError(f"observation_layout='flat' needs a flattenable observation space, got {task_space}")
            self._task_dim = int(flat.shape[0])
            low = np.concatenate([achieved.low, desired.low, flat.low]).astype(np.float32)
            high = np.concatenate([achieved.high, desired.high, flat.high]).astype(np.float32)
            self.space = spaces.Box(low, high, dtype=np.float32)

    def build(
        self,
        observation: Any,
        encoder: GoalEncoder,
        learner: HACLLearner,
        subgoal: int,
        position: np.ndarray,
        nearest: int,
        probe: Optional[np.ndarray] = None,
    ) -> Any:
        """
        One executor observation (``subgoal``: the subgoal's macro-state, -1 for none, or
        :data:`PROBE` with the ``probe`` point); the flat layout has the goals written straight into
        it (the per-step path).
        """
        if self.layout == "dict":
            desired, achieved = encoder.encode(learner, subgoal, position, nearest, probe)
            return {"observation": observation, "desired_goal": desired, "achieved_goal": achieved}
        goal_dim = encoder.goal_dim
        out = np.zeros(2 * goal_dim + self._task_dim, dtype=np.float32)
        achieved, desired = out[:goal_dim], out[goal_dim : 2 * goal_dim]
        encoder.encode_into(learner, subgoal, position, nearest, achieved=achieved, desired=desired, probe=probe)
        if self._discrete_n is not None:  # the paper's tasks: the one-hot gymnasium's flatten gives, written in place
            out[2 * goal_dim + int(observation)] = 1.0
        else:
            out[2 * goal_dim :] = np.asarray(spaces.flatten(self.task_space, observation), dtype=np.float32)
        return out

    def make(self, observation: Any, desired: np.ndarray, achieved: np.ndarray) -> Any:
        """The executor observation from an already encoded goal pair."""
        if self.layout == "dict":
            return {"observation": observation, "desired_goal": desired, "achieved_goal": achieved}
        flat = spaces.flatten(self.task_space, observation)
        return np.concatenate([achieved, desired, np.asarray(flat, dtype=np.float32)])

    def make_batch(self, observations: np.ndarray, desired: np.ndarray, achieved: np.ndarray) -> Any:
        if self.layout == "dict":
            return {"observation": observations, "desired_goal": desired, "achieved_goal": achieved}
        return np.stack([self.make(obs, d, a) for obs, d, a in zip(observations, desired, achieved, strict=True)])


class GoalEncoder:
    """
    The executor's ``desired_goal`` and ``achieved_goal``.

    - ``"onehot"`` (the paper): one-hot over ``max_macros`` of the subgoal and of the agent's nearest
      macro-state. Works with ``HerReplayBuffer``.
    - ``"relative"``: ``desired_goal = (subgoal position - agent position) * scale`` and
      ``achieved_goal = agent position * scale``. It generalises to new macro-states (no new input
      unit), but HER's relabelling does not apply to it.

    :param encoding: ``"onehot"`` or ``"relative"``
    :param max_macros: one-hot size
    :param position_dim: dimension of agent positions
    :param scale: position scale of the relative encoding
    """

    def __init__(self, encoding: str, max_macros: int, position_dim: int, scale: float) -> None:
        if encoding not in ("onehot", "relative"):
            raise ValueError(f"goal_encoding must be 'onehot' or 'relative', got {encoding!r}")
        self.encoding = encoding
        self.max_macros = max_macros
        self.position_dim = position_dim
        self.scale = scale
        self._goal_graph: Optional[StateGraph] = None
        self._goal_macro = -1
        self._goal: list[float] = []

    def spaces(self) -> tuple[spaces.Box, spaces.Box]:
        if self.encoding == "onehot":
            box = spaces.Box(0.0, 1.0, (self.max_macros,), dtype=np.float32)
            return box, box
        box = spaces.Box(-_GOAL_BOUND, _GOAL_BOUND, (self.position_dim,), dtype=np.float32)
        return box, box

    @property
    def goal_dim(self) -> int:
        """Size of ``desired_goal`` (and of ``achieved_goal``)."""
        return self.max_macros if self.encoding == "onehot" else self.position_dim

    def encode(
        self, learner: HACLLearner, subgoal: int, position: np.ndarray, nearest: int, probe: Optional[np.ndarray] = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """
        ``(desired_goal, achieved_goal)`` of the agent at ``position`` (nearest macro-state
        ``nearest``, -1 for none), with the subgoal macro-state ``subgoal`` (-1 for none, or
        :data:`PROBE` for the point ``probe``).
        """
        desired = np.zeros(self.goal_dim, dtype=np.float32)
        achieved = np.zeros(self.goal_dim, dtype=np.float32)
        self.encode_into(learner, subgoal, position, nearest, achieved=achieved, desired=desired, probe=probe)
        return desired, achieved

    def encode_into(
        self,
        learner: HACLLearner,
        subgoal: int,
        position: np.ndarray,
        nearest: int,
        achieved: np.ndarray,
        desired: np.ndarray,
        probe: Optional[np.ndarray] = None,
    ) -> None:
        """:meth:`encode` into two zero-filled float32 arrays (views of a flat observation)."""
        if self.encoding == "onehot":
            if subgoal >= 0:
                desired[subgoal] = 1.0
            if nearest >= 0:
                achieved[nearest] = 1.0
            return
        # The committed results fix the rounding (it steers training): achieved is the float32
        # product of float32(position) and the scale; desired is computed in float64, then
        # rounded to float32. Plain Python floats are float64, and the slice assignments round.
        achieved[:] = position
        achieved *= self.scale
        if subgoal >= 0:
            goal = self._goal_position(learner, subgoal)
        elif subgoal < -1:
            point = subgoal_point(learner, subgoal, probe)
            if point is None:
                return
            goal = point.tolist()
        else:
            return
        scale = self.scale
        desired[:] = [(g - p) * scale for g, p in zip(goal, position.tolist(), strict=True)]

    def _goal_position(self, learner: HACLLearner, macro: int) -> list[float]:
        # The subgoal changes once per option, the agent every step: remember the last goal's
        # position. A macro-state never moves, so (graph object, macro index) identifies it.
        graph = learner.graph
        if graph is not self._goal_graph or macro != self._goal_macro:
            self._goal_graph, self._goal_macro = graph, macro
            self._goal = graph.position_of(macro).tolist()
        return self._goal

    def reached(self, learner: HACLLearner, achieved: np.ndarray, desired: np.ndarray) -> np.ndarray:
        """Vectorised: whether ``achieved`` is in the subgoal's macro-state (for ``compute_reward``)."""
        achieved = np.atleast_2d(achieved)
        desired = np.atleast_2d(desired)
        if self.encoding == "onehot":
            return (desired.max(axis=1) > 0) & (achieved.argmax(axis=1) == desired.argmax(axis=1)) & (achieved.max(axis=1) > 0)
        if learner.graph.n_macros == 0:
            return np.zeros(len(achieved), dtype=bool)
        agent = achieved / self.scale
        goal = agent + desired / self.scale
        agent_macro, _ = learner.graph.nearest(agent.astype(float))
        goal_macro, _ = learner.graph.nearest(goal.astype(float))
        return (agent_macro == goal_macro) & np.any(desired != 0, axis=1)
