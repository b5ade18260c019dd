"""The long-horizon stochastic chain of the paper (Section 4.1.1), after h-DQN's chain."""

from __future__ import annotations

from typing import Any, Optional

import gymnasium as gym
import numpy as np
from gymnasium import spaces

LEFT = 0
RIGHT = 1

#: Episode reward when the rightmost state was visited before reaching ``s0``.
HIGH_REWARD = 10.0
#: Episode reward when ``s0`` is reached without visiting the rightmost state.
LOW_REWARD = 0.01


class StochasticChainEnv(gym.Env):
    """
    States ``s0 .. s_{N-1}``; the agent starts in ``s1`` and the episode terminates in ``s0``.

    ``LEFT`` (0) moves one state left deterministically. ``RIGHT`` (1) moves right or left with
    probability 1/2 each; in the rightmost state a right move is blocked, so the agent stays.
    On termination the reward is 10 if ``s_{N-1}`` was visited during the episode, else 0.01;
    every other step gives 0, and an episode cut by the step limit gets nothing.

    The observation is the state index only (``Discrete(N)``), as in the paper and h-DQN: the
    reward depends on the history, so a reactive policy over this observation can never be
    optimal. The hierarchy's memory (HC-exploit conditions on the previous subgoal) is what
    makes the optimal policy representable.

    :param n_states: number of states N (the paper uses 17); at least 3
    :param max_episode_steps: step limit after which the episode is truncated, or ``None`` for none
        (``gym.make`` passes ``None`` and puts the registered limit in a ``TimeLimit``, so that
        ``env.spec.max_episode_steps`` is the limit)
    :param render_mode: ``None`` or ``"rgb_array"``
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        n_states: int = 17,
        max_episode_steps: Optional[int] = 500,
        render_mode: Optional[str] = None,
    ) -> None:
        if not isinstance(n_states, (int, np.integer)) or n_states < 3:
            raise ValueError(f"n_states must be an integer >= 3, got {n_states!r}")
        if max_episode_steps is not None and (not isinstance(max_episode_steps, (int, np.integer)) or max_episode_steps < 1):
            raise ValueError(f"max_episode_steps must be None or an integer >= 1, got {max_episode_steps!r}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.n_states = int(n_states)
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        self.render_mode = render_mode
        self.observation_space = spaces.Discrete(self.n_states)
        self.action_space = spaces.Discrete(2)
        self._state = 1
        self._visited_end = False
        self._steps = 0

    @property
    def state(self) -> int:
        """The current state index."""
        return self._state

    @property
    def visited_end(self) -> bool:
        """Whether the rightmost state has been visited in the current episode."""
        return self._visited_end

    def agent_position(self) -> np.ndarray:
        """The agent's position for the state graph: the state index as a 1-d point."""
        return np.array([float(self._state)])

    def position_adjacency(self) -> tuple[np.ndarray, np.ndarray]:
        """
        Ground truth of the position space: every position and the pairs one step apart.

        :return: ``(positions, pairs)``: positions of shape ``(N, 1)`` and index pairs ``(N-1, 2)``
        """
        positions = np.arange(self.n_states, dtype=float)[:, None]
        pairs = np.stack([np.arange(self.n_states - 1), np.arange(1, self.n_states)], axis=1)
        return positions, pairs

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict[str, Any]] = None) -> tuple[int, dict[str, Any]]:
        super().reset(seed=seed)
        self._state = 1
        self._visited_end = False
        self._steps = 0
        return self._state, {"visited_end": False}

    def step(self, action: int) -> tuple[int, float, bool, bool, dict[str, Any]]:
        if not (isinstance(action, (int, np.integer)) and 0 <= action < 2) and not self.action_space.contains(action):
            raise ValueError(f"action must be 0 (LEFT) or 1 (RIGHT), got {action!r}")
        if action == RIGHT and self.np_random.random() < 0.5:
            self._state = min(self._state + 1, self.n_states - 1)
        else:
            self._state -= 1
        self._steps += 1
        if self._state == self.n_states - 1:
            self._visited_end = True
        terminated = self._state == 0
        reward = 0.0
        if terminated:
            reward = HIGH_REWARD if self._visited_end else LOW_REWARD
        truncated = not terminated and self.max_episode_steps is not None and self._steps >= self.max_episode_steps
        info = {"visited_end": self._visited_end, "is_success": terminated and self._visited_end}
        return self._state, reward, terminated, truncated, info

    def render(self) -> Optional[np.ndarray]:
        if self.render_mode != "rgb_array":
            return None
        cell = 16
        image = np.full((cell, cell * self.n_states, 3), 230, dtype=np.uint8)
        image[:, :cell] = (60, 60, 200)  # terminal state s0
        image[:, (self.n_states - 1) * cell :] = (60, 180, 60)  # rightmost state
        for boundary in range(1, self.n_states):
            image[:, boundary * cell] = 120
        lo = self._state * cell + 3
        image[3 : cell - 3, lo : lo + cell - 6] = (220, 40, 40)
        return image
