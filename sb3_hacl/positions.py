"""
Agent position functions: how the state graph sees where the agent is.

A position function takes a (possibly wrapped) gymnasium env and returns the agent's current
position as a 1-d float array; the graph measures Euclidean distances between positions.

- The paper's tasks (:mod:`sb3_hacl.envs`) expose ``env.unwrapped.agent_position()``.
- MiniGrid: ``env.unwrapped.agent_pos``, i.e. ``(x, y)`` of the agent's cell.
- Montezuma's Revenge: from RAM, ``x = RAM[42]``, ``y = RAM[43]`` (larger is higher up),
  ``room = RAM[3]``; see :func:`montezuma_position` for the layout that keeps rooms apart.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Optional, Union

import gymnasium as gym
import numpy as np

PositionFn = Callable[[gym.Env], np.ndarray]

#: Montezuma's Revenge level 1 is a pyramid of 24 rooms: 3, 5, 7 and 9 rooms per floor, each
#: floor centred under the one above. ``room -> (column, floor)``; room 1 (the start) is at the
#: top centre, room 5 right below it.
MONTEZUMA_ROOMS: dict[int, tuple[int, int]] = {
    room: (column, floor)
    for floor, (first, columns) in enumerate(((0, range(3, 6)), (3, range(2, 7)), (8, range(1, 8)), (15, range(0, 9))))
    for room, column in zip(range(first, first + len(columns)), columns, strict=True)
}
#: Distance between the origins of neighbouring rooms in global coordinates. Room-local ``x`` and
#: ``255 - y`` both lie in ``[0, 255]``, so points in different rooms are at least
#: ``400 - 256 = 144`` apart: far more than any sensible ``delta`` (the paper uses 12..30), so a
#: macro-state never spans two rooms, while the picture keeps the map's shape.
MONTEZUMA_ROOM_PITCH = 400.0


def native_position(env: gym.Env) -> np.ndarray:
    """Position of an env that defines ``agent_position()`` (the paper's tasks)."""
    return np.asarray(env.unwrapped.agent_position(), dtype=float)  # type: ignore[attr-defined]


def minigrid_position(env: gym.Env) -> np.ndarray:
    """Position ``(x, y)`` of the agent's cell in a MiniGrid env."""
    return np.asarray(env.unwrapped.agent_pos, dtype=float)  # type: ignore[attr-defined]


def montezuma_room_and_xy(ram: np.ndarray) -> tuple[int, int, int]:
    """``(room, x, y)`` read from Montezuma's Revenge RAM."""
    return int(ram[3]), int(ram[42]), int(ram[43])


def montezuma_global_position(room: int, x: int, y: int) -> np.ndarray:
    """
    Map a room-local position to global coordinates ``(X, Y)`` (``Y`` grows downwards):
    ``X = column * pitch + x``, ``Y = floor * pitch + (255 - y)``.

    :raises ValueError: for a room outside level 1's 24 rooms
    """
    if room not in MONTEZUMA_ROOMS:
        raise ValueError(f"Montezuma room {room} is not one of level 1's rooms 0..23")
    column, floor = MONTEZUMA_ROOMS[room]
    return np.array([column * MONTEZUMA_ROOM_PITCH + x, floor * MONTEZUMA_ROOM_PITCH + (255 - y)], dtype=float)


def montezuma_position(env: gym.Env) -> np.ndarray:
    """Global position of the agent in Montezuma's Revenge (see :func:`montezuma_global_position`)."""
    ram = env.unwrapped.ale.getRAM()  # type: ignore[attr-defined]
    return montezuma_global_position(*montezuma_room_and_xy(ram))


_NAMED: dict[str, PositionFn] = {
    "native": native_position,
    "minigrid": minigrid_position,
    "montezuma": montezuma_position,
}


def resolve_position_fn(env: gym.Env, position_fn: Union[str, PositionFn, None] = None) -> PositionFn:
    """
    Pick the position function for ``env``.

    :param env: the env whose agent is to be located
    :param position_fn: a callable, one of ``"native"``, ``"minigrid"``, ``"montezuma"``, or
        ``None`` to detect it from the env
    :raises ValueError: if no position function fits; pass one explicitly then
    """
    if callable(position_fn):
        return position_fn
    if isinstance(position_fn, str):
        if position_fn in _NAMED:
            return _NAMED[position_fn]
        if ":" in position_fn:  # "package.module:function", as YAML configs name it
            return _import_position_fn(position_fn)
        raise ValueError(f"position_fn must be a callable, one of {sorted(_NAMED)} or 'module:function', got {position_fn!r}")
    if position_fn is not None:
        raise TypeError(f"position_fn must be None, a name or a callable, got {type(position_fn).__name__}")
    detected = _detect(env.unwrapped)
    if detected is None:
        raise ValueError(
            f"cannot find the agent's position in {type(env.unwrapped).__name__}: HACL needs one. "
            "Pass position_fn=callable(env) -> np.ndarray, or give the env an agent_position() method."
        )
    return _NAMED[detected]


def _import_position_fn(path: str) -> PositionFn:
    module_name, _, name = path.partition(":")
    try:
        function = getattr(importlib.import_module(module_name), name)
    except (ImportError, AttributeError) as error:
        raise ValueError(f"position_fn {path!r} cannot be imported: {error}") from None
    if not callable(function):
        raise ValueError(f"position_fn {path!r} is not callable")
    return function  # type: ignore[no-any-return]


def _detect(unwrapped: gym.Env) -> Optional[str]:
    if callable(getattr(unwrapped, "agent_position", None)):
        return "native"
    if hasattr(unwrapped, "agent_pos"):
        return "minigrid"
    if getattr(unwrapped, "_game", None) == "montezuma_revenge" and hasattr(unwrapped, "ale"):
        return "montezuma"
    return None
