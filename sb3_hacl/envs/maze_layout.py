"""
Maze layouts: parsing ASCII layouts and generating the shipped ones.

The paper does not publish its mazes. We generated one layout per size, once, from a fixed seed,
and ship it as text in ``sb3_hacl/envs/layouts/``; nothing is generated at import time. The
generator is kept here so that anyone can check the shipped files (a test regenerates them):
``python -m sb3_hacl.envs.maze_layout`` prints both.

ASCII format: ``#`` wall, ``.`` free, ``S`` start (free), ``G`` goal (free); every row equally
long, exactly one ``S`` and one ``G``. Lines starting with ``;`` are comments.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from importlib import resources

import numpy as np

WALL, FREE, START, GOAL = "#", ".", "S", "G"

#: (size, seed, min path, max path) of the shipped layouts; the seed is the first one, counting
#: from 0, whose generated maze has a start-goal shortest path within the bounds.
SHIPPED = {"maze15": (15, 70, 90), "maze20": (20, 85, 100), "maze30": (30, 200, 300), "maze40": (40, 350, 500)}


@dataclass(frozen=True)
class MazeLayout:
    """A parsed maze.

    :param walls: boolean array ``(height, width)``, True where there is a wall
    :param start: start cell ``(row, col)``
    :param goal: goal cell ``(row, col)``
    """

    walls: np.ndarray
    start: tuple[int, int]
    goal: tuple[int, int]

    @property
    def shape(self) -> tuple[int, int]:
        return self.walls.shape  # type: ignore[return-value]

    def to_ascii(self) -> str:
        rows = []
        for r in range(self.walls.shape[0]):
            row = []
            for c in range(self.walls.shape[1]):
                if (r, c) == self.start:
                    row.append(START)
                elif (r, c) == self.goal:
                    row.append(GOAL)
                else:
                    row.append(WALL if self.walls[r, c] else FREE)
            rows.append("".join(row))
        return "\n".join(rows) + "\n"

    def distances_from(self, cell: tuple[int, int]) -> np.ndarray:
        """Shortest-path step counts from ``cell`` to every cell (-1 where unreachable)."""
        height, width = self.walls.shape
        dist = np.full((height, width), -1, dtype=np.int64)
        dist[cell] = 0
        queue = deque([cell])
        while queue:
            r, c = queue.popleft()
            for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):
                nr, nc = r + dr, c + dc
                if 0 <= nr < height and 0 <= nc < width and not self.walls[nr, nc] and dist[nr, nc] < 0:
                    dist[nr, nc] = dist[r, c] + 1
                    queue.append((nr, nc))
        return dist

    def shortest_path_length(self) -> int:
        """Steps on a shortest path from start to goal."""
        return int(self.distances_from(self.start)[self.goal])


def parse_layout(text: str) -> MazeLayout:
    """
    Parse an ASCII layout (see the module docstring for the format).

    :param text: the layout
    :raises ValueError: on ragged rows, unknown characters, a missing or repeated ``S``/``G``,
        or a goal that cannot be reached from the start
    """
    lines = [line.rstrip("\r") for line in text.splitlines()]
    lines = [line for line in lines if line.strip() and not line.startswith(";")]
    if not lines:
        raise ValueError("layout is empty")
    width = len(lines[0])
    if any(len(line) != width for line in lines):
        raise ValueError(f"layout rows must all have the same length; lengths are {sorted({len(x) for x in lines})}")
    allowed = {WALL, FREE, START, GOAL}
    walls = np.zeros((len(lines), width), dtype=bool)
    starts, goals = [], []
    for r, line in enumerate(lines):
        for c, char in enumerate(line):
            if char not in allowed:
                raise ValueError(f"layout has unknown character {char!r} at row {r}, column {c}; allowed: # . S G")
            walls[r, c] = char == WALL
            if char == START:
                starts.append((r, c))
            elif char == GOAL:
                goals.append((r, c))
    if len(starts) != 1 or len(goals) != 1:
        raise ValueError(f"layout needs exactly one S and one G, found {len(starts)} S and {len(goals)} G")
    layout = MazeLayout(walls, starts[0], goals[0])
    if layout.shortest_path_length() < 0:
        raise ValueError("layout's goal G cannot be reached from its start S")
    return layout


def load_shipped_layout(name: str) -> MazeLayout:
    """Load a shipped layout by name (``"maze15"`` or ``"maze20"``)."""
    if name not in SHIPPED:
        raise ValueError(f"unknown shipped layout {name!r}; available: {sorted(SHIPPED)}")
    text = resources.files("sb3_hacl.envs").joinpath("layouts", f"{name}.txt").read_text()
    return parse_layout(text)


def generate_maze(size: int, seed: int) -> MazeLayout:
    """
    Carve a corridor maze (one-cell corridors, walls between them) in a ``size x size`` grid with
    an outer wall, by a randomised depth-first search over cells; the start is the free cell
    nearest the top-left corner, the goal the free cell farthest from it by shortest path.

    :param size: grid side including the outer wall (>= 5)
    :param seed: random seed
    """
    if size < 5:
        raise ValueError(f"size must be >= 5, got {size}")
    rng = np.random.default_rng(seed)
    walls = np.ones((size, size), dtype=bool)

    def carvable(cell: tuple[int, int], direction: tuple[int, int]) -> bool:
        r, c = cell
        if not (1 <= r < size - 1 and 1 <= c < size - 1) or not walls[r, c]:
            return False
        dr, dc = direction
        pr, pc = dc, dr  # perpendicular
        # Keep corridors one cell wide: the cell ahead and the cells beside it and beside the
        # candidate must still be walls.
        for rr, cc in (
            (r + dr, c + dc),
            (r + pr, c + pc),
            (r - pr, c - pc),
            (r + dr + pr, c + dc + pc),
            (r + dr - pr, c + dc - pc),
        ):
            if 0 <= rr < size and 0 <= cc < size and not walls[rr, cc]:
                return False
        return True

    origin = (1, 1)
    walls[origin] = False
    stack = [origin]
    directions = [(-1, 0), (1, 0), (0, -1), (0, 1)]
    while stack:
        r, c = stack[-1]
        options = [(dr, dc) for dr, dc in directions if carvable((r + dr, c + dc), (dr, dc))]
        if not options:
            stack.pop()
            continue
        dr, dc = options[rng.integers(len(options))]
        walls[r + dr, c + dc] = False
        stack.append((r + dr, c + dc))
    free = np.argwhere(~walls)
    start = tuple(int(v) for v in free[np.argmin(free.sum(axis=1))])
    dist = MazeLayout(walls, start, start).distances_from(start)  # type: ignore[arg-type]
    goal = tuple(int(v) for v in np.unravel_index(np.argmax(dist), dist.shape))
    return MazeLayout(walls, start, goal)  # type: ignore[arg-type]


def generate_rooms(rooms: int, room_size: int, seed: int) -> MazeLayout:
    """
    A rooms-and-doors maze: ``rooms x rooms`` square rooms of ``room_size`` free cells a side,
    walls one cell thick between them, and one door (a free cell in the wall) per edge of a
    spanning tree of the rooms drawn by a randomised depth-first search, at a random place along
    the wall. The start is the top-left room's top-left cell, the goal the free cell farthest
    from it by shortest path.

    :param rooms: rooms per side (>= 2)
    :param room_size: free cells per room side (>= 2)
    :param seed: random seed
    """
    if rooms < 2 or room_size < 2:
        raise ValueError(f"rooms and room_size must be >= 2, got {rooms} and {room_size}")
    rng = np.random.default_rng(seed)
    size = rooms * (room_size + 1) + 1
    walls = np.ones((size, size), dtype=bool)
    for i in range(rooms):
        for j in range(rooms):
            top, left = 1 + i * (room_size + 1), 1 + j * (room_size + 1)
            walls[top : top + room_size, left : left + room_size] = False
    seen = {(0, 0)}
    stack = [(0, 0)]
    while stack:
        i, j = stack[-1]
        around = [(i + di, j + dj) for di, dj in ((-1, 0), (1, 0), (0, -1), (0, 1))]
        around = [(a, b) for a, b in around if 0 <= a < rooms and 0 <= b < rooms and (a, b) not in seen]
        if not around:
            stack.pop()
            continue
        a, b = around[rng.integers(len(around))]
        offset = int(rng.integers(room_size))
        if a != i:  # a door in the horizontal wall between rows of rooms
            row = (max(a, i)) * (room_size + 1)
            walls[row, 1 + j * (room_size + 1) + offset] = False
        else:
            column = (max(b, j)) * (room_size + 1)
            walls[1 + i * (room_size + 1) + offset, column] = False
        seen.add((a, b))
        stack.append((a, b))
    start = (1, 1)
    dist = MazeLayout(walls, start, start).distances_from(start)
    goal = tuple(int(v) for v in np.unravel_index(np.argmax(dist), dist.shape))
    return MazeLayout(walls, start, goal)  # type: ignore[arg-type]


def generate_spiral(size: int) -> MazeLayout:
    """
    One corridor winding inwards: from the top-left cell clockwise around the grid, one wall cell
    between its turns, to the goal at its inner end. No branch: the only way is the whole path.

    :param size: grid side including the outer wall (>= 5)
    """
    return _single_corridor(size, size, _spiral_cells(size))


def generate_zigzag(size: int) -> MazeLayout:
    """
    One corridor in rows (a serpentine): the odd rows are corridors, joined alternately at the
    right and the left end; the start is the top-left cell, the goal the end of the last row.

    :param size: grid side including the outer wall (>= 5; an even side leaves one row of wall
        above the outer wall)
    """
    if size < 5:
        raise ValueError(f"size must be >= 5, got {size}")
    cells: list[tuple[int, int]] = []
    rows = list(range(1, size - 1, 2))
    for index, row in enumerate(rows):
        columns = range(1, size - 1) if index % 2 == 0 else range(size - 2, 0, -1)
        cells.extend((row, column) for column in columns)
        if index + 1 < len(rows):  # the joint down to the next row, at this row's end
            cells.append((row + 1, size - 2 if index % 2 == 0 else 1))
    return _single_corridor(size, size, cells)


def _spiral_cells(size: int) -> list[tuple[int, int]]:
    if size < 5:
        raise ValueError(f"size must be >= 5, got {size}")
    carved = np.zeros((size, size), dtype=bool)

    def open_ahead(cell: tuple[int, int], direction: tuple[int, int]) -> bool:
        r, c = cell[0] + direction[0], cell[1] + direction[1]
        if not (1 <= r < size - 1 and 1 <= c < size - 1) or carved[r, c]:
            return False
        # a wall cell between the new cell and every part of the corridor but the cell it comes from
        around = ((r + dr, c + dc) for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)))
        return not any(carved[other] for other in around if other != cell)

    directions = [(0, 1), (1, 0), (0, -1), (-1, 0)]  # clockwise from "right"
    cell, heading = (1, 1), 0
    carved[cell] = True
    cells = [cell]
    while True:
        if not open_ahead(cell, directions[heading]):
            heading = (heading + 1) % 4
            if not open_ahead(cell, directions[heading]):
                return cells
        cell = (cell[0] + directions[heading][0], cell[1] + directions[heading][1])
        carved[cell] = True
        cells.append(cell)


def _single_corridor(height: int, width: int, cells: list[tuple[int, int]]) -> MazeLayout:
    walls = np.ones((height, width), dtype=bool)
    for cell in cells:
        walls[cell] = False
    return MazeLayout(walls, cells[0], cells[-1])


def find_shipped_seed(name: str, max_seed: int = 10_000) -> tuple[int, MazeLayout]:
    """The first seed whose generated maze satisfies the path bounds of ``SHIPPED[name]``."""
    size, low, high = SHIPPED[name]
    for seed in range(max_seed):
        layout = generate_maze(size, seed)
        if low <= layout.shortest_path_length() <= high:
            return seed, layout
    raise RuntimeError(f"no seed below {max_seed} gives a {name} with a path in [{low}, {high}]")


if __name__ == "__main__":
    for maze_name in SHIPPED:
        found_seed, found = find_shipped_seed(maze_name)
        print(f"; {maze_name}: seed {found_seed}, shortest path {found.shortest_path_length()} steps")
        print(found.to_ascii())
