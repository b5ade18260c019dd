"""
The per-env half of HACL: gymnasium wrappers, each with one job, composable in this order:

``task -> Monitor -> AgentPositionWrapper -> GraphRecorder -> HACLOptionWrapper``

:func:`make_hacl_env` builds that stack.
"""

from __future__ import annotations

from typing import Any, Optional, Union

import gymnasium as gym
from stable_baselines3.common.monitor import Monitor

from sb3_hacl.config import HACLConfig, resolve_config
from sb3_hacl.learner import EXPLOIT
from sb3_hacl.positions import PositionFn
from sb3_hacl.wrappers.option import REPORT_KEY, HACLOptionWrapper
from sb3_hacl.wrappers.position import POSITION_KEY, AgentPositionWrapper
from sb3_hacl.wrappers.recorder import TRAJECTORY_KEY, GraphRecorder


def make_hacl_env(
    env: gym.Env,
    config: Union[HACLConfig, dict[str, Any], str, None] = None,
    role: str = EXPLOIT,
    position_fn: Union[str, PositionFn, None] = None,
    monitor: bool = True,
    monitor_file: Optional[str] = None,
    seed: Optional[int] = None,
) -> HACLOptionWrapper:
    """
    Wrap a task env for HACL training: ``Monitor`` (real episode statistics), the agent position,
    graph recording (with the config's clip length), and the option wrapper. Montezuma's Revenge
    also gets its key-point tracker and :class:`~sb3_hacl.montezuma.LifeLossEndsEpisode` above the ``Monitor`` (a lost
    life ends the option episode, so the clip length drops the positions before a death), and the
    executor's 80x80 view with the painted subgoal on top
    (:class:`~sb3_hacl.montezuma.MontezumaExecutorObservation`).

    :param env: the task env
    :param config: HACL hyperparameters (a config, a dict of fields, or a preset name)
    :param role: the initial role; the callback reassigns roles
    :param position_fn: how to locate the agent (detected for known envs)
    :param monitor: add SB3's ``Monitor`` inside (leave it on: SB3's episode logging reads it)
    :param monitor_file: ``Monitor`` CSV path
    :param seed: seed of the subgoal sampling
    """
    resolved = resolve_config(config)
    from sb3_hacl.montezuma import is_montezuma

    montezuma = is_montezuma(env)
    if monitor:
        env = Monitor(env, filename=monitor_file)
    if montezuma:
        env = _montezuma_task_stack(env)
    env = AgentPositionWrapper(env, position_fn)
    env = GraphRecorder(env, clip_length=resolved.clip_length)
    wrapped = HACLOptionWrapper(env, resolved, role=role, seed=seed)
    if montezuma and wrapped.layout.layout == "dict":
        from sb3_hacl.montezuma import MontezumaExecutorObservation

        return MontezumaExecutorObservation(wrapped)  # type: ignore[return-value]
    return wrapped


def _montezuma_task_stack(env: gym.Env) -> gym.Env:
    """Per-game key points above the Monitor, then a lost life ends the episode (the clip's deaths)."""
    from sb3_hacl.montezuma import LifeLossEndsEpisode, MontezumaKeyPoints

    return LifeLossEndsEpisode(MontezumaKeyPoints(env))


__all__ = [
    "POSITION_KEY",
    "REPORT_KEY",
    "TRAJECTORY_KEY",
    "AgentPositionWrapper",
    "GraphRecorder",
    "HACLOptionWrapper",
    "make_hacl_env",
]
