"""
Options: one high-level decision and the executor's run towards it.

Shared by the training wrapper (:class:`~sb3_hacl.wrappers.HACLOptionWrapper`) and the trained
agent (:class:`~sb3_hacl.agent.HierarchicalAgent`), so both follow the same rules:

- an option lasts at least one executor step, and ends when the agent's nearest macro-state is the
  subgoal (reached), after ``option_steps`` steps (exceeded), or when the real episode ends;
- the context of the next decision is the last subgoal *reached* (``START`` before any): after an
  exceeded option the conductor decides again from the same context (:func:`end_option`).

How the executor sees its subgoal (the observation layouts and goal encodings) is
:mod:`sb3_hacl.wrappers.observation`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from sb3_hacl.high_level import HighLevel
from sb3_hacl.type_aliases import EXPLORE

#: ``OptionState.subgoal_macro`` of a probe: a point beyond the known graph, not a macro-state
PROBE = -2
#: ``OptionState.subgoal_macro`` of the planner's last approach: the very point where the best reward was
REWARD = -3
#: ``OptionState.subgoal_macro`` of go-anywhere's last approach: the goal point itself (held in ``probe``)
GOAL = -4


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
    :param probe: the probe point while ``subgoal_macro == PROBE`` (the goal point while ``GOAL``)
    :param probe_due: the next option probes (the env has just reached its frontier target)
    :param exploiting: an explorer that reached its target hands the rest of its real episode to
        HC-exploit (``config.exploit_on_arrival``)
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
    exploiting: bool = False


def new_episode(learner: HighLevel, role: str, rng: np.random.Generator) -> OptionState:
    """State at a real episode start; HC-explore draws a target from the last ``n`` targets."""
    state = OptionState(previous=learner.config.max_targets)
    if role == EXPLORE and learner.ready:
        state.target = learner.draw_explore_target(rng)
    return state


def decide(
    learner: HighLevel,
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
    if not config.planning and config.aim_at_target and role == EXPLORE and _aim_at_target(learner, state, nearest):
        return
    if config.planning and _plan(learner, role, state, rng, deterministic, nearest):
        if state.subgoal_macro == nearest and state.target is not None:
            _start_probe(learner, state, rng, position)  # an explorer already at its target: explore around it
        return
    target = 0 if role != EXPLORE else state.target
    state.subgoal = learner.conductors[role].act(target, state.previous, n_live, rng, deterministic)  # type: ignore[arg-type]
    state.subgoal_macro = learner.macro_of_slot(state.subgoal)


def _start_probe(learner: HighLevel, state: OptionState, rng: np.random.Generator, position: Optional[np.ndarray]) -> bool:
    """Make the option a probe (see ``HACLConfig.probe_steps``); ``False`` where probes are off or impossible."""
    config = learner.config
    if position is None or config.probe_steps == 0 or config.goal_encoding == "onehot":
        return False
    direction = rng.normal(size=len(position))
    distance = config.probe_distance * config.delta * learner.probe_scale
    norm = max(float(np.linalg.norm(direction)), 1e-12)
    state.probe = np.asarray(position, dtype=float) + direction * (distance / norm)
    state.subgoal, state.subgoal_macro, state.planned = None, PROBE, True
    return True


def _aim_at_target(learner: HighLevel, state: OptionState, nearest: int) -> bool:
    """
    ``config.aim_at_target``: HC-explore's subgoal is its target itself, where a way there is known
    and the agent is not on it already (``False``: its conductor decides).
    """
    if state.target is None or nearest < 0:
        return False
    destination = learner.targets.targets[state.target]
    if destination == nearest or learner.graph.hops_to(destination)[nearest] < 0:
        return False
    state.subgoal, state.subgoal_macro, state.planned = learner.slot_of(destination), destination, True
    return True


def _plan(
    learner: HighLevel, role: str, state: OptionState, rng: np.random.Generator, deterministic: bool, nearest: int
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


def _relative(learner: HighLevel) -> bool:
    """A point subgoal (a probe, the reward's point) needs a position encoding (relative or absolute)."""
    return learner.config.goal_encoding != "onehot"


def _point_subgoal(learner: HighLevel, state: OptionState) -> tuple[np.ndarray, float, int]:
    """``(point, reach radius, step limit)`` of a point subgoal."""
    config = learner.config
    if state.subgoal_macro == PROBE:
        return state.probe, config.delta, config.probe_steps * learner.probe_scale  # type: ignore[return-value]
    if state.subgoal_macro == GOAL:
        return state.probe, config.delta / 2, config.option_steps  # type: ignore[return-value]
    return np.asarray(learner.best_reward_position, dtype=float), config.delta / 2, config.option_steps


def subgoal_point(learner: HighLevel, subgoal: int, probe: Optional[np.ndarray]) -> Optional[np.ndarray]:
    """The position of a subgoal: a macro-state's, a probe's or goal's (``probe``), the reward's (``None``: no subgoal)."""
    if subgoal >= 0:
        return learner.graph.position_of(subgoal)
    if subgoal in (PROBE, GOAL):
        return probe
    if subgoal == REWARD and learner.best_reward_position is not None:
        return np.asarray(learner.best_reward_position, dtype=float)
    return None


def steps_left(learner: HighLevel, state: OptionState) -> int:
    """The steps the current option had left before its step limit (0 at or past it)."""
    limit = _point_subgoal(learner, state)[2] if state.subgoal_macro < -1 else learner.config.option_steps
    return max(int(limit) - state.steps, 0)


def advance(
    learner: HighLevel, state: OptionState, nearest: int, extrinsic: float, position: Optional[np.ndarray] = None
) -> tuple[bool, bool]:
    """
    Account for one executor step that ended with the agent nearest to macro-state ``nearest``
    (at ``position``, which a probe needs).

    :return: ``(reached, exceeded)`` for this step
    """
    state.steps += 1
    state.extrinsic += extrinsic
    config = learner.config
    if state.subgoal_macro < -1:  # a point: a probe (reached within delta), the reward's or a goal (within delta / 2)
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


def end_option(state: OptionState, reached: bool) -> None:
    """
    An option ended: a reached subgoal of the target set becomes the context of the next decision
    (a planned subgoal outside the target set is none); an exceeded one leaves the context as it was.
    """
    if reached and state.subgoal is not None:
        state.previous = state.subgoal
