"""The evaluation wrapper: what :class:`~sb3_hacl.agent.HierarchicalAgent` plays on."""

from __future__ import annotations

from typing import Any, Union

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_hacl.positions import PositionFn
from sb3_hacl.wrappers.position import POSITION_KEY, AgentPositionWrapper


class PositionObservation(gym.ObservationWrapper[dict[str, Any], Any, Any], gym.utils.RecordConstructorArgs):
    """
    The evaluation wrapper: ``Dict(observation=task observation, agent_position=position)``, the
    input :class:`HierarchicalAgent` needs (it must know where the agent is to track its options).
    A Dict or Tuple task observation (a goal env's) is flattened, as SB3 takes no nested Dict.
    Use :func:`make_eval_env` to build it.
    """

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        super().__init__(env)
        dim = int(env.get_wrapper_attr("position_dim"))
        task_space = env.observation_space
        # SB3 takes no Dict inside a Dict: a goal env's Dict observation travels flattened
        self._structured = task_space if isinstance(task_space, (spaces.Dict, spaces.Tuple)) else None
        self.observation_space = spaces.Dict(
            {
                "observation": task_space if self._structured is None else spaces.flatten_space(task_space),
                "agent_position": spaces.Box(-np.inf, np.inf, (dim,), dtype=np.float64),
            }
        )
        self._position = np.zeros(dim)

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        self._position = info[POSITION_KEY]
        return self.observation(obs), info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._position = info[POSITION_KEY]
        return self.observation(obs), float(reward), terminated, truncated, info

    def observation(self, observation: Any) -> dict[str, Any]:
        if self._structured is not None:
            observation = spaces.flatten(self._structured, observation)
        return {"observation": observation, "agent_position": self._position}


def make_eval_env(env: gym.Env, position_fn: Union[str, PositionFn, None] = None, monitor: bool = True) -> gym.Env:
    """Wrap a task env for :class:`HierarchicalAgent`: ``Monitor`` (episode stats), position, Dict observation."""
    from stable_baselines3.common.monitor import Monitor

    if monitor:
        env = Monitor(env)
    return PositionObservation(AgentPositionWrapper(env, position_fn))
