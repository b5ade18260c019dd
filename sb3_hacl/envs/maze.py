"""The grid mazes of the paper (Section 4.1.2)."""

from __future__ import annotations

from typing import Any, Optional, Union

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_hacl.envs.maze_layout import SHIPPED, MazeLayout, load_shipped_layout, parse_layout

UP, DOWN, LEFT, RIGHT = 0, 1, 2, 3
_MOVES = np.array([[-1, 0], [1, 0], [0, -1], [0, 1]])  # (d_row, d_col)

_WALL_RGB = (40, 40, 40)
_FREE_RGB = (235, 235, 235)
_START_RGB = (250, 200, 200)
_GOAL_RGB = (120, 200, 120)
_AGENT_RGB = (220, 30, 30)


class GridMazeEnv(gym.Env):
    """
    A grid maze: four actions (``UP, DOWN, LEFT, RIGHT`` = 0..3), a bump into a wall does
    nothing, reward 1 only on reaching the goal (which terminates), the observation is the
    agent's position only (the agent never sees the map).

    Positions are ``(x, y) = (column, row)`` of the agent's cell, with ``y`` growing downwards,
    as in the rendered image.

    :param layout: a shipped layout name (``"maze15"``, ``"maze20"``) or an ASCII layout string
        (``#`` wall, ``.`` free, ``S`` start, ``G`` goal; see :mod:`sb3_hacl.envs.maze_layout`)
    :param max_episode_steps: step limit after which the episode is truncated, or ``None`` for none
        (``gym.make`` passes ``None`` and puts the registered limit in a ``TimeLimit``, so that
        ``env.spec.max_episode_steps`` is the limit)
    :param observation_mode: ``"index"``: ``Discrete(height * width)``, the cell index
        ``row * width + column`` (SB3 one-hot encodes it: the paper's tabular input);
        ``"xy"``: ``Box`` float32 ``[x, y]``
    :param render_mode: ``None`` or ``"rgb_array"``
    :param cell_pixels: side of one cell in the rendered image
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        layout: str = "maze15",
        max_episode_steps: Optional[int] = 500,
        observation_mode: str = "index",
        render_mode: Optional[str] = None,
        cell_pixels: int = 8,
    ) -> None:
        if not isinstance(layout, str):
            raise TypeError(f"layout must be a shipped layout name or an ASCII string, got {type(layout).__name__}")
        if "\n" in layout:
            self.layout: MazeLayout = parse_layout(layout)
        elif layout in SHIPPED:
            self.layout = load_shipped_layout(layout)
        else:
            raise ValueError(f"layout must be one of {sorted(SHIPPED)} or a multi-line ASCII layout, got {layout!r}")
        if max_episode_steps is not None and (not isinstance(max_episode_steps, (int, np.integer)) or max_episode_steps < 1):
            raise ValueError(f"max_episode_steps must be None or an integer >= 1, got {max_episode_steps!r}")
        if observation_mode not in ("index", "xy"):
            raise ValueError(f"observation_mode must be 'index' or 'xy', got {observation_mode!r}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if not isinstance(cell_pixels, (int, np.integer)) or cell_pixels < 1:
            raise ValueError(f"cell_pixels must be an integer >= 1, got {cell_pixels!r}")
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        self.observation_mode = observation_mode
        self.render_mode = render_mode
        self.cell_pixels = int(cell_pixels)
        self.height, self.width = self.layout.shape
        if observation_mode == "index":
            self.observation_space: spaces.Space = spaces.Discrete(self.height * self.width)
        else:
            high = np.array([self.width - 1, self.height - 1], dtype=np.float32)
            self.observation_space = spaces.Box(np.zeros(2, dtype=np.float32), high, dtype=np.float32)
        self.action_space = spaces.Discrete(4)
        self._cell = np.array(self.layout.start)
        self._steps = 0

    # --- ground truth, for tests, plots and the delta tool -------------------------------------
    def shortest_path_length(self) -> int:
        """Steps on a shortest path from start to goal: the optimal episode length."""
        return self.layout.shortest_path_length()

    def agent_position(self) -> np.ndarray:
        """The agent's position ``(x, y) = (column, row)`` as floats."""
        row, col = self._cell.tolist()
        return np.array((col, row), dtype=float)

    def goal_position(self) -> np.ndarray:
        """The goal cell's position ``(x, y) = (column, row)`` as floats (HER's desired goal)."""
        row, col = self.layout.goal
        return np.array((col, row), dtype=float)

    def position_adjacency(self) -> tuple[np.ndarray, np.ndarray]:
        """
        Ground truth of the position space: every free cell's position and the index pairs of
        free cells one step apart.

        :return: ``(positions, pairs)`` with positions ``(k, 2)`` as ``(x, y)`` and pairs ``(m, 2)``
        """
        free_rc = np.argwhere(~self.layout.walls)
        index = -np.ones(self.layout.shape, dtype=np.int64)
        index[free_rc[:, 0], free_rc[:, 1]] = np.arange(len(free_rc))
        pairs = []
        for dr, dc in ((1, 0), (0, 1)):
            nr, nc = free_rc[:, 0] + dr, free_rc[:, 1] + dc
            inside = (nr < self.height) & (nc < self.width)
            ok = inside.copy()
            ok[inside] = index[nr[inside], nc[inside]] >= 0
            pairs.append(np.stack([np.arange(len(free_rc))[ok], index[nr[ok], nc[ok]]], axis=1))
        return free_rc[:, ::-1].astype(float), np.concatenate(pairs)

    def background_image(self) -> tuple[np.ndarray, tuple[float, float, float, float]]:
        """
        The maze without the agent, and the ``extent`` that places it under positions in
        matplotlib's ``imshow`` (cell centres at integer ``(x, y)``).
        """
        return self._draw(with_agent=False), (-0.5, self.width - 0.5, self.height - 0.5, -0.5)

    # --- gymnasium API -------------------------------------------------------------------------
    def _observation(self) -> Union[int, np.ndarray]:
        if self.observation_mode == "index":
            return int(self._cell[0] * self.width + self._cell[1])
        return np.array([self._cell[1], self._cell[0]], dtype=np.float32)

    def reset(
        self, *, seed: Optional[int] = None, options: Optional[dict[str, Any]] = None
    ) -> tuple[Union[int, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        self._cell = np.array(self.layout.start)
        self._steps = 0
        return self._observation(), {}

    def step(self, action: int) -> tuple[Union[int, np.ndarray], float, bool, bool, dict[str, Any]]:
        if not (isinstance(action, (int, np.integer)) and 0 <= action < 4) and not self.action_space.contains(action):
            raise ValueError(f"action must be in 0..3 (UP, DOWN, LEFT, RIGHT), got {action!r}")
        target = self._cell + _MOVES[int(action)]
        row, col = int(target[0]), int(target[1])
        if 0 <= row < self.height and 0 <= col < self.width and not self.layout.walls[row, col]:
            self._cell = target
        self._steps += 1
        terminated = bool(self._cell[0] == self.layout.goal[0] and self._cell[1] == self.layout.goal[1])
        truncated = not terminated and self.max_episode_steps is not None and self._steps >= self.max_episode_steps
        reward = 1.0 if terminated else 0.0
        return self._observation(), reward, terminated, truncated, {"is_success": terminated}

    def _draw(self, with_agent: bool) -> np.ndarray:
        grid = np.empty((self.height, self.width, 3), dtype=np.uint8)
        grid[:] = _FREE_RGB
        grid[self.layout.walls] = _WALL_RGB
        grid[self.layout.start] = _START_RGB
        grid[self.layout.goal] = _GOAL_RGB
        if with_agent:
            grid[self._cell[0], self._cell[1]] = _AGENT_RGB
        return np.repeat(np.repeat(grid, self.cell_pixels, axis=0), self.cell_pixels, axis=1)

    def render(self) -> Optional[np.ndarray]:
        if self.render_mode != "rgb_array":
            return None
        return self._draw(with_agent=True)
