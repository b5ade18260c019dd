"""
The ``minigrid`` task adapter: MiniGrid's envs, located by ``env.unwrapped.agent_pos`` and what
the agent carries.

MiniGrid draws a new layout, start and direction at every reset unless it is seeded, so a fixed
state graph needs a fixed layout: :class:`FixedLayout` resets with one seed every time (and
``FourRooms`` also takes ``agent_pos`` and ``goal_pos``). MiniGrid agents turn and move forward,
so the executor needs the agent's direction, which ``FlatObsWrapper`` leaves out:
:class:`NavigationObservation` gives it, with what the agent carries and its 7x7 view.

The ids ``HACL/MiniGrid-<task>-v<version>`` (:data:`MINIGRID_TASKS`, on MiniGrid's current
versions) are those three pieces put together:
``gym.make("HACL/MiniGrid-FourRooms-v0")`` is FourRooms from (1, 1) to (17, 17) on the layout of
seed 0. The same env from the CLI is ``--env MiniGrid-FourRooms-v0 --env-kwargs
'{"agent_pos": [1, 1], "goal_pos": [17, 17]}' --wrapper sb3_hacl.envs.minigrid:FixedLayout
--wrapper sb3_hacl.envs.minigrid:NavigationObservation``.

On a fixed layout the task is deterministic, so its exact check (:func:`is_optimal_minigrid_policy`)
is the maze's: the greedy policy must reach the goal in the fewest steps there are, found by a
breadth-first search over the env's own dynamics (:func:`minigrid_shortest_path`).
"""

from __future__ import annotations

import copy
from collections import deque
from typing import Any, Optional

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_hacl.envs.adapter import StepFnFactory, TaskAdapter, register_adapter
from sb3_hacl.envs.minigrid_view import install_fast_view
from sb3_hacl.envs.optimality import OptimalityResult
from sb3_hacl.type_aliases import PolicyStep

#: the position's third coordinate while the agent carries something (0 otherwise): more than any
#: sensible ``delta`` in cells, so that a cell with a key and without one are different macro-states
CARRY_OFFSET = 4.0
#: the tasks registered as ``HACL/MiniGrid-<name>-v<version>``: MiniGrid's current id, its kwargs,
#: the layout seed, the version. ``MultiRoom-N6-S5`` is what MiniGrid's deprecated
#: ``MiniGrid-MultiRoom-N4-S5-v0`` made (6 rooms of at most 5 cells: MiniGrid's v1 fixed the room
#: count to 4), built from the current ``MultiRoom-N6-v0`` with its room size
MINIGRID_TASKS: dict[str, tuple[str, dict[str, Any], int, int]] = {
    "FourRooms": ("MiniGrid-FourRooms-v0", {"agent_pos": (1, 1), "goal_pos": (17, 17)}, 0, 0),
    "MultiRoom-N4-S5": ("MiniGrid-MultiRoom-N4-S5-v1", {}, 0, 1),
    "MultiRoom-N6-S5": ("MiniGrid-MultiRoom-N6-v0", {"maxRoomSize": 5}, 0, 0),
    "MultiRoom-N6": ("MiniGrid-MultiRoom-N6-v0", {}, 0, 0),
    "DoorKey-8x8": ("MiniGrid-DoorKey-8x8-v0", {}, 0, 0),
    "KeyCorridorS3R3": ("MiniGrid-KeyCorridorS3R3-v0", {}, 0, 0),
}
#: old ids kept as deprecated aliases: old id -> the task it makes (the same env as before)
DEPRECATED_MINIGRID_IDS = {"HACL/MiniGrid-MultiRoom-N4-S5-v0": "MultiRoom-N6-S5"}
# MiniGrid's encoding: object type < 11, colour < 6, state < 3
_VIEW_SCALE = np.array([10.0, 5.0, 2.0], dtype=np.float32)


def minigrid_position(env: gym.Env) -> np.ndarray:
    """
    Position ``(x, y, c)`` of a MiniGrid agent: its cell, and ``c`` = :data:`CARRY_OFFSET` while it
    carries an object (0 otherwise), so that macro-states tell a key in hand from none.
    """
    unwrapped = env.unwrapped
    x, y = unwrapped.agent_pos  # type: ignore[attr-defined]
    carrying = getattr(unwrapped, "carrying", None) is not None
    return np.array([float(x), float(y), CARRY_OFFSET if carrying else 0.0])


