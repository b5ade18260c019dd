"""
The ``native`` task adapter: any env whose ``unwrapped`` has an ``agent_position()`` method, the
paper's tasks (:class:`~sb3_hacl.envs.GridMazeEnv`, :class:`~sb3_hacl.envs.StochasticChainEnv`)
among them. A ``background_image()`` method, if there is one, gives the picture the graph is
drawn over; the chain and the mazes have an exact optimality check.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Optional

import gymnasium as gym
import numpy as np

from sb3_hacl.envs.adapter import StepFnFactory, TaskAdapter, register_adapter
from sb3_hacl.envs.chain import StochasticChainEnv
from sb3_hacl.envs.maze import GridMazeEnv
from sb3_hacl.envs.optimality import OptimalityResult, is_optimal_chain_policy, is_optimal_maze_policy


def native_position(env: gym.Env) -> np.ndarray:
    """Position of an env that defines ``agent_position()`` (the paper's tasks)."""
    return np.asarray(env.unwrapped.agent_position(), dtype=float)  # type: ignore[attr-defined]


def _is_native(env: gym.Env) -> bool:
    return callable(getattr(env.unwrapped, "agent_position", None))


def _own_task_locator(env: gym.Env) -> Optional[Callable[[], np.ndarray]]:
    """Our own tasks return a finite 1-d float array: bind ``agent_position`` once, unchecked."""
    unwrapped = env.unwrapped
    return unwrapped.agent_position if isinstance(unwrapped, (GridMazeEnv, StochasticChainEnv)) else None


def _background(env: gym.Env) -> Any:
    draw = getattr(env.unwrapped, "background_image", None)
    return draw() if callable(draw) else None


def exact_optimality(step_fn: StepFnFactory, env: gym.Env) -> Optional[OptimalityResult]:
    """
    Exact optimality on the chain or a maze (``None`` for other native tasks). The chain check
    walks every situation the deterministic agent can reach (its state is the option: previous
    subgoal, subgoal, steps); the maze check walks the one deterministic episode.

    :param step_fn: the policy's :meth:`~sb3_hacl.agent.HierarchicalAgent.step_fn`
    :param env: the task env
    """
    unwrapped = env.unwrapped
    if isinstance(unwrapped, StochasticChainEnv):

        def chain_obs(state: int) -> dict[str, Any]:
            return {"observation": state, "agent_position": np.array([float(state)])}

        return is_optimal_chain_policy(step_fn(chain_obs), n_states=unwrapped.n_states)
    if isinstance(unwrapped, GridMazeEnv):
        maze = unwrapped

        def maze_obs(obs: Any) -> dict[str, Any]:
            return {"observation": obs, "agent_position": maze.agent_position()}

        return is_optimal_maze_policy(step_fn(maze_obs), env)
    return None


NATIVE = register_adapter(
    TaskAdapter(
        "native",
        detects=_is_native,
        position=native_position,
        locator=_own_task_locator,
        background=_background,
        optimality=exact_optimality,
    )
)

__all__ = ["NATIVE", "exact_optimality", "native_position"]
