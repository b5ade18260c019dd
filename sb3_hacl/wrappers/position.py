"""Agent position in ``info``: the first of the HACL wrappers."""

from __future__ import annotations

import math
from typing import Any, Optional, Union

import gymnasium as gym
import numpy as np

from sb3_hacl.envs.adapter import PositionFn, adapter_for
from sb3_hacl.positions import position_fn_name, resolve_position_fn

POSITION_KEY = "agent_position"
_PYTHON_CHECK_MAX_DIM = 8


class AgentPositionWrapper(gym.Wrapper[Any, Any, Any, Any], gym.utils.RecordConstructorArgs):
    """
    Put the agent's position (a 1-d float array) in ``info["agent_position"]`` at every reset and
    step.

    :param env: the task env
    :param position_fn: see :func:`sb3_hacl.positions.resolve_position_fn` (detected if ``None``)
    :raises ValueError: at construction if no position function fits the env; at run time if a
        position is not finite
    """

    def __init__(self, env: gym.Env, position_fn: Union[str, PositionFn, None] = None) -> None:
        # the spec holds picklable values only (SubprocVecEnv sends it between processes): a callable by its name
        named = position_fn_name(position_fn)
        gym.utils.RecordConstructorArgs.__init__(self, position_fn=named)
        super().__init__(env)
        self.position_fn = resolve_position_fn(env, position_fn)
        self._position_dim: Optional[int] = None
        # A family's locator (our own tasks'): bound once instead of walking the wrapper chain each
        # step, and trusted (a finite 1-d float array); any other env's positions are checked.
        adapter = adapter_for(env)
        trusted = adapter is not None and adapter.locator is not None and self.position_fn is adapter.position
        self._bound = adapter.locator(env) if trusted else None  # type: ignore[union-attr,misc]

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
        if self._bound is not None:  # the native tasks return a finite 1-d float array
            return self._bound()
        position = np.asarray(self.position_fn(self.env), dtype=float).reshape(-1)
        # per-step path: a Python-level check beats numpy's reductions on the usual 1-3 dims
        values = position.tolist() if position.size <= _PYTHON_CHECK_MAX_DIM else None
        finite = all(map(math.isfinite, values)) if values is not None else bool(np.isfinite(position).all())
        if position.size == 0 or not finite:
            raise ValueError(f"the agent position {position!r} is not a finite, non-empty vector")
        if self._position_dim is None:
            self._position_dim = position.size
        elif position.size != self._position_dim:
            raise ValueError(
                f"the position function returned a position of dimension {position.size} after ones of dimension "
                f"{self._position_dim}: a position function must always return the same number of values"
            )
        return position

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        info[POSITION_KEY] = self._locate()
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        info[POSITION_KEY] = self._locate()
        return obs, float(reward), terminated, truncated, info
