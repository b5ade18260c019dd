"""
rl-zoo3 entry points: the HACL wrapper stack and callback, built from plain YAML values.

In a zoo hyperparameter file::

    HACL/Maze15-v0:
      env_wrapper:
        - sb3_hacl.zoo.HACLZooWrapper:
            config: maze15          # a preset name, then any HACLConfig field to override
      callback:
        - sb3_hacl.callbacks.HACLCallback:
            save_path: auto         # the trained HACL agent next to rl-zoo3's model

rl-zoo3's ``make_vec_env`` puts its ``Monitor`` below ``env_wrapper``, which is where HACL needs it
(it sees the real episodes). The callback takes its config from the envs, so the wrapper's is the
one to edit. rl-zoo3 builds its evaluation env from the same ``env_wrapper``: those wrappers
follow the learner of the callback running in the same process, so rl-zoo3's ``EvalCallback``
evaluates HC-exploit plus the executor on real task episodes (``evaluate_policy`` counts the
``Monitor``'s episodes, not options). That needs the evaluation env in this process
(``DummyVecEnv``, rl-zoo3's default).
"""

from __future__ import annotations

from typing import Any, Optional

import gymnasium as gym

from sb3_hacl.config import HACLConfig
from sb3_hacl.envs.adapter import adapter_for
from sb3_hacl.high_level import EXPLOIT
from sb3_hacl.presets import resolve_config
from sb3_hacl.wrappers import AgentPositionWrapper, GraphRecorder, HACLOptionWrapper


def zoo_config(config: Any = None, **overrides: Any) -> HACLConfig:
    """
    A config from YAML values: a preset name (or a dict of fields, or ``None`` for the defaults),
    then field overrides. A misspelt field raises an error that names it.
    """
    base = resolve_config(config)
    return base.replace(**overrides) if overrides else base


class HACLZooWrapper(HACLOptionWrapper):
    """
    The HACL wrapper stack (agent position, graph recording, options) for rl-zoo3's
    ``env_wrapper``, from plain YAML values. As the env of an ``EvalCallback`` it evaluates the
    training learner, which the run's :class:`~sb3_hacl.callbacks.HACLCallback` hands it at
    training start (``follow_training_learner``).

    :param env: the task env (rl-zoo3 has wrapped it in ``Monitor`` already)
    :param config: a preset name (e.g. ``maze15``, ``chain-paper``) or a dict of config fields
    :param position_fn: a task adapter's name (``"native"``, ``"minigrid"``, ``"montezuma"``, ...) or
        a ``"module:function"`` path; detected if omitted
    :param seed: seed of the subgoal sampling
    :param overrides: any :class:`~sb3_hacl.config.HACLConfig` field, e.g. ``delta: 2.0``
    """

    def __init__(
        self,
        env: gym.Env,
        config: Any = None,
        position_fn: Optional[str] = None,
        seed: Optional[int] = None,
        **overrides: Any,
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, config=config, position_fn=position_fn, seed=seed, **overrides)
        resolved = zoo_config(config, **overrides)
        adapter = adapter_for(env)
        if adapter is not None:
            env = adapter.wrap_task(env)  # above rl-zoo3's Monitor, as make_hacl_env does
        inner = GraphRecorder(AgentPositionWrapper(env, position_fn), clip_length=resolved.clip_length)
        super().__init__(inner, resolved, role=EXPLOIT, seed=seed)
        self.follow_training_learner = True
