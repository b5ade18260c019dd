"""
Flat goal-conditioned RL with SB3's ``HerReplayBuffer``: a task env with a fixed goal position
seen as a goal env, so that any off-policy SB3 algorithm (DQN on the mazes) can relabel its
failures with the places it did reach.

No hierarchy: the desired goal is always the task's goal; HER's relabelling alone supplies the
dense learning signal.
"""

from __future__ import annotations

from typing import Any, Optional, SupportsFloat, Union

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_hacl.positions import PositionFn, position_fn_name, resolve_position_fn
from sb3_hacl.validation import check_float


def task_goal_position(env: gym.Env) -> np.ndarray:
    """The goal position of a task that defines ``goal_position()`` (the project's mazes)."""
    unwrapped = env.unwrapped
    if not callable(getattr(unwrapped, "goal_position", None)):
        raise ValueError(f"{type(unwrapped).__name__} has no goal_position(): pass goal= to GoalPositionEnv")
    goal: Any = unwrapped.goal_position()  # type: ignore[attr-defined]
    return np.asarray(goal, dtype=float).reshape(-1)


class GoalPositionEnv(gym.Wrapper[dict[str, Any], Any, Any, Any], gym.utils.RecordConstructorArgs):
    """
    ``Dict(observation, achieved_goal, desired_goal)``: the task observation, the agent's position
    and the goal's position. The reward is goal-env style, ``0`` when the agent is at the desired
    goal (every coordinate within ``tolerance``) and ``-1`` otherwise, which is what
    :meth:`compute_reward` recomputes for HER's relabelled goals; ``terminated`` and ``truncated``
    are the task's (the real goal ends the episode). ``info["is_success"]`` is "at the desired goal",
    ``info["task_reward"]`` the task's own reward.

    :param env: the task env
    :param goal: the desired goal position; ``None``: ``env.unwrapped.goal_position()``
    :param position_fn: how to locate the agent (see :func:`sb3_hacl.positions.resolve_position_fn`)
    :param tolerance: per-coordinate distance that counts as reached (0 on a grid)
    """

    def __init__(
        self,
        env: gym.Env,
        goal: Optional[np.ndarray] = None,
        position_fn: Union[str, PositionFn, None] = None,
        tolerance: float = 0.0,
    ) -> None:
        named = position_fn_name(position_fn)
        gym.utils.RecordConstructorArgs.__init__(self, goal=goal, position_fn=named, tolerance=tolerance)
        super().__init__(env)
        self.locate = resolve_position_fn(env, position_fn)
        self.goal = task_goal_position(env) if goal is None else np.asarray(goal, dtype=float).reshape(-1)
        self.tolerance = check_float("tolerance", tolerance, minimum=0.0)
        if not np.all(np.isfinite(self.goal)) or self.goal.size == 0:
            raise ValueError(f"goal must be a finite, non-empty position, got {goal!r}")
        box = spaces.Box(-np.inf, np.inf, self.goal.shape, dtype=np.float32)
        self.observation_space = spaces.Dict({"observation": env.observation_space, "achieved_goal": box, "desired_goal": box})

    def _observation(self, observation: Any) -> dict[str, Any]:
        achieved = np.asarray(self.locate(self.env), dtype=np.float32).reshape(-1)
        if achieved.shape != self.goal.shape:
            raise ValueError(f"agent position {achieved} and goal {self.goal} differ in shape")
        return {"observation": observation, "achieved_goal": achieved, "desired_goal": self.goal.astype(np.float32)}

    def reset(
        self, *, seed: Optional[int] = None, options: Optional[dict[str, Any]] = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        observation, info = self.env.reset(seed=seed, options=options)
        return self._observation(observation), info

    def step(self, action: Any) -> tuple[dict[str, Any], SupportsFloat, bool, bool, dict[str, Any]]:
        observation, task_reward, terminated, truncated, info = self.env.step(action)
        goal_observation = self._observation(observation)
        reward = float(self.compute_reward(goal_observation["achieved_goal"], goal_observation["desired_goal"], info))
        info["is_success"] = reward == 0.0
        info["task_reward"] = float(task_reward)
        return goal_observation, reward, terminated, truncated, info

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        """Vectorised: ``0`` where ``achieved_goal`` is within ``tolerance`` of ``desired_goal``, else ``-1``."""
        reached = np.all(np.abs(np.asarray(achieved_goal) - np.asarray(desired_goal)) <= self.tolerance, axis=-1)
        return np.where(reached, 0.0, -1.0).astype(np.float32)
