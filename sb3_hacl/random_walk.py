"""Random-walk episodes: the graph seeding of Algorithm 3, line 1, and the delta tool's data."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Union

import gymnasium as gym
import numpy as np

from sb3_hacl.positions import PositionFn, resolve_position_fn
from sb3_hacl.validation import check_int


@dataclass
class RandomWalks:
    """Position trajectories of random-walk episodes.

    :param trajectories: one ``(steps + 1, dim)`` array per episode, the reset position first
    :param frames: environment steps taken (every ``env.step`` counts)
    """

    trajectories: list[np.ndarray]
    frames: int


def collect_random_walks(
    env: gym.Env,
    n_episodes: int,
    seed: Optional[int] = None,
    position_fn: Union[str, PositionFn, None] = None,
    max_steps_per_episode: Optional[int] = None,
) -> RandomWalks:
    """
    Run ``n_episodes`` episodes of uniformly random actions and record the agent's positions.

    :param env: the task env (its own step limit ends each episode)
    :param n_episodes: number of episodes (>= 1)
    :param seed: seeds the first reset and the action sampling
    :param position_fn: see :func:`sb3_hacl.positions.resolve_position_fn`
    :param max_steps_per_episode: optional extra cap, for envs without a step limit
    """
    check_int("n_episodes", n_episodes, minimum=1)
    if max_steps_per_episode is not None:
        check_int("max_steps_per_episode", max_steps_per_episode, minimum=1)
    locate = resolve_position_fn(env, position_fn)
    env.action_space.seed(seed)
    trajectories, frames = [], 0
    for episode in range(n_episodes):
        env.reset(seed=seed if episode == 0 else None)
        positions = [locate(env)]
        done, steps = False, 0
        while not done:
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            positions.append(locate(env))
            steps += 1
            done = terminated or truncated or (max_steps_per_episode is not None and steps >= max_steps_per_episode)
        frames += steps
        trajectories.append(np.asarray(positions, dtype=float))
    return RandomWalks(trajectories, frames)
