"""
MiniGrid's egocentric observation, computed without building grids.

MiniGrid's ``gen_obs`` slices the grid into a new ``Grid``, rotates it ``agent_dir + 1`` times
(a new ``Grid`` each time), masks it and encodes it. On this project's tasks that is half of every
env step of a training run. :func:`install_fast_view` gives one env instance a ``gen_obs`` that
reads the same cells straight from ``grid.grid`` through index tables fixed per direction, and
returns the same dict, bit for bit (``tests/test_minigrid.py`` compares the two on four tasks
along random episodes). It installs only where the env's class keeps MiniGrid's own ``gen_obs``,
``gen_obs_grid`` and ``get_view_exts``, with occlusion on (``see_through_walls=False``).
"""

from __future__ import annotations

from functools import cache
from typing import Any

import numpy as np

#: MiniGrid's encoding of a cell out of the grid (a grey wall) and of an empty one
_WALL = (2, 5, 0)
_EMPTY = (1, 0, 0)
_UNSEEN = (0, 0, 0)


@cache
def view_offsets(size: int) -> tuple[tuple[tuple[tuple[int, int], ...], ...], ...]:
    """
    Per direction ``d``, the offset from the view's top-left corner (``get_view_exts``) of the
    grid cell that lands on view cell ``(a, b)``: MiniGrid's slice, turned left ``d + 1`` times.

    :param size: the view's side (``agent_view_size``)
    :return: ``offsets[d][a][b] = (dx, dy)``
    """
    xs, ys = np.meshgrid(np.arange(size), np.arange(size), indexing="ij")
    tables = []
    for direction in range(4):
        dx, dy = xs, ys
        for _ in range(direction + 1):  # Grid.rotate_left: new[a, b] = old[size - 1 - b, a]
            dx, dy = dx[::-1, :].T, dy[::-1, :].T
        tables.append(tuple(tuple((int(dx[a, b]), int(dy[a, b])) for b in range(size)) for a in range(size)))
    return tuple(tables)


def _visible(cells: list[list[Any]], size: int) -> list[list[bool]]:
    """``Grid.process_vis`` on the view's cells (``cells[a][b]``), the agent at ``(size // 2, size - 1)``."""
    mask = [[False] * size for _ in range(size)]
    mask[size // 2][size - 1] = True
    for j in reversed(range(size)):
        for i in range(size - 1):
            if not mask[i][j]:
                continue
            cell = cells[i][j]
            if cell and not cell.see_behind():
                continue
            mask[i + 1][j] = True
            if j > 0:
                mask[i + 1][j - 1] = True
                mask[i][j - 1] = True
        for i in reversed(range(1, size)):
            if not mask[i][j]:
                continue
            cell = cells[i][j]
            if cell and not cell.see_behind():
                continue
            mask[i - 1][j] = True
            if j > 0:
                mask[i - 1][j - 1] = True
                mask[i][j - 1] = True
    return mask


def egocentric_image(env: Any) -> np.ndarray:
    """
    The ``image`` of MiniGrid's ``gen_obs`` for the env's current state, without new grids.

    :param env: a MiniGrid env (unwrapped) with ``see_through_walls=False``
    :return: ``(size, size, 3)`` uint8: object type, colour and state per view cell, 0 where unseen
    """
    size = env.agent_view_size
    top_x, top_y, _, _ = env.get_view_exts()
    grid = env.grid
    width, height, flat = grid.width, grid.height, grid.grid
    wall = _WALL_CELL
    if top_x >= 0 and top_x + size <= width and top_y >= 0 and top_y + size <= height:  # inside: no edge
        base = top_y * width + top_x
        steps = _flat_offsets(size, width)[env.agent_dir]
        cells = [[flat[base + step] for step in column] for column in steps]
    else:
        cells = [
            [
                flat[(top_y + dy) * width + top_x + dx] if 0 <= top_x + dx < width and 0 <= top_y + dy < height else wall
                for dx, dy in column
            ]
            for column in view_offsets(size)[env.agent_dir]
        ]
    mask = _visible(cells, size)
    cells[size // 2][size - 1] = env.carrying  # the agent sees what it carries (None: nothing)
    codes: list[int] = []
    for column, seen_column in zip(cells, mask, strict=True):
        for cell, seen in zip(column, seen_column, strict=True):
            codes.extend((_EMPTY if cell is None else _WALL if cell is wall else cell.encode()) if seen else _UNSEEN)
    return np.array(codes, dtype=np.uint8).reshape(size, size, 3)


@cache
def _flat_offsets(size: int, width: int) -> tuple[tuple[tuple[int, ...], ...], ...]:
    """:func:`view_offsets` as steps in ``grid.grid`` (row-major, ``width`` cells a row) from the corner."""
    return tuple(tuple(tuple(dy * width + dx for dx, dy in column) for column in table) for table in view_offsets(size))


class _OutOfGrid:
    """The view's cell beyond the grid's edge: MiniGrid puts a grey ``Wall`` there, opaque."""

    @staticmethod
    def see_behind() -> bool:
        return False


_WALL_CELL = _OutOfGrid()


class FastGenObs:
    """An env instance's ``gen_obs``: MiniGrid's observation dict, its image by :func:`egocentric_image`."""

    def __init__(self, env: Any) -> None:
        self.env = env

    def __call__(self) -> dict[str, Any]:
        env = self.env
        return {"image": egocentric_image(env), "direction": env.agent_dir, "mission": env.mission}


def install_fast_view(env: Any) -> bool:
    """
    Give a MiniGrid env instance the ``gen_obs`` of :func:`egocentric_image` (same output, fewer
    objects built), where its class computes the view as MiniGrid itself does.

    :param env: the unwrapped MiniGrid env
    :return: whether it was installed
    """
    from minigrid.minigrid_env import MiniGridEnv

    cls = type(env)
    own = all(getattr(cls, name, None) is getattr(MiniGridEnv, name) for name in ("gen_obs", "gen_obs_grid", "get_view_exts"))
    if not (isinstance(env, MiniGridEnv) and own) or env.see_through_walls:
        return False
    env.gen_obs = FastGenObs(env)  # type: ignore[method-assign]
    return True
