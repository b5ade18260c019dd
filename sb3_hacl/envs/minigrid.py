"""The ``minigrid`` task adapter: MiniGrid's envs, located by ``env.unwrapped.agent_pos``."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from sb3_hacl.envs.adapter import TaskAdapter, register_adapter


def minigrid_position(env: gym.Env) -> np.ndarray:
    """Position ``(x, y)`` of the agent's cell in a MiniGrid env."""
    return np.asarray(env.unwrapped.agent_pos, dtype=float)  # type: ignore[attr-defined]


MINIGRID = register_adapter(
    TaskAdapter("minigrid", detects=lambda env: hasattr(env.unwrapped, "agent_pos"), position=minigrid_position)
)

__all__ = ["MINIGRID", "minigrid_position"]
