"""
Montezuma's Revenge, as a task adapter (``montezuma``): where Panama Joe is (from RAM), the four
key points of the paper's Fig. 5 as per-game metrics, a lost life as the end of an episode, the
executor's 80x80 view with the painted subgoal, and room 1 as the graph's picture.

Positions: ``x = RAM[42]``, ``y = RAM[43]`` (larger is higher up), ``room = RAM[3]``; see
:func:`montezuma_global_position` for the layout that keeps rooms apart.

Screen calibration (checked by writing RAM x = RAM[42] and y = RAM[43] and rendering, see
``tests/test_montezuma.py``): the 8x20-pixel sprite spans columns ``x - 1 .. x + 6`` and rows
``308 - y .. 327 - y`` of the 210x160 frame.
"""

from __future__ import annotations

from typing import Any, Optional

import gymnasium as gym
import numpy as np

from sb3_hacl.envs.adapter import METRICS_KEY, TaskAdapter, register_adapter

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


#: ``info`` key of the per-game key-point flags (at the end of each real game)
KEYPOINTS_KEY = "hacl_keypoints"
KEYPOINTS = ("ladders", "key", "door", "sword")
START_ROOM = 1
#: Panama Joe's RAM y on room 1's bottom floor, below both ladders
FLOOR_Y = 148
KEY_BIT = 2  # RAM[65], the inventory
_SPRITE_LEFT, _SPRITE_TOP = -1, 308
SPRITE_WIDTH, SPRITE_HEIGHT = 8, 20
#: pixels Joe must walk on the floor, alive, for "down the ladders". A fall from the upper level
#: to the floor kills him, and he lies still there for about 13 steps, often with the life counter
#: unchanged until he respawns, so standing on the floor proves nothing; walking does.
_FLOOR_WALK_PIXELS = 2
_RESPAWN_WAIT_STEPS = 60


#: the third coordinate of :func:`montezuma_position_with_key` while Joe holds a key: far beyond
#: any cell size, so a cell with the key is never the cell without it
KEY_COORDINATE = 100_000.0


def montezuma_position_with_key(env: gym.Env, key_coordinate: float = KEY_COORDINATE) -> np.ndarray:
    """
    :func:`montezuma_position` and a third coordinate, ``key_coordinate`` while the inventory
    (``RAM[65]``) holds a key, else 0: the cells of the count-bonus baseline (room, x, y and the key).

    :param key_coordinate: the third coordinate with the key (default :data:`KEY_COORDINATE`)
    """
    ram = env.unwrapped.ale.getRAM()  # type: ignore[attr-defined]
    has_key = bool(int(ram[65]) & KEY_BIT)
    return np.append(montezuma_global_position(*montezuma_room_and_xy(ram)), key_coordinate if has_key else 0.0)


#: the third coordinate of :func:`montezuma_macro_position_with_key` while Joe holds a key: twice
#: the ``montezuma`` preset's delta (20), so that a macro-state with the key is never one without
#: it, and small enough for the executor's relative subgoal encoding (0.4 at ``goal_scale`` 0.01,
#: where :data:`KEY_COORDINATE` would give 1,000)
KEY_MACRO_COORDINATE = 40.0


def montezuma_macro_position_with_key(env: gym.Env) -> np.ndarray:
    """
    HACL's key-aware position on Montezuma: :func:`montezuma_position_with_key` with
    :data:`KEY_MACRO_COORDINATE`. Its macro-states tell "at the door, key in hand" from "at the
    door", which :func:`montezuma_position` cannot; pass it as
    ``position_fn="sb3_hacl.envs.montezuma:montezuma_macro_position_with_key"`` (a name, so that a
    checkpoint resumes with it).
    """
    return montezuma_position_with_key(env, KEY_MACRO_COORDINATE)


def is_montezuma(env: gym.Env) -> bool:
    """Whether ``env`` wraps ALE's Montezuma's Revenge."""
    return getattr(env.unwrapped, "_game", None) == "montezuma_revenge"


def agent_pixel_box(x: int, y: int) -> tuple[int, int, int, int]:
    """``(left, top, right, bottom)`` pixels (inclusive) of Panama Joe at RAM ``(x, y)``."""
    left, top = x + _SPRITE_LEFT, _SPRITE_TOP - y
    return left, top, left + SPRITE_WIDTH - 1, top + SPRITE_HEIGHT - 1


