"""
The ``pointmaze`` task adapter: Gymnasium-Robotics' ``PointMaze`` (a ball pushed by a force in
``[-1, 1]^2``, continuous actions), located by the ball's ``(x, y)``.

Gymnasium-Robotics' PointMaze defaults to ``continuing_task=True``: reaching the goal does not end
the episode, and a new goal is drawn. HACL needs the sparse task whose episode ends at the goal,
so the ids registered here pass ``continuing_task=False``. The stock ids work too, with that
keyword (``gym.make("PointMaze_Medium-v3", continuing_task=False)``). The start and the goal are
fixed by the map (one ``"r"`` cell and one ``"g"`` cell), as the reset options ``reset_cell`` and
``goal_cell`` would fix them. Gymnasium-Robotics still adds up to a quarter cell of noise to both.

- ``HACL/PointMaze15-v0``, ``HACL/PointMaze20-v0``: our Maze15 and Maze20 as PointMaze maps (one
  cell = one unit), step limits 3000 and 4000 (about 40 steps per cell of the shortest path; the
  stock Medium maze's 600 steps are about 40 per cell of its own).
- ``HACL/PointMazeMedium-v0``: the stock ``PointMaze_Medium`` map with its start fixed at the
  top-left free cell (row 1, column 1) and its goal at the far corner (row 6, column 6), 10 cells
  apart; the stock step limit, 600.

The exact check of the grid tasks does not apply to a continuous one. Instead, the check
(:func:`pointmaze_success`) is the greedy success rate over a few episodes, with the path the ball
travelled against the shortest path in cells times the cell size.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Any, Optional

import gymnasium as gym
import numpy as np

from sb3_hacl.envs.adapter import StepFnFactory, TaskAdapter, register_adapter
from sb3_hacl.envs.maze_layout import load_shipped_layout

#: id -> (shipped layout, step limit)
POINTMAZE_TASKS: dict[str, tuple[str, int]] = {
    "HACL/PointMaze15-v0": ("maze15", 3000),
    "HACL/PointMaze20-v0": ("maze20", 4000),
    "HACL/PointMazeMedium-v0": ("medium", 600),
}
#: the stock maps a task may name, with the start and goal cells (row, column) fixed on them
STOCK_MAPS = {"medium": ("MEDIUM_MAZE", (1, 1), (6, 6))}
#: greedy episodes of one success check
CHECK_EPISODES = 5


def maze_map_from_layout(name: str) -> list[list[Any]]:
    """
    A shipped layout (or a stock map of :data:`STOCK_MAPS`) as a PointMaze ``maze_map``: 1 wall,
    0 free, ``"r"`` the start, ``"g"`` the goal.
    """
    if name in STOCK_MAPS:
        from gymnasium_robotics.envs.maze import maps

        attribute, start, goal = STOCK_MAPS[name]
        stock: list[list[Any]] = [list(row) for row in getattr(maps, attribute)]
        for (row, column), mark in ((start, "r"), (goal, "g")):
            if stock[row][column] != 0:
                raise ValueError(f"the {mark!r} cell {(row, column)} is not a free cell of {attribute}")
            stock[row][column] = mark
        return stock
    layout = load_shipped_layout(name)
    rows: list[list[Any]] = [[1 if wall else 0 for wall in row] for row in layout.walls]
    rows[layout.start[0]][layout.start[1]] = "r"
    rows[layout.goal[0]][layout.goal[1]] = "g"
    return rows


def make_pointmaze_task(layout: str, **kwargs: Any) -> gym.Env:
    """
    The env of an id of :data:`POINTMAZE_TASKS`: PointMaze on the layout's map, ending at the goal.

    :param layout: a shipped layout (``"maze15"``, ``"maze20"``) or a stock map (``"medium"``)
    :param kwargs: more keyword arguments of Gymnasium-Robotics' ``PointMazeEnv``
    """
    try:
        import gymnasium_robotics
    except ImportError:
        raise ImportError("the PointMaze tasks need Gymnasium-Robotics: pip install 'sb3-hacl[robotics]'") from None
    gym.register_envs(gymnasium_robotics)
    kwargs = {"continuing_task": False, "reward_type": "sparse", **kwargs}
    return gym.make("PointMaze_UMaze-v3", maze_map=maze_map_from_layout(layout), **kwargs).unwrapped


def register_pointmaze_tasks() -> None:
    """Register :data:`POINTMAZE_TASKS` (idempotent; Gymnasium-Robotics loads on ``make``)."""
    from gymnasium.envs.registration import register, registry

    for env_id, (layout, limit) in POINTMAZE_TASKS.items():
        if env_id not in registry:
            register(
                id=env_id,
                entry_point="sb3_hacl.envs.pointmaze:make_pointmaze_task",
                kwargs={"layout": layout},
                max_episode_steps=limit,
            )


def _register_robotics_ids() -> None:
    """Gymnasium-Robotics' own maze ids (``PointMaze_Large-v3``), where it is installed."""
    try:
        import gymnasium_robotics
    except ImportError:
        return  # gymnasium then says the id does not exist
    gym.register_envs(gymnasium_robotics)


def _is_pointmaze(env: gym.Env) -> bool:
    unwrapped = env.unwrapped
    return type(unwrapped).__name__ == "PointMazeEnv" and hasattr(unwrapped, "maze")


def pointmaze_position(env: gym.Env) -> np.ndarray:
    """The ball's ``(x, y)`` (MuJoCo's ``qpos``; the maze's centre is the origin, y up)."""
    return np.array(env.unwrapped.data.qpos[:2], dtype=float)  # type: ignore[attr-defined]


def _cells(maze: Any) -> np.ndarray:
    return np.array([[cell == 1 for cell in row] for row in maze.maze_map], dtype=bool)


