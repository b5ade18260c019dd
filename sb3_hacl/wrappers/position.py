"""Agent position in ``info``: the first of the HACL wrappers."""

from __future__ import annotations

from typing import Any, Optional, Union

import gymnasium as gym
import numpy as np

from sb3_hacl.positions import PositionFn, native_position, resolve_position_fn

POSITION_KEY = "agent_position"


class AgentPositionWrapper(gym.Wrapper):
    """
    Put the agent's position (a 1-d float array) in ``info["agent_position"]`` at every reset and
    step.

    :param env: the task env
    :param position_fn: see :func:`sb3_hacl.positions.resolve_position_fn` (detected if ``None``)
    :raises ValueError: at construction if no position function fits the env; at run time if a
        position is not finite
    """

    def __init__(self, env: gym.Env, position_fn: Union[str, PositionFn, None] = None) -> None:
        super().__init__(env)
        self.position_fn = resolve_position_fn(env, position_fn)
        self._position_dim: Optional[int] = None
        # the paper's tasks: bind agent_position once instead of walking the wrapper chain each step
        self._bound = env.unwrapped.agent_position if self.position_fn is native_position else None  # type: ignore[attr-defined]

    @property
    def position_dim(self) -> int:
        """Dimension of positions (probes the env once, resetting it if it must)."""
        if self._position_dim is None:
            try:
                probe = self._locate()
            except Exception:  # some envs (MiniGrid) have no position before the first reset
                self.env.reset()
                probe = self._locate()
            self._position_dim = len(probe)
        return self._position_dim

    def _locate(self) -> np.ndarray:
        raw = self._bound() if self._bound is not None else self.position_fn(self.env)
        position = np.asarray(raw, dtype=float).reshape(-1)
        if position.size == 0 or not np.isfinite(position).all():
            raise ValueError(f"the agent position {position!r} is not a finite, non-empty vector")
        return position

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        info[POSITION_KEY] = self._locate()
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        info[POSITION_KEY] = self._locate()
        return obs, float(reward), terminated, truncated, info
