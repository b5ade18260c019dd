"""
The executor's view of its subgoal: the observation layouts (Dict with SB3's goal-env keys, or one
flat Box) and the goal encodings (one-hot over macro-states, or the relative position), shared by
the option wrapper and the saved agent.
"""

from __future__ import annotations

import math
from typing import Any, Optional

import numpy as np
from gymnasium import spaces

from sb3_hacl.graph import StateGraph
from sb3_hacl.high_level import HighLevel
from sb3_hacl.options import subgoal_point

#: Bound of the relative goal boxes (positions are scaled; anything sane is far inside).
_GOAL_BOUND = 1e6


def resolve_observation_layout(layout: str, task_space: spaces.Space) -> str:
    """
    The layout ``"auto"`` stands for with this task observation space: ``"flat"`` for vectors
    (one-hot or concatenated, the same network input as the Dict's, cheaper per step), and for a
    Dict or Tuple of vectors (a goal env's, e.g. Gymnasium-Robotics' mazes: SB3 takes no Dict inside
    a Dict); ``"dict"`` for anything else (images keep their shape for a CNN). ``"dict"`` and
    ``"flat"`` stay as asked.
    """
    if layout != "auto":
        return layout
    return "flat" if _is_vector(task_space) else "dict"


def _is_vector(space: spaces.Space) -> bool:
    if isinstance(space, (spaces.Dict, spaces.Tuple)):
        parts = space.spaces.values() if isinstance(space, spaces.Dict) else space.spaces
        return all(_is_vector(part) for part in parts)
    return isinstance(space, (spaces.Discrete, spaces.MultiDiscrete, spaces.MultiBinary)) or (
        isinstance(space, spaces.Box) and len(space.shape) <= 1
    )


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
        # SB3 takes no Dict inside a Dict: a Dict or Tuple task observation goes in flattened
        self._nested = isinstance(task_space, (spaces.Dict, spaces.Tuple))
        if layout == "dict":
            inner = spaces.flatten_space(task_space) if self._nested else task_space
            self.space: spaces.Space = spaces.Dict({"observation": inner, "desired_goal": desired, "achieved_goal": achieved})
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
        learner: HighLevel,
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
            inner = self._flat(observation) if self._nested else observation
            return {"observation": inner, "desired_goal": desired, "achieved_goal": achieved}
        goal_dim = encoder.goal_dim
        out = np.zeros(2 * goal_dim + self._task_dim, dtype=np.float32)
        achieved, desired = out[:goal_dim], out[goal_dim : 2 * goal_dim]
        encoder.encode_into(learner, subgoal, position, nearest, achieved=achieved, desired=desired, probe=probe)
        if self._discrete_n is not None:  # the paper's tasks: the one-hot gymnasium's flatten gives, written in place
            out[2 * goal_dim + int(observation)] = 1.0
        else:
            out[2 * goal_dim :] = self._flat(observation)
        return out

    def _flat(self, observation: Any) -> np.ndarray:
        """The task observation flattened; a Dict or Tuple one may come flattened already (the evaluation wrapper's)."""
        if isinstance(self.task_space, (spaces.Dict, spaces.Tuple)) and isinstance(observation, np.ndarray):
            return observation.astype(np.float32, copy=False)
        return np.asarray(spaces.flatten(self.task_space, observation), dtype=np.float32)

    def make(self, observation: Any, desired: np.ndarray, achieved: np.ndarray) -> Any:
        """The executor observation from an already encoded goal pair."""
        if self.layout == "dict":
            inner = self._flat(observation) if self._nested else observation
            return {"observation": inner, "desired_goal": desired, "achieved_goal": achieved}
        return np.concatenate([achieved, desired, self._flat(observation)])

    def make_batch(self, observations: np.ndarray, desired: np.ndarray, achieved: np.ndarray) -> Any:
        if self.layout == "dict":
            if self._nested:  # an object array of Dict observations, or a batch flattened already
                observations = np.stack([self._flat(obs) for obs in observations])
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
    - ``"absolute"``: ``desired_goal = subgoal position * scale`` and ``achieved_goal = agent
      position * scale``. It generalises like the relative one, and HER's relabelling applies: a
      later ``achieved_goal`` is a valid ``desired_goal``, reached where the agent's nearest
      macro-state is the goal's.

    :param encoding: ``"onehot"``, ``"relative"`` or ``"absolute"``
    :param max_macros: one-hot size
    :param position_dim: dimension of agent positions
    :param scale: position scale of the relative encoding
    :param clip: the relative encoding's longest offset, in position units before ``scale``: a
        subgoal farther away is given in its direction at this distance (0: no clip)
    """

    def __init__(self, encoding: str, max_macros: int, position_dim: int, scale: float, clip: float = 0.0) -> None:
        if encoding not in ("onehot", "relative", "absolute"):
            raise ValueError(f"goal_encoding must be 'onehot', 'relative' or 'absolute', got {encoding!r}")
        if clip and encoding != "relative":
            raise ValueError(f"goal_clip={clip} needs goal_encoding='relative', got {encoding!r}")
        self.encoding = encoding
        self.max_macros = max_macros
        self.position_dim = position_dim
        self.scale = scale
        self.clip = float(clip)
        self._goal_graph: Optional[StateGraph] = None
        self._goal_macro = -1
        self._goal_generation = -1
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
        self, learner: HighLevel, subgoal: int, position: np.ndarray, nearest: int, probe: Optional[np.ndarray] = None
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
        learner: HighLevel,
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
        if self.encoding == "absolute":
            desired[:] = [g * scale for g in goal]
            return
        offset = [g - p for g, p in zip(goal, position.tolist(), strict=True)]
        if self.clip:
            length = math.sqrt(sum(d * d for d in offset))
            if length > self.clip:
                offset = [d * (self.clip / length) for d in offset]
        desired[:] = [d * scale for d in offset]

    def _goal_position(self, learner: HighLevel, macro: int) -> list[float]:
        # The subgoal changes once per option, the agent every step: remember the last goal's
        # position. A macro-state never moves but by a graph's load_state_dict, so (graph object, its
        # generation, macro index) identifies it.
        graph = learner.graph
        if graph is not self._goal_graph or macro != self._goal_macro or graph.generation != self._goal_generation:
            self._goal_graph, self._goal_macro, self._goal_generation = graph, macro, graph.generation
            self._goal = graph.position_of(macro).tolist()
        return self._goal

    def reached(self, learner: HighLevel, achieved: np.ndarray, desired: np.ndarray) -> np.ndarray:
        """Vectorised: whether ``achieved`` is in the subgoal's macro-state (for ``compute_reward``)."""
        achieved = np.atleast_2d(achieved)
        desired = np.atleast_2d(desired)
        if self.encoding == "onehot":
            return (desired.max(axis=1) > 0) & (achieved.argmax(axis=1) == desired.argmax(axis=1)) & (achieved.max(axis=1) > 0)
        if learner.graph.n_macros == 0:
            return np.zeros(len(achieved), dtype=bool)
        agent = achieved / self.scale
        if self.encoding == "absolute":
            # a goal is a position: the origin is one too (PointMaze's centre), so no "no goal" test
            agent_macro, _ = learner.graph.nearest(agent.astype(float))
            goal_macro, _ = learner.graph.nearest((desired / self.scale).astype(float))
            return np.asarray(agent_macro == goal_macro)
        goal = agent + desired / self.scale
        agent_macro, _ = learner.graph.nearest(agent.astype(float))
        goal_macro, _ = learner.graph.nearest(goal.astype(float))
        return (agent_macro == goal_macro) & np.any(desired != 0, axis=1)