def _cell_of(maze: Any, point: np.ndarray) -> tuple[int, int]:
    row, column = (int(v) for v in maze.cell_xy_to_rowcol(np.asarray(point)))
    return row, column


def cell_distances(maze: Any, goal: np.ndarray) -> dict[tuple[int, int], int]:
    """Steps from every free cell connected to the cell of ``goal`` (an ``(x, y)`` point) to it."""
    walls = _cells(maze)
    source = _cell_of(maze, goal)
    distance, queue = {source: 0}, deque([source])
    while queue:
        cell = queue.popleft()
        for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):
            step = (cell[0] + dr, cell[1] + dc)
            inside = 0 <= step[0] < walls.shape[0] and 0 <= step[1] < walls.shape[1]
            if inside and not walls[step] and step not in distance:
                distance[step] = distance[cell] + 1
                queue.append(step)
    return distance


def shortest_path_cells(maze: Any, start: np.ndarray, goal: np.ndarray) -> Optional[int]:
    """Steps between the cells of two ``(x, y)`` points on the maze's grid (``None``: not connected)."""
    return cell_distances(maze, goal).get(_cell_of(maze, start))


@dataclass(frozen=True)
class SuccessResult:
    """
    A continuous task's check: the greedy policy's success over a few episodes.

    :param optimal: every episode reached the goal (what the solve rule reads; there is no exact
        optimum on a continuous task)
    :param n_situations: episodes played
    :param success_rate: episodes that reached the goal, as a fraction
    :param path_length: mean distance the ball travelled in the successful episodes (``None``: none)
    :param shortest_path: mean shortest path in cells times the cell size, start cell to goal cell
    :param closest_cells: the fewest cells between the ball and the goal at any step of any
        episode (0: it reached the goal's cell), how far an unsolved policy got
    """

    optimal: bool
    n_situations: int
    success_rate: float
    path_length: Optional[float]
    shortest_path: Optional[float]
    closest_cells: Optional[int] = None

    @property
    def length(self) -> Optional[float]:
        """The check's length, as :class:`~sb3_hacl.envs.OptimalityResult`'s: the mean path (``None``: no success)."""
        return self.path_length

    def __bool__(self) -> bool:
        return self.optimal


def pointmaze_success(step_fn: Any, env: gym.Env, episodes: int = CHECK_EPISODES, seed: int = 0) -> SuccessResult:
    """
    Play ``episodes`` greedy episodes (resets seeded ``seed, seed + 1, ...``) and measure success
    and path length against the shortest path.

    :param step_fn: ``step_fn(observation, policy_state) -> (action, next_policy_state)``
    :param env: a PointMaze task env (with its step limit)
    :param episodes: episodes to play
    :param seed: seed of the first reset
    """
    unwrapped: Any = env.unwrapped
    successes, lengths, shortest, closest = 0, [], [], None
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        start = pointmaze_position(env)
        to_goal = cell_distances(unwrapped.maze, np.asarray(unwrapped.goal))
        cells = to_goal.get(_cell_of(unwrapped.maze, start))
        if cells is not None:
            shortest.append(cells * float(unwrapped.maze.maze_size_scaling))
        state, travelled, previous, done, reached = None, 0.0, start, False, False
        while not done:
            action, state = step_fn(obs, state)
            obs, _, terminated, truncated, info = env.step(action)
            here = pointmaze_position(env)
            travelled += float(np.linalg.norm(here - previous))
            previous = here
            left = to_goal.get(_cell_of(unwrapped.maze, here))
            if left is not None and (closest is None or left < closest):
                closest = left
            reached = bool(info.get("success", terminated))
            done = terminated or truncated
        if reached:
            successes += 1
            lengths.append(travelled)
    return SuccessResult(
        optimal=successes == episodes,
        n_situations=episodes,
        success_rate=successes / episodes,
        path_length=float(np.mean(lengths)) if lengths else None,
        shortest_path=float(np.mean(shortest)) if shortest else None,
        closest_cells=closest,
    )


def pointmaze_check(step_fn: StepFnFactory, env: gym.Env) -> SuccessResult:
    """The adapter's check: :func:`pointmaze_success` with the policy's own input."""

    def to_observation(obs: Any) -> dict[str, Any]:
        return {"observation": obs, "agent_position": pointmaze_position(env)}

    return pointmaze_success(step_fn(to_observation), env)


def pointmaze_background(env: gym.Env) -> tuple[np.ndarray, tuple[float, float, float, float]]:
    """The maze's walls as a picture, with its extent in the ball's ``(x, y)`` coordinates."""
    maze: Any = env.unwrapped.maze  # type: ignore[attr-defined]
    walls = _cells(maze)
    image = np.where(walls[..., None], np.array([0.15, 0.15, 0.15]), np.array([0.92, 0.92, 0.92]))
    half_x, half_y = maze.x_map_center, maze.y_map_center
    return image, (-half_x, half_x, -half_y, half_y)


POINTMAZE = register_adapter(
    TaskAdapter(
        "pointmaze",
        detects=_is_pointmaze,
        position=pointmaze_position,
        background=pointmaze_background,
        optimality=pointmaze_check,
        id_prefixes=("PointMaze_", "AntMaze_"),
        register_ids=_register_robotics_ids,
    )
)
register_pointmaze_tasks()

__all__ = [
    "CHECK_EPISODES",
    "POINTMAZE",
    "POINTMAZE_TASKS",
    "SuccessResult",
    "cell_distances",
    "make_pointmaze_task",
    "maze_map_from_layout",
    "pointmaze_background",
    "pointmaze_position",
    "pointmaze_success",
    "register_pointmaze_tasks",
    "shortest_path_cells",
]
