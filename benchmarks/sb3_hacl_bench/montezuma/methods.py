"""The Montezuma benchmark's methods: the env, the methods' names, labels and settings, and the plain-PPO envs."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Optional

import gymnasium as gym
import numpy as np
from stable_baselines3.common.atari_wrappers import ClipRewardEnv
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_hacl.envs import make_task_env
from sb3_hacl.envs.montezuma import (
    START_ROOM,
    LifeLossEndsEpisode,
    MontezumaKeyPoints,
    executor_view,
    montezuma_position_with_key,
)
from sb3_hacl.presets import get_preset
from sb3_hacl.wrappers.position import AgentPositionWrapper
from sb3_hacl_bench.methods import baseline_params

ENV_ID = "ALE/MontezumaRevenge-v5"


#: ``random``: uniform random actions on the same env, the reference for what play finds by chance
METHODS = ("hacl", "ppo", "ppo-count", "ppo-rnd", "random")


RUN_FORMAT = "sb3-hacl/montezuma-run"


LABELS = {
    "hacl": "HACL+PPO",
    "ppo": "PPO",
    "ppo-count": "PPO + count bonus (HACL's cells)",
    "ppo-rnd": "PPO + RND",
    "random": "random play",
}


#: the methods' settings (``--param name=value`` overrides them; the sweep does): HACL's
#: key-aware macro-states (:func:`~sb3_hacl.envs.montezuma.montezuma_macro_position_with_key`),
#: ``beta`` of the bonus on clipped rewards, the cell side (the ``montezuma`` preset's delta), and
#: RND's coefficients and warm-up (vector steps; their frames count)
MONTEZUMA_SETTINGS: dict[str, dict[str, Any]] = {
    # HACL: macro-states that hold the key bit (issue 17's first candidate fix), the two
    # settings that pace its curriculum, HC-explore's workers and the decision budget D, and the
    # explorers' count bonus (``explore_bonus``, 0: off, over cells of ``explore_bonus_cell``
    # in HACL's positions) (the ``montezuma`` preset's values; other values replace them in it)
    "hacl": {
        "key_macro_states": False,
        **{name: getattr(get_preset("montezuma"), name) for name in ("n_explore", "decision_budget", "explore_bonus")},
        "explore_bonus_cell": get_preset("montezuma").delta,
    },
    "ppo-count": {"beta": 0.01, "cell_size": get_preset("montezuma").delta},
    "ppo-rnd": {"int_coef": 1.0, "ext_coef": 2.0, "warmup_steps": 128},
}


#: HACL's position function with ``--param key_macro_states=true`` (a name: checkpoints resume with it)
KEYED_POSITION = "sb3_hacl.envs.montezuma:montezuma_macro_position_with_key"


def method_params(method: str, params: Optional[dict[str, Any]] = None) -> dict[str, Any]:
    """A method's settings: :data:`MONTEZUMA_SETTINGS` with ``params`` over them (unknown names refused)."""
    return baseline_params(method, dict(params or {}), MONTEZUMA_SETTINGS)


def game_env() -> gym.Env:
    return LifeLossEndsEpisode(MontezumaKeyPoints(Monitor(make_task_env(ENV_ID))))


class PlainExecutorView(gym.ObservationWrapper):
    """HACL's executor image (Appendix B.3: score cropped, grey, 80x80) with no subgoal painted."""

    def __init__(self, env: gym.Env, size: int = 80) -> None:
        super().__init__(env)
        self.size = size
        self.observation_space = gym.spaces.Box(0, 255, (size, size, 1), np.uint8)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        return executor_view(observation, None, START_ROOM, self.size)


def make_ppo_env(seed: int, n_envs: int, position: bool = False) -> DummyVecEnv:
    """
    Plain PPO's env: the image HACL's executor sees, less the subgoal, and the same life-loss
    episodes, so the two differ by HACL alone. Rewards are clipped, as in SB3's Atari setup.

    :param position: report ``info["agent_position"]`` (HACL's cells with the key) for a count bonus
    """

    def make(rank: int) -> Callable[[], gym.Env]:
        def thunk() -> gym.Env:
            env: gym.Env = ClipRewardEnv(PlainExecutorView(game_env()))
            if position:
                env = AgentPositionWrapper(env, montezuma_position_with_key)
            env.reset(seed=seed + rank)
            env.action_space.seed(seed + rank)
            return env

        return thunk

    venv = DummyVecEnv([make(i) for i in range(n_envs)])
    venv.seed(seed)
    return venv
