"""
A count-based exploration bonus over cells of the agent's position, shared by all envs of a run.

The bonus is ``beta / sqrt(n(cell))``, where ``n`` counts the visits of every env of the run to
the cell the agent has just entered (this visit included), so a cell's first visit earns
``beta`` and the bonus decays as the run learns where it has been. The cells are the agent's
position (the same position function HACL's state graph uses) divided by ``cell_size`` and
rounded down.

It is a ``VecEnvWrapper``, so the counts live in the training process and are shared by all
envs, whether a ``DummyVecEnv`` or a ``SubprocVecEnv`` runs them. The envs must put the agent's
position in ``info["agent_position"]`` at every step: wrap each one in
:class:`~sb3_hacl.wrappers.AgentPositionWrapper`, or build the whole thing with
:func:`make_count_bonus_env`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, Optional, Union

import gymnasium as gym
import numpy as np
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvStepReturn

from sb3_hacl.positions import PositionFn
from sb3_hacl.validation import check_float
from sb3_hacl.wrappers.position import POSITION_KEY, AgentPositionWrapper

Cell = tuple[int, ...]


def position_cell(position: Any, cell_size: float) -> Cell:
    """The cell of a position: ``floor(position / cell_size)`` in every coordinate."""
    return tuple(math.floor(value / cell_size) for value in np.asarray(position, dtype=float).reshape(-1).tolist())


class VecCountBonus(VecEnvWrapper):
    """
    Add ``beta / sqrt(n(cell))`` to every env's reward (see the module docstring).

    The extrinsic reward is left in a ``Monitor`` inside each env, so SB3's ``ep_rew_mean``
    stays the task's return. :attr:`last_bonus` holds the bonus of the last step, and
    :attr:`counts` the visit counts, cell by cell.

    :param venv: the vectorised envs; each must report ``info["agent_position"]``
    :param beta: bonus scale (``beta``), > 0
    :param cell_size: side of a cell in position units, > 0 (1 on the grid mazes: one cell each)
    :param paid_key: pay the bonus only on the steps whose ``info[paid_key]`` is true (every step
        is still counted); ``None``: every step is paid. HACL's ``explore_bonus`` pays only its
        explorers' steps this way.
    """

    def __init__(self, venv: VecEnv, beta: float = 0.1, cell_size: float = 1.0, paid_key: Optional[str] = None) -> None:
        super().__init__(venv)
        self.beta = check_float("beta", beta, minimum=0.0, min_inclusive=False)
        self.cell_size = check_float("cell_size", cell_size, minimum=0.0, min_inclusive=False)
        self.paid_key = paid_key
        self.counts: dict[Cell, int] = {}
        self.last_bonus = np.zeros(self.num_envs, dtype=np.float64)

    def reset(self) -> Any:
        return self.venv.reset()

    def step_wait(self) -> VecEnvStepReturn:
        observations, rewards, dones, infos = self.venv.step_wait()
        bonus = self.last_bonus
        for index, info in enumerate(infos):
            position = info.get(POSITION_KEY)
            if position is None:
                raise ValueError(
                    f"VecCountBonus: env {index} reports no info[{POSITION_KEY!r}]; wrap each env in "
                    "AgentPositionWrapper (or use make_count_bonus_env)"
                )
            cell = position_cell(position, self.cell_size)
            count = self.counts.get(cell, 0) + 1
            self.counts[cell] = count
            paid = self.paid_key is None or bool(info.get(self.paid_key, False))
            bonus[index] = self.beta / math.sqrt(count) if paid else 0.0
        return observations, (rewards + bonus).astype(rewards.dtype), dones, infos

    def state_dict(self) -> dict[str, Any]:
        """The visit counts and settings, as JSON-serialisable values (a continued run's counts)."""
        return {
            "beta": self.beta,
            "cell_size": self.cell_size,
            "counts": [[*cell, count] for cell, count in sorted(self.counts.items())],
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """
        Restore :meth:`state_dict`'s counts.

        :raises ValueError: if they were counted with another ``beta`` or ``cell_size``
        """
        for name in ("beta", "cell_size"):
            if float(state[name]) != getattr(self, name):
                raise ValueError(
                    f"VecCountBonus.load_state_dict: the counts were made with {name}={state[name]}, this wrapper has "
                    f"{getattr(self, name)}"
                )
        self.counts = {tuple(int(v) for v in row[:-1]): int(row[-1]) for row in state["counts"]}

    @property
    def n_cells(self) -> int:
        """Distinct cells visited so far."""
        return len(self.counts)

    def count_of(self, position: Any) -> int:
        """Visits so far to the cell of ``position``."""
        return self.counts.get(position_cell(position, self.cell_size), 0)


def make_count_bonus_env(
    env: Union[str, Callable[[], gym.Env]],
    n_envs: int = 6,
    beta: float = 0.1,
    cell_size: float = 1.0,
    position_fn: Union[str, PositionFn, None] = None,
    seed: Optional[int] = None,
    vec_env: str = "dummy",
    env_kwargs: Optional[dict[str, Any]] = None,
    wrapper_class: Optional[Callable[[gym.Env], gym.Env]] = None,
) -> VecCountBonus:
    """
    ``n_envs`` copies of a task env (each ``Monitor`` -> ``wrapper_class`` ->
    :class:`~sb3_hacl.wrappers.AgentPositionWrapper`), vectorised, under :class:`VecCountBonus`.

    >>> venv = make_count_bonus_env("HACL/Maze15-v0", n_envs=6, beta=0.1, seed=0)
    >>> PPO("MlpPolicy", venv).learn(200_000)

    :param env: a gymnasium id or a function returning a new env
    :param n_envs: parallel envs
    :param beta: bonus scale
    :param cell_size: cell side in position units
    :param position_fn: how to locate the agent (see :func:`sb3_hacl.positions.resolve_position_fn`)
    :param seed: SB3's ``make_vec_env`` seed
    :param vec_env: ``"dummy"`` or ``"subproc"``
    :param env_kwargs: keyword arguments of ``gym.make``
    :param wrapper_class: a wrapper applied to each env below the position (e.g. SB3's Atari wrapper)
    """
    if vec_env not in ("dummy", "subproc"):
        raise ValueError(f"vec_env must be 'dummy' or 'subproc', got {vec_env!r}")
    venv = make_vec_env(
        env,
        n_envs=n_envs,
        seed=seed,
        env_kwargs=env_kwargs,
        wrapper_class=_PositionAfter(wrapper_class, position_fn),
        vec_env_cls=SubprocVecEnv if vec_env == "subproc" else DummyVecEnv,
    )
    return VecCountBonus(venv, beta=beta, cell_size=cell_size)


class _PositionAfter:
    """A picklable ``wrapper_class``: the user's wrapper (if any), then the agent position."""

    def __init__(self, inner: Optional[Callable[[gym.Env], gym.Env]], position_fn: Union[str, PositionFn, None]) -> None:
        self.inner, self.position_fn = inner, position_fn

    def __call__(self, env: gym.Env) -> gym.Env:
        if self.inner is not None:
            env = self.inner(env)
        return AgentPositionWrapper(env, self.position_fn)