class FixedLayout(gym.Wrapper[Any, Any, Any, Any], gym.utils.RecordConstructorArgs):
    """
    Every reset is ``reset(seed=layout_seed)``: one layout, start and direction for good (the
    seed a caller passes is ignored), which is what a fixed state graph needs. The action
    sampling of ``action_space`` is seeded by the first seed a caller passes, as usual.

    :param env: a MiniGrid env
    :param layout_seed: the seed whose layout every episode uses
    """

    def __init__(self, env: gym.Env, layout_seed: int = 0) -> None:
        if not isinstance(layout_seed, (int, np.integer)) or isinstance(layout_seed, bool):
            raise TypeError(f"FixedLayout: layout_seed must be an integer, got {layout_seed!r}")
        gym.utils.RecordConstructorArgs.__init__(self, layout_seed=int(layout_seed))
        gym.Wrapper.__init__(self, env)
        self.layout_seed = int(layout_seed)

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict[str, Any]] = None) -> tuple[Any, dict[str, Any]]:
        if seed is not None:
            self.env.action_space.seed(seed)
        return self.env.reset(seed=self.layout_seed, options=options)


class NavigationObservation(gym.ObservationWrapper[np.ndarray, Any, Any], gym.utils.RecordConstructorArgs):
    """
    A MiniGrid observation for a goal-conditioned executor: one Box of the agent's direction
    (one-hot, 4), whether it carries something and what (one-hot over MiniGrid's object types, 11),
    and, with ``view=True``, its 7x7 egocentric view (type, colour and state of each cell, scaled
    to [0, 1]). The mission string is left out: on a fixed layout it never changes.

    MiniGrid's own ``gen_obs`` builds and turns temporary grids at every step; where the env's
    class computes its view as MiniGrid does, the wrapper gives the env instance a ``gen_obs`` with
    the same output that does not (:func:`~sb3_hacl.envs.minigrid_view.install_fast_view`;
    ``fast_view`` says whether it did).

    :param env: a MiniGrid env
    :param view: include the egocentric view (doors, keys and walls ahead)
    """

    def __init__(self, env: gym.Env, view: bool = True) -> None:
        if not isinstance(view, bool):
            raise TypeError(f"NavigationObservation: view must be True or False, got {view!r}")
        gym.utils.RecordConstructorArgs.__init__(self, view=view)
        gym.ObservationWrapper.__init__(self, env)
        if not hasattr(env.unwrapped, "agent_dir"):
            raise ValueError(f"NavigationObservation needs a MiniGrid env, got {type(env.unwrapped).__name__}")
        from minigrid.core.constants import OBJECT_TO_IDX

        self.view = view
        self._object_index = dict(OBJECT_TO_IDX)
        # the same view, computed without MiniGrid's temporary grids (half of a step's time)
        self.fast_view = install_fast_view(env.unwrapped)
        size = 4 + 11
        if view:
            image = env.observation_space["image"]  # type: ignore[index]
            size += int(np.prod(image.shape))
        self.observation_space = spaces.Box(0.0, 1.0, (size,), np.float32)

    def observation(self, observation: Any) -> np.ndarray:
        unwrapped = self.env.unwrapped
        head = np.zeros(15, dtype=np.float32)
        head[int(unwrapped.agent_dir)] = 1.0  # type: ignore[attr-defined]
        carrying = getattr(unwrapped, "carrying", None)
        if carrying is not None:
            head[4 + self._object_index[carrying.type]] = 1.0
        if not self.view:
            return head
        image = np.asarray(observation["image"], dtype=np.float32) / _VIEW_SCALE
        return np.concatenate([head, image.reshape(-1)])