def global_to_room(position: np.ndarray) -> Optional[tuple[int, float, float]]:
    """Inverse of :func:`montezuma_global_position`: ``(room, x, y)`` or ``None``."""
    column, x = divmod(float(position[0]), MONTEZUMA_ROOM_PITCH)
    floor, flipped = divmod(float(position[1]), MONTEZUMA_ROOM_PITCH)
    for room, place in MONTEZUMA_ROOMS.items():
        if place == (int(column), int(floor)):
            return room, x, 255.0 - flipped
    return None


class MontezumaKeyPoints(gym.Wrapper[Any, Any, Any, Any], gym.utils.RecordConstructorArgs):
    """
    Track the paper's four key points (Fig. 5) over each real game and report them at its end in
    ``info["hacl_keypoints"]``, with the number of rooms visited (and as the metrics
    ``keypoint/<name>`` and ``rooms_visited`` of ``info["hacl_metrics"]``, which the callback
    logs under ``hacl/``). Put it directly above the
    ``Monitor`` (below any life-loss wrapper), so that a game is an episode here.

    - ``ladders``: down both ladders to room 1's floor (walking there, alive: a fall to the floor
      kills Joe, who then lies still);
    - ``key``: the key picked up (the inventory's key bit set);
    - ``door``: a door opened (a +300 reward);
    - ``sword``: the first +100 outside room 1, the sword in the room below in the paper's run.

    :param env: an ALE Montezuma's Revenge env
    """

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        super().__init__(env)
        if not hasattr(env.unwrapped, "ale"):
            raise ValueError("MontezumaKeyPoints needs an ALE env (ALE/MontezumaRevenge-v5)")
        self._reset_game()

    def _reset_game(self) -> None:
        self.reached = dict.fromkeys(KEYPOINTS, False)
        self.rooms: set[int] = set()
        self._floor_x: Optional[int] = None  # where Joe set foot on the floor, while he is alive there
        self._on_floor = False
        self._lives = -1

    def _observe(self, reward: float) -> None:
        ale = self.env.unwrapped.ale  # type: ignore[attr-defined]
        ram = ale.getRAM()
        room, x, y = montezuma_room_and_xy(ram)
        lives = int(ale.lives())
        died = 0 <= lives < self._lives
        self._lives = lives
        self.rooms.add(room)
        on_floor = room == START_ROOM and y == FLOOR_Y
        if not on_floor or died:
            self._floor_x = None  # a death on the floor voids the visit until Joe leaves the floor
        elif not self._on_floor:
            self._floor_x = x
        self._on_floor = on_floor
        if self._floor_x is not None and abs(x - self._floor_x) >= _FLOOR_WALK_PIXELS:
            self.reached["ladders"] = True
        if int(ram[65]) & KEY_BIT:
            self.reached["key"] = True
        if reward >= 300:
            self.reached["door"] = True
        elif reward >= 100 and room != START_ROOM:
            self.reached["sword"] = True

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        self._reset_game()
        self._observe(0.0)
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._observe(float(reward))
        if terminated or truncated:
            info[KEYPOINTS_KEY] = {**self.reached, "rooms": len(self.rooms)}
            metrics = {f"keypoint/{name}": float(value) for name, value in self.reached.items()}
            info[METRICS_KEY] = {**metrics, "rooms_visited": float(len(self.rooms))}
        return obs, float(reward), terminated, truncated, info


