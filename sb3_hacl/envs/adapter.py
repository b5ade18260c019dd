"""
Task adapters: what a task family adds to HACL's generic stack, in one registered description.

The generic modules (the wrappers, the callback, the saved agent, the rl-zoo3 wrapper, the
``delta`` tool) name no task. They ask :func:`adapter_for` which family an env belongs to and use
what its :class:`TaskAdapter` gives: where the agent is, the wrappers the family needs around the
``Monitor`` and under random walks, the executor's view of the task, and the picture to draw the
graph over. A wrapper of the family reports per-game metrics as a dict in
``info["hacl_metrics"]`` (:data:`METRICS_KEY`) at the end of a real episode; the callback logs
each, averaged over the last 100 episodes, as ``hacl/<name>``.

The shipped adapters live beside their tasks: ``native`` (:mod:`sb3_hacl.envs.native`, any env
with an ``agent_position()`` method), ``minigrid`` (:mod:`sb3_hacl.envs.minigrid`) and
``montezuma`` (:mod:`sb3_hacl.envs.montezuma`). A new task family is one file that calls
:func:`register_adapter`::

    register_adapter(TaskAdapter("my-family", detects=lambda env: hasattr(env.unwrapped, "robot"),
                                 position=lambda env: env.unwrapped.robot.xy.copy()))
"""

from __future__ import annotations

from collections.abc import Callable, Hashable
from dataclasses import dataclass
from typing import Any, Optional

import gymnasium as gym
import numpy as np

#: how the state graph sees where the agent is: ``env -> 1-d float array``
PositionFn = Callable[[gym.Env], np.ndarray]
#: a wrapper factory, ``env -> wrapped env``
EnvFn = Callable[[gym.Env], gym.Env]
#: the saved agent's rebuild of an executor view: ``(raw observation, subgoal point or None, agent position) -> view``
SavedView = Callable[[np.ndarray, Optional[np.ndarray], np.ndarray], np.ndarray]

#: a policy's stepping-function factory: ``to_observation -> ((observation, state) -> (action, state))``
#: (:meth:`~sb3_hacl.agent.HierarchicalAgent.step_fn`)
StepFnFactory = Callable[[Callable[[Any], Any]], Callable[[Any, Hashable], tuple[int, Hashable]]]

#: ``info`` key of a family's per-episode metrics (a dict of name -> number), logged as ``hacl/<name>``
METRICS_KEY = "hacl_metrics"


@dataclass(frozen=True)
class TaskAdapter:
    """
    What one task family adds to the generic HACL stack. Only ``name``, ``detects`` and
    ``position`` are required.

    :param name: the family's name; also the ``position_fn`` name that selects its position function
    :param detects: whether an env (usually wrapped; look at ``env.unwrapped``) belongs to the family
    :param position: the agent's position (the graph's space)
    :param locator: for envs the family fully controls: ``env -> callable()`` bound once that
        returns a finite 1-d float array without checks (the per-step fast path), or ``None``
    :param task_wrappers: wrappers put on a training env right above its ``Monitor``, below the
        position wrapper (e.g. a lost life ends the episode)
    :param walk_wrappers: wrappers put on the env that random walks run on (below any ``Monitor``)
    :param executor_view: for the Dict observation layout: wraps the option wrapper in the
        executor's view of the task; the wrapper's ``executor_view_name`` attribute must be ``name``
    :param saved_view: the same view rebuilt by a saved :class:`~sb3_hacl.agent.HierarchicalAgent`
    :param background: ``env -> picture`` to draw the state graph over (an image, or an image and
        its ``imshow`` extent), or ``None``
    :param optimality: ``(step_fn, env) -> result or None``: the exact optimality check of a
        trained agent (the benchmark's solved check) on a task of the family that has one, where
        ``step_fn`` is the policy's :meth:`~sb3_hacl.agent.HierarchicalAgent.step_fn` and the
        result has ``.optimal`` (:class:`~sb3_hacl.envs.OptimalityResult`)
    :param id_prefixes: the gymnasium ids of the family's own package start with one of these
        (``"MiniGrid-"``): :func:`register_family_ids` calls ``register_ids`` for such an id
    :param register_ids: registers the family package's ids with gymnasium (imports the package,
        a fixed one the family names, never a name read from a file)
    :param class_modules: modules whose classes (the family's wrappers) a saved file may name
        without ``trust`` (:func:`~sb3_hacl.save_util.known_classes`); fixed names, imported only
        when a file is read, and skipped where not installed
    :param vec_env: the vectorised env the ``HACL`` facade's ``vec_env="auto"`` picks for the
        family's ids: ``"subproc"`` where the task's own step dominates (an emulator), else ``"dummy"``
    """

    name: str
    detects: Callable[[gym.Env], bool]
    position: PositionFn
    locator: Optional[Callable[[gym.Env], Optional[Callable[[], np.ndarray]]]] = None
    task_wrappers: Optional[EnvFn] = None
    walk_wrappers: Optional[EnvFn] = None
    executor_view: Optional[EnvFn] = None
    saved_view: Optional[SavedView] = None
    background: Optional[Callable[[gym.Env], Any]] = None
    optimality: Optional[Callable[[StepFnFactory, gym.Env], Any]] = None
    id_prefixes: tuple[str, ...] = ()
    register_ids: Optional[Callable[[], None]] = None
    class_modules: tuple[str, ...] = ()
    vec_env: str = "dummy"

    def __post_init__(self) -> None:
        if self.vec_env not in ("dummy", "subproc"):
            raise ValueError(f"TaskAdapter {self.name!r}: vec_env must be 'dummy' or 'subproc', got {self.vec_env!r}")

    def wrap_task(self, env: gym.Env) -> gym.Env:
        """``env`` with the family's task wrappers (itself if it has none)."""
        return env if self.task_wrappers is None else self.task_wrappers(env)

    def wrap_walk(self, env: gym.Env) -> gym.Env:
        """``env`` with the family's random-walk wrappers (itself if it has none)."""
        return env if self.walk_wrappers is None else self.walk_wrappers(env)


