"""
The types the hierarchy's parts pass to each other, as SB3's ``type_aliases``: the roles of the two
high-level conductors, what an env reports at an option's end, and the policy-step protocol of the
exact optimality checks. A leaf module: it imports nothing of the package, so every other module
can use it without an import cycle.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Optional

#: the two high-level roles: HC-explore (reach the curriculum's targets) and HC-exploit (the task's reward)
EXPLORE, EXPLOIT = "explore", "exploit"

#: ``step_fn(observation, policy_state) -> (action, next_policy_state)``: SB3's ``predict(obs,
#: state)`` with deterministic actions. The optimality checks need the policy state hashable (e.g.
#: a tuple of the current option and the previous subgoal); it is ``initial_state`` at an episode start.
PolicyStep = Callable[[Any, Any], tuple[Any, Any]]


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
    :param subgoal: the subgoal slot, planned or chosen (``None``: not a slot of the target set)
    :param episode_end: the real episode ended with this option
    :param terminated: ... and ended for good (the task's termination, not a step limit)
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
    subgoal: Optional[int] = None
    episode_end: bool = False
    terminated: bool = False

    def __deepcopy__(self, memo: dict) -> OptionReport:
        # immutable: SB3's DummyVecEnv deep-copies every info each step, and a copy buys nothing
        return self