class MontezumaExecutorObservation(gym.ObservationWrapper[Any, Any, Any], gym.utils.RecordConstructorArgs):
    """
    The executor's view of Montezuma's Revenge (the paper's Appendix B.3): the subgoal painted as a
    white square at its place on the screen (when it is in the agent's room), the top 30 rows (the
    score) cropped, the remaining 180x160 frame turned grey and scaled to 80x80. It goes on top of
    a Dict-layout :class:`~sb3_hacl.wrappers.HACLOptionWrapper` and replaces the Dict's
    ``observation`` (the raw RGB frame) by that 80x80x1 image, so ``MultiInputPolicy`` runs
    NatureCNN on it beside the goal vectors. SB3 scales images by 1/255 where the paper normalised
    them by a running mean and standard deviation (``VecNormalize`` on the ``observation`` key does
    that, if wanted).

    :param env: a Dict-layout HACL option wrapper over an ALE Montezuma's Revenge env
    :param size: side of the square image
    :param square: side of the painted subgoal square, in screen pixels
    """

    CROP_TOP = 30
    #: how a saved :class:`~sb3_hacl.agent.HierarchicalAgent` knows to rebuild this view
    executor_view_name = "montezuma"

    def __init__(self, env: gym.Env, size: int = 80, square: int = 6) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, size=size, square=square)
        super().__init__(env)
        space = env.observation_space
        if not isinstance(space, gym.spaces.Dict) or "observation" not in space.spaces:
            raise ValueError("MontezumaExecutorObservation needs the option wrapper's Dict layout (observation_layout='dict')")
        if not hasattr(env.unwrapped, "ale"):
            raise ValueError("MontezumaExecutorObservation needs an ALE env (ALE/MontezumaRevenge-v5)")
        try:
            import cv2  # noqa: F401
        except ImportError:
            raise ImportError("MontezumaExecutorObservation needs OpenCV: pip install opencv-python-headless") from None
        self.size, self.square = int(size), int(square)
        image = gym.spaces.Box(0, 255, (self.size, self.size, 1), dtype=np.uint8)
        self.observation_space = gym.spaces.Dict({**space.spaces, "observation": image})

    def paint_subgoal(self, frame: np.ndarray) -> np.ndarray:
        """The RGB frame with the current subgoal's white square, if the subgoal is in this room."""
        room = int(self.env.unwrapped.ale.getRAM()[3])  # type: ignore[attr-defined]
        return paint_subgoal(frame, self.env.get_wrapper_attr("subgoal_position")(), room, self.square)

    def observation(self, observation: dict[str, Any]) -> dict[str, Any]:
        room = int(self.env.unwrapped.ale.getRAM()[3])  # type: ignore[attr-defined]
        goal = self.env.get_wrapper_attr("subgoal_position")()
        return {**observation, "observation": executor_view(observation["observation"], goal, room, self.size, self.square)}


def paint_subgoal(frame: np.ndarray, goal: Optional[np.ndarray], room: int, square: int = 6) -> np.ndarray:
    """``frame`` with a white ``square`` where Joe would stand at global position ``goal``, if that is in ``room``."""
    place = None if goal is None else global_to_room(goal)
    if place is None or place[0] != room:
        return frame
    left, top, right, bottom = agent_pixel_box(round(place[1]), round(place[2]))
    centre_x, centre_y = (left + right) // 2, (top + bottom) // 2
    half = square // 2
    painted = frame.copy()
    rows = slice(max(centre_y - half, 0), max(centre_y - half + square, 0))
    columns = slice(max(centre_x - half, 0), max(centre_x - half + square, 0))
    painted[rows, columns] = 255
    return painted


def executor_view(frame: np.ndarray, goal: Optional[np.ndarray], room: int, size: int = 80, square: int = 6) -> np.ndarray:
    """Appendix B.3's executor image: subgoal painted, score cropped, grey, ``size`` x ``size`` x 1 (uint8)."""
    import cv2

    top = MontezumaExecutorObservation.CROP_TOP
    cropped = paint_subgoal(frame, goal, room, square)[top : top + 180]
    grey = cv2.cvtColor(cropped, cv2.COLOR_RGB2GRAY)
    return cv2.resize(grey, (size, size), interpolation=cv2.INTER_AREA)[:, :, None]  # type: ignore[no-any-return]


class LifeLossEndsEpisode(gym.Wrapper[Any, Any, Any, Any], gym.utils.RecordConstructorArgs):
    """
    A lost life ends the episode (``terminated``), as SB3's ``EpisodicLifeEnv`` does, so that the
    option ends and the graph recorder's clip length drops the positions before the death.

    After a death Joe lies where he died for a dozen steps, then reappears at the respawn point.
    The episode ends at that reappearance (or 60 steps after the death), not at the death: the
    steps in between are ordinary, counted steps (no hidden no-ops), they fall within the clip
    length, and the next episode starts where Joe plays from. ``reset()`` then continues the game
    without a step, unless the game is over or a seed is given (then the game restarts:
    gymnasium's reset semantics, which ``EpisodicLifeEnv`` ignores).

    :param env: an ALE Montezuma's Revenge env (Joe's position is read from its RAM)
    """

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        super().__init__(env)
        if not hasattr(env.unwrapped, "ale"):
            raise ValueError("LifeLossEndsEpisode needs an ALE env")
        self._lives = 0
        self._game_over = True
        self._dead_at: Optional[tuple[int, int, int]] = None
        self._since_death = 0
        self._last_obs: Any = None

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._last_obs = obs
        self._game_over = bool(terminated or truncated)
        ale = self.env.unwrapped.ale  # type: ignore[attr-defined]
        lives = int(ale.lives())
        place = montezuma_room_and_xy(ale.getRAM())
        if 0 < lives < self._lives:
            self._dead_at, self._since_death = place, 0
        self._lives = lives
        if self._dead_at is not None and not self._game_over:
            self._since_death += 1
            if place != self._dead_at or self._since_death >= _RESPAWN_WAIT_STEPS:
                terminated = True
                self._dead_at = None
        return obs, float(reward), terminated, truncated, info

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict[str, Any]] = None) -> tuple[Any, dict[str, Any]]:
        if self._game_over or seed is not None or self._last_obs is None:
            obs, info = self.env.reset(seed=seed, options=options)
            self._lives = int(self.env.unwrapped.ale.lives())  # type: ignore[attr-defined]
        else:
            obs, info = self._last_obs, {}  # the game goes on from the respawn point
        self._game_over = False
        self._dead_at = None
        return obs, info