def make_minigrid_task(name: str, view: bool = True, layout_seed: Optional[int] = None, **kwargs: Any) -> gym.Env:
    """
    The env of ``HACL/MiniGrid-<name>-v<version>``: MiniGrid's env, :class:`FixedLayout` and
    :class:`NavigationObservation`.

    :param name: a key of :data:`MINIGRID_TASKS`
    :param view: :class:`NavigationObservation`'s ``view``
    :param layout_seed: the layout's seed (the task's own by default)
    :param kwargs: more keyword arguments of MiniGrid's env (e.g. ``max_steps``)
    """
    if name not in MINIGRID_TASKS:
        raise ValueError(f"unknown MiniGrid task {name!r}; known: {sorted(MINIGRID_TASKS)}")
    import minigrid  # noqa: F401  (registers MiniGrid's ids)

    env_id, defaults, seed, _ = MINIGRID_TASKS[name]
    env = gym.make(env_id, **{**defaults, **kwargs})
    return NavigationObservation(FixedLayout(env, seed if layout_seed is None else layout_seed), view=view)


def _state_key(unwrapped: Any) -> tuple:
    carrying = unwrapped.carrying
    held = None if carrying is None else (carrying.type, carrying.color)
    return (tuple(int(v) for v in unwrapped.agent_pos), int(unwrapped.agent_dir), held, unwrapped.grid.encode().tobytes())


def _useful_actions(unwrapped: Any) -> list[int]:
    """Turns and forward always; pick up, drop and toggle only where they can change something."""
    actions = unwrapped.actions
    front = unwrapped.grid.get(*unwrapped.front_pos)
    useful = [int(actions.left), int(actions.right), int(actions.forward)]
    if front is not None and front.can_pickup() and unwrapped.carrying is None:
        useful.append(int(actions.pickup))
    if front is None and unwrapped.carrying is not None:
        useful.append(int(actions.drop))
    if front is not None and front.type in ("door", "box"):
        useful.append(int(actions.toggle))
    return useful


_SHORTEST: dict[tuple, Optional[int]] = {}


def minigrid_shortest_path(env: gym.Env, max_depth: Optional[int] = None) -> Optional[int]:
    """
    The fewest steps from the env's reset state to a rewarded termination, by breadth-first search
    over copies of the env (so keys, doors and boxes count as they do in play); ``None`` if the goal
    cannot be reached within ``max_depth`` (default: the env's ``max_steps``). The env is reset;
    the answer is cached per layout.

    :param env: a MiniGrid env on a fixed layout (:class:`FixedLayout`)
    :param max_depth: the deepest level searched
    """
    env.reset()
    root: Any = copy.deepcopy(env.unwrapped)
    start = _state_key(root)
    cache_key = (type(root).__name__, start, int(root.max_steps))
    if cache_key in _SHORTEST:
        return _SHORTEST[cache_key]
    limit = int(root.max_steps) if max_depth is None else int(max_depth)
    seen, frontier, answer = {start}, deque([(root, 0)]), None
    while frontier and answer is None:
        node, depth = frontier.popleft()
        if depth >= limit:
            break
        for action in _useful_actions(node):
            child = copy.deepcopy(node)
            _, reward, terminated, _, _ = child.step(action)
            if terminated:
                if float(reward) > 0:
                    answer = depth + 1
                    break
                continue
            key = _state_key(child)
            if key not in seen:
                seen.add(key)
                frontier.append((child, depth + 1))
    _SHORTEST[cache_key] = answer
    return answer


def is_optimal_minigrid_policy(step_fn: PolicyStep, env: gym.Env, initial_state: Any = None) -> OptimalityResult:
    """
    Whether a deterministic policy reaches the goal of a fixed-layout MiniGrid task in the fewest
    steps there are (:func:`minigrid_shortest_path`): one episode decides, as on the mazes. The
    episode is played to its end, so the result's ``length`` is the steps it took to the
    goal even when that is more than the fewest (``None``: the goal was not reached).

    :param step_fn: ``step_fn(observation, policy_state) -> (action, next_policy_state)``
    :param env: the task env (a MiniGrid env under :class:`FixedLayout`)
    :param initial_state: the policy state at the episode start
    """
    target = minigrid_shortest_path(env)
    if target is None:
        raise ValueError("is_optimal_minigrid_policy: the goal cannot be reached on this layout within its step limit")
    obs, _ = env.reset()
    policy_state, step, limit = initial_state, 0, int(env.unwrapped.max_steps)  # type: ignore[attr-defined]
    while step < limit:
        action, policy_state = step_fn(obs, policy_state)
        obs, reward, terminated, truncated, _ = env.step(int(action))
        step += 1
        if terminated:
            reached = float(reward) > 0
            return OptimalityResult(reached and step == target, step, length=step if reached else None)
        if truncated:
            break
    return OptimalityResult(False, step)