_ADAPTERS: dict[str, TaskAdapter] = {}


def register_adapter(adapter: TaskAdapter, override: bool = False) -> TaskAdapter:
    """
    Register a task family. :func:`adapter_for` asks the most recently registered adapter first,
    so a family of your own takes precedence over a shipped one that would also detect its envs.

    :param adapter: the family's description
    :param override: replace an adapter registered under the same name
    :raises ValueError: for a name already registered (without ``override``)
    """
    if not isinstance(adapter, TaskAdapter):
        raise TypeError(f"register_adapter needs a TaskAdapter, got {type(adapter).__name__}")
    if adapter.name in _ADAPTERS and not override:
        raise ValueError(f"a task adapter named {adapter.name!r} is registered already (pass override=True to replace it)")
    _ADAPTERS.pop(adapter.name, None)
    _ADAPTERS[adapter.name] = adapter
    return adapter


def unregister_adapter(name: str) -> TaskAdapter:
    """Remove the adapter registered as ``name`` and return it.

    :raises ValueError: naming the registered ones, for an unknown name
    """
    adapter = get_adapter(name)
    del _ADAPTERS[name]
    return adapter


def registered_adapters() -> tuple[str, ...]:
    """The registered families' names, in the order :func:`adapter_for` asks them."""
    return tuple(reversed(_ADAPTERS))


def get_adapter(name: str) -> TaskAdapter:
    """The adapter registered as ``name``.

    :raises ValueError: naming the registered ones, for an unknown name
    """
    try:
        return _ADAPTERS[name]
    except KeyError:
        raise ValueError(f"no task adapter named {name!r}; registered: {', '.join(registered_adapters())}") from None


def family_class_modules() -> tuple[str, ...]:
    """Every registered family's :attr:`TaskAdapter.class_modules`, in registration order."""
    return tuple(module for adapter in _ADAPTERS.values() for module in adapter.class_modules)


def adapter_for_id(env_id: str) -> Optional[TaskAdapter]:
    """The family whose ``id_prefixes`` ``env_id`` starts with (the latest registered), or ``None``."""
    for name in registered_adapters():
        adapter = _ADAPTERS[name]
        if adapter.id_prefixes and env_id.startswith(adapter.id_prefixes):
            return adapter
    return None


def register_family_ids(env_id: str) -> None:
    """
    Before ``gym.make(env_id)``: let the family whose ids start as ``env_id`` does register them
    (MiniGrid registers its ids only when ``minigrid`` is imported, ALE's only through ``ale_py``).
    An id of no family is left to gymnasium.
    """
    adapter = adapter_for_id(env_id)
    if adapter is not None and adapter.register_ids is not None:
        adapter.register_ids()


def adapter_for(env: gym.Env) -> Optional[TaskAdapter]:
    """The family ``env`` belongs to (the latest registered adapter that detects it), or ``None``."""
    for name in registered_adapters():
        adapter = _ADAPTERS[name]
        if adapter.detects(env):
            return adapter
    return None


__all__ = [
    "METRICS_KEY",
    "EnvFn",
    "PositionFn",
    "SavedView",
    "StepFnFactory",
    "TaskAdapter",
    "adapter_for",
    "adapter_for_id",
    "family_class_modules",
    "get_adapter",
    "register_adapter",
    "register_family_ids",
    "registered_adapters",
    "unregister_adapter",
]