def room_background(env: gym.Env, room: int = START_ROOM) -> tuple[np.ndarray, tuple[float, float, float, float]]:
    """
    A frame of ``room`` (Panama Joe moved to the left edge) and the ``imshow`` extent that puts it
    under global positions (:func:`montezuma_global_position`): a pixel's centre
    is where Joe's sprite centre is when he stands at that global position.

    :param env: an ALE Montezuma's Revenge env (it is reset)
    :param room: the room to show (only the starting room can be shown without playing there)
    """
    if room != START_ROOM:
        raise ValueError(f"room_background shows the starting room {START_ROOM} only, got {room}")
    env.reset(seed=0)
    for _ in range(10):
        env.step(0)
    ale = env.unwrapped.ale  # type: ignore[attr-defined]
    ale.setRAM(42, 0)
    env.step(0)
    frame = ale.getScreenRGB().copy()
    column, floor = MONTEZUMA_ROOMS[room]
    left, top, right, bottom = agent_pixel_box(0, 255)  # global (column * pitch, floor * pitch)
    centre_x, centre_y = (left + right + 1) / 2, (top + bottom + 1) / 2
    x0, y0 = column * MONTEZUMA_ROOM_PITCH - centre_x, floor * MONTEZUMA_ROOM_PITCH - centre_y
    height, width = frame.shape[:2]
    return frame, (x0, x0 + width, y0 + height, y0)


def _is_montezuma_ale(env: gym.Env) -> bool:
    return is_montezuma(env) and hasattr(env.unwrapped, "ale")


def task_wrappers(env: gym.Env) -> gym.Env:
    """Per-game key points right above the Monitor, then a lost life ends the episode (the clip's deaths)."""
    return LifeLossEndsEpisode(MontezumaKeyPoints(env))


def saved_executor_view(frame: np.ndarray, goal: Optional[np.ndarray], position: np.ndarray) -> np.ndarray:
    """:class:`MontezumaExecutorObservation`'s image, rebuilt by a saved agent from the agent's global position."""
    place = global_to_room(position)
    return executor_view(frame, goal, -1 if place is None else place[0])


def _register_ale_ids() -> None:
    import ale_py

    gym.register_envs(ale_py)


def _executor_view(env: gym.Env) -> gym.Env:
    return MontezumaExecutorObservation(env)


MONTEZUMA = register_adapter(
    TaskAdapter(
        "montezuma",
        detects=_is_montezuma_ale,
        position=montezuma_position,
        task_wrappers=task_wrappers,
        walk_wrappers=LifeLossEndsEpisode,  # an episode is a life: a death ends it, and the clip applies
        executor_view=_executor_view,
        saved_view=saved_executor_view,
        background=room_background,
        id_prefixes=("ALE/",),
        register_ids=_register_ale_ids,
        class_modules=("sb3_hacl.envs.montezuma",),
        vec_env="subproc",  # the emulator dominates a step
    )
)

__all__ = [
    "FLOOR_Y",
    "KEYPOINTS",
    "KEYPOINTS_KEY",
    "KEY_BIT",
    "KEY_COORDINATE",
    "KEY_MACRO_COORDINATE",
    "MONTEZUMA",
    "MONTEZUMA_ROOMS",
    "MONTEZUMA_ROOM_PITCH",
    "SPRITE_HEIGHT",
    "SPRITE_WIDTH",
    "START_ROOM",
    "LifeLossEndsEpisode",
    "MontezumaExecutorObservation",
    "MontezumaKeyPoints",
    "agent_pixel_box",
    "executor_view",
    "global_to_room",
    "is_montezuma",
    "montezuma_global_position",
    "montezuma_macro_position_with_key",
    "montezuma_position",
    "montezuma_position_with_key",
    "montezuma_room_and_xy",
    "paint_subgoal",
    "room_background",
    "saved_executor_view",
    "task_wrappers",
]
