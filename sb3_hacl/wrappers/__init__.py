"""
The per-env half of HACL: gymnasium wrappers, each with one job, composable in this order:

``task -> Monitor -> AgentPositionWrapper -> GraphRecorder -> HACLOptionWrapper``

:func:`make_hacl_env` builds that stack; :func:`make_eval_env` the one a trained agent plays on.
"""

from __future__ import annotations

from typing import Any, Optional, Union

import gymnasium as gym
from stable_baselines3.common.monitor import Monitor

from sb3_hacl.config import HACLConfig
from sb3_hacl.envs.adapter import adapter_for
from sb3_hacl.high_level import EXPLOIT
from sb3_hacl.positions import PositionFn
from sb3_hacl.presets import resolve_config
from sb3_hacl.wrappers.evaluation import PositionObservation, make_eval_env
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
    graph recording (with the config's clip length), and the option wrapper. A task family's
    adapter (:func:`~sb3_hacl.envs.adapter.adapter_for`) adds its task wrappers right above the
    ``Monitor`` and, for the Dict layout, its executor view on top: Montezuma's Revenge gets its
    key-point tracker and :class:`~sb3_hacl.envs.montezuma.LifeLossEndsEpisode` there (a lost life
    ends the option episode, so the clip length drops the positions before a death), and the
    executor's 80x80 view with the painted subgoal
    (:class:`~sb3_hacl.envs.montezuma.MontezumaExecutorObservation`).

    :param env: the task env
    :param config: HACL hyperparameters (a config, a dict of fields, or a preset name)
    :param role: the initial role; the callback reassigns roles
    :param position_fn: how to locate the agent (detected for known envs)
    :param monitor: add SB3's ``Monitor`` inside (leave it on: SB3's episode logging reads it)
    :param monitor_file: ``Monitor`` CSV path
    :param seed: seed of the subgoal sampling
    """
    resolved = resolve_config(config)
    adapter = adapter_for(env)
    if monitor:
        env = Monitor(env, filename=monitor_file)
    if adapter is not None:
        env = adapter.wrap_task(env)
    env = AgentPositionWrapper(env, position_fn)
    env = GraphRecorder(env, clip_length=resolved.clip_length)
    wrapped = HACLOptionWrapper(env, resolved, role=role, seed=seed)
    if adapter is not None and adapter.executor_view is not None and wrapped.layout.layout == "dict":
        return adapter.executor_view(wrapped)  # type: ignore[return-value]
    return wrapped


__all__ = [
    "POSITION_KEY",
    "REPORT_KEY",
    "TRAJECTORY_KEY",
    "AgentPositionWrapper",
    "GraphRecorder",
    "HACLOptionWrapper",
    "PositionObservation",
    "make_eval_env",
    "make_hacl_env",
]