def _is_minigrid(env: gym.Env) -> bool:
    return hasattr(env.unwrapped, "agent_pos") and hasattr(env.unwrapped, "agent_dir")


def _fixed(env: gym.Env) -> bool:
    while isinstance(env, gym.Wrapper):
        if isinstance(env, FixedLayout):
            return True
        env = env.env
    return False


def minigrid_optimality(step_fn: StepFnFactory, env: gym.Env) -> Optional[OptimalityResult]:
    """The adapter's exact check: :func:`is_optimal_minigrid_policy` on a fixed layout (``None`` otherwise)."""
    if not _fixed(env):
        return None

    def to_observation(obs: Any) -> dict[str, Any]:
        return {"observation": obs, "agent_position": minigrid_position(env)}

    return is_optimal_minigrid_policy(step_fn(to_observation), env)


def _register_minigrid_ids() -> None:
    import minigrid  # noqa: F401  (registers MiniGrid's ids)


MINIGRID = register_adapter(
    TaskAdapter(
        "minigrid",
        detects=_is_minigrid,
        position=minigrid_position,
        optimality=minigrid_optimality,
        id_prefixes=("MiniGrid-", "BabyAI-"),
        register_ids=_register_minigrid_ids,
        class_modules=("minigrid.wrappers", "sb3_hacl.envs.minigrid"),
    )
)


def register_minigrid_tasks() -> None:
    """
    Register ``HACL/MiniGrid-<name>-v<version>`` for each of :data:`MINIGRID_TASKS`, and the
    deprecated aliases of :data:`DEPRECATED_MINIGRID_IDS` (idempotent; MiniGrid loads on ``make``).
    """
    from gymnasium.envs.registration import register, registry

    for name, (_, _, _, version) in MINIGRID_TASKS.items():
        env_id = f"HACL/MiniGrid-{name}-v{version}"
        if env_id not in registry:
            register(id=env_id, entry_point="sb3_hacl.envs.minigrid:make_minigrid_task", kwargs={"name": name})
    for env_id, name in DEPRECATED_MINIGRID_IDS.items():
        if env_id not in registry:
            register(id=env_id, entry_point="sb3_hacl.envs.minigrid:make_deprecated_minigrid_task", kwargs={"name": name})


def make_deprecated_minigrid_task(name: str, **kwargs: Any) -> gym.Env:
    """
    A deprecated id's env, the same as before, with a ``DeprecationWarning`` that names the id to use
    (gymnasium also says the id is out of date where a newer version exists).
    """
    import warnings

    old = next(env_id for env_id, task in DEPRECATED_MINIGRID_IDS.items() if task == name)
    warnings.warn(
        f"{old} is deprecated: it makes HACL/MiniGrid-{name}-v0 (6 rooms of at most 5 cells, what MiniGrid's "
        f"MiniGrid-MultiRoom-N4-S5-v0 made); MiniGrid's current 4-room task is HACL/MiniGrid-MultiRoom-N4-S5-v1",
        DeprecationWarning,
        stacklevel=2,
    )
    return make_minigrid_task(name, **kwargs)


register_minigrid_tasks()

__all__ = [
    "CARRY_OFFSET",
    "DEPRECATED_MINIGRID_IDS",
    "MINIGRID",
    "MINIGRID_TASKS",
    "FixedLayout",
    "NavigationObservation",
    "is_optimal_minigrid_policy",
    "make_deprecated_minigrid_task",
    "make_minigrid_task",
    "minigrid_optimality",
    "minigrid_position",
    "minigrid_shortest_path",
    "register_minigrid_tasks",
]
