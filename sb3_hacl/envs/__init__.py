"""
The paper's tasks, registered with gymnasium under the ``HACL`` namespace on ``import sb3_hacl``:

- ``HACL/StochasticChain-v0``: the 17-state stochastic chain, step limit 500
  (``n_states`` and ``max_episode_steps`` are kwargs of ``gym.make``)
- ``HACL/Maze15-v0``: the shipped 15x15 maze (73-step shortest path), step limit 500
- ``HACL/Maze20-v0``: the shipped 20x20 maze (97-step shortest path), step limit 800
- ``HACL/Maze30-v0``, ``HACL/Maze40-v0``: bigger generated mazes (202- and 399-step shortest
  paths), step limits 2000 and 4000: about ten times the path, as for the paper's sizes

A custom maze is ``gym.make("HACL/Maze15-v0", layout=ascii_text)``.

Task families are adapters (:mod:`sb3_hacl.envs.adapter`), one file each: ``native``
(:mod:`~sb3_hacl.envs.native`), ``minigrid`` (:mod:`~sb3_hacl.envs.minigrid`, which also registers
``HACL/MiniGrid-*``), ``montezuma`` (:mod:`~sb3_hacl.envs.montezuma`) and ``pointmaze``
(:mod:`~sb3_hacl.envs.pointmaze`, ``HACL/PointMaze15-v0`` and ``HACL/PointMaze20-v0``), registered
here; the first one asked is the last registered.
"""

from typing import Any

import gymnasium as gym
from gymnasium.envs.registration import register, registry

from sb3_hacl.envs import minigrid, montezuma, native, pointmaze  # noqa: F401  (registers the adapters; the last is asked first)
from sb3_hacl.envs.adapter import (
    METRICS_KEY,
    TaskAdapter,
    adapter_for,
    adapter_for_id,
    get_adapter,
    register_adapter,
    register_family_ids,
)
from sb3_hacl.envs.chain import StochasticChainEnv
from sb3_hacl.envs.maze import GridMazeEnv
from sb3_hacl.envs.maze_layout import (
    MazeLayout,
    generate_maze,
    generate_rooms,
    generate_spiral,
    generate_zigzag,
    load_shipped_layout,
    parse_layout,
)
from sb3_hacl.envs.optimality import (
    OptimalityResult,
    chain_canonical_policy_return,
    chain_optimal_return,
    chain_optimal_return_infinite_horizon,
    is_optimal_chain_policy,
    is_optimal_maze_policy,
)

#: gymnasium id -> (entry point, default kwargs; ``max_episode_steps`` is the registered ``TimeLimit``)
REGISTRATIONS: dict[str, tuple[str, dict[str, Any]]] = {
    "HACL/StochasticChain-v0": ("sb3_hacl.envs.chain:StochasticChainEnv", {"n_states": 17, "max_episode_steps": 500}),
    "HACL/Maze15-v0": ("sb3_hacl.envs.maze:GridMazeEnv", {"layout": "maze15", "max_episode_steps": 500}),
    "HACL/Maze20-v0": ("sb3_hacl.envs.maze:GridMazeEnv", {"layout": "maze20", "max_episode_steps": 800}),
    "HACL/Maze30-v0": ("sb3_hacl.envs.maze:GridMazeEnv", {"layout": "maze30", "max_episode_steps": 2000}),
    "HACL/Maze40-v0": ("sb3_hacl.envs.maze:GridMazeEnv", {"layout": "maze40", "max_episode_steps": 4000}),
}


def make_task_env(env_id: str, **kwargs: Any) -> gym.Env:
    """
    ``gym.make`` that also knows the task families' own ids (MiniGrid's, ALE's: their packages
    are imported on demand, :func:`~sb3_hacl.envs.adapter.register_family_ids`), and checks the
    step limit it is given.

    :raises ValueError: for a ``max_episode_steps`` that is not an integer >= 1 (or ``None``)
    :raises gymnasium.error.NameNotFound: (and gymnasium's other unknown-id errors) for an id no
        package registered, with a pointer to gymnasium's ``module:id`` form
    """
    limit = kwargs.get("max_episode_steps")
    if limit is not None and (isinstance(limit, bool) or not isinstance(limit, int) or limit < 1):
        raise ValueError(f"max_episode_steps must be an integer >= 1 (or null for none), got {limit!r}")
    register_family_ids(env_id)
    try:
        return gym.make(env_id, **kwargs)
    except (gym.error.NameNotFound, gym.error.NamespaceNotFound, gym.error.VersionNotFound) as unknown:
        raise type(unknown)(
            f"{unknown} An env of your own package is named in gymnasium's module:id form, e.g. "
            "'my_package.envs:MyEnv-v0', which imports my_package.envs first"
        ) from None


def register_envs() -> None:
    """
    Register the tasks with gymnasium (idempotent). The step limit is the spec's
    ``max_episode_steps``, applied by gymnasium's ``TimeLimit``; the env's own limit is off
    (``max_episode_steps=None``), so ``gym.make(id, max_episode_steps=n)`` sets the one limit there is.
    """
    for env_id, (entry_point, kwargs) in REGISTRATIONS.items():
        if env_id not in registry:
            env_kwargs = {**kwargs, "max_episode_steps": None}
            register(id=env_id, entry_point=entry_point, kwargs=env_kwargs, max_episode_steps=kwargs["max_episode_steps"])


register_envs()


__all__ = [
    "METRICS_KEY",
    "REGISTRATIONS",
    "GridMazeEnv",
    "MazeLayout",
    "OptimalityResult",
    "StochasticChainEnv",
    "TaskAdapter",
    "adapter_for",
    "adapter_for_id",
    "chain_canonical_policy_return",
    "chain_optimal_return",
    "chain_optimal_return_infinite_horizon",
    "generate_maze",
    "generate_rooms",
    "generate_spiral",
    "generate_zigzag",
    "get_adapter",
    "is_optimal_chain_policy",
    "is_optimal_maze_policy",
    "load_shipped_layout",
    "make_task_env",
    "parse_layout",
    "register_adapter",
    "register_envs",
]
