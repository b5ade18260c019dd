"""
A user's own env, not one of sb3-hacl's: a robot in a warehouse must reach the packing station
across aisles of shelves. The reward is sparse (1 on arrival, 0 otherwise).

sb3-hacl needs one thing from it, where the robot is. This file says so by registering a task
adapter (``register_adapter``); everything else (the state graph, the CLI, ``sb3-hacl delta``,
saved agents) then finds the robot on its own. The env knows nothing of sb3-hacl.
"""

from __future__ import annotations

from typing import Any, Optional

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_hacl.envs.adapter import TaskAdapter, register_adapter

#: ``#`` a shelf, ``D`` the dock (start), ``P`` the packing station (goal); aisles open at
#: alternating ends, so the way to the station zigzags
LAYOUT = """\
################
#D.............#
#############..#
#..............#
#..#############
#..............#
#############..#
#..............#
#..#############
#..............#
#############..#
#.............P#
################
"""
MOVES = np.array([(0, -1), (1, 0), (0, 1), (-1, 0)])  # up, right, down, left as (dx, dy)


class WarehouseEnv(gym.Env):
    """
    :param layout: the floor plan (see :data:`LAYOUT`)

    Observation: the robot's cell (x, y) scaled to [0, 1], and the 3x3 cells around it (1 = shelf).
    Actions: up, right, down, left. Reward 1 on reaching the station, which ends the episode.
    """

    metadata = {"render_modes": []}

    def __init__(self, layout: str = LAYOUT) -> None:
        rows = layout.strip("\n").splitlines()
        self.walls = np.array([[cell == "#" for cell in row] for row in rows])
        self.height, self.width = self.walls.shape
        (dock,) = [(x, y) for y, row in enumerate(rows) for x, cell in enumerate(row) if cell == "D"]
        (station,) = [(x, y) for y, row in enumerate(rows) for x, cell in enumerate(row) if cell == "P"]
        self.dock, self.station = np.array(dock), np.array(station)
        self.robot = self.dock.copy()
        self.observation_space = spaces.Box(0.0, 1.0, (11,), np.float32)
        self.action_space = spaces.Discrete(4)

    def shortest_path_length(self) -> int:
        """Steps from the dock to the station on the shortest way (a breadth-first search)."""
        distance, queue = {tuple(self.dock): 0}, [tuple(self.dock)]
        for cell in queue:
            for dx, dy in MOVES:
                step = (cell[0] + dx, cell[1] + dy)
                if not self.walls[step[1], step[0]] and step not in distance:
                    distance[step] = distance[cell] + 1
                    queue.append(step)
        return distance[tuple(self.station)]

    def _observation(self) -> np.ndarray:
        x, y = self.robot
        around = self.walls[y - 1 : y + 2, x - 1 : x + 2].astype(np.float32).reshape(-1)
        scale = np.array([self.width - 1, self.height - 1], dtype=np.float32)
        return np.concatenate([self.robot / scale, around]).astype(np.float32)

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict[str, Any]] = None):
        super().reset(seed=seed)
        self.robot = self.dock.copy()
        return self._observation(), {}

    def step(self, action: int):
        target = self.robot + MOVES[int(action)]
        if not self.walls[target[1], target[0]]:
            self.robot = target
        arrived = bool((self.robot == self.station).all())
        return self._observation(), float(arrived), arrived, False, {"is_success": arrived}


def robot_position(env: gym.Env) -> np.ndarray:
    """Where the robot is: the one thing sb3-hacl needs to know about this env."""
    return env.unwrapped.robot.astype(float)  # type: ignore[attr-defined]


# The whole integration: a family that detects this env and says where its robot is.
register_adapter(
    TaskAdapter("warehouse", detects=lambda env: isinstance(env.unwrapped, WarehouseEnv), position=robot_position),
    override=True,
)
# A gymnasium id, so that the CLI can name it as ``warehouse:Warehouse-v0`` (gymnasium imports
# the module before the id); the step limit is gymnasium's TimeLimit.
if "Warehouse-v0" not in gym.registry:
    gym.register("Warehouse-v0", entry_point=WarehouseEnv, max_episode_steps=400)
