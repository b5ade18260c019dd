"""
The user's own env wrappers, named so that a run can be saved and rebuilt: each is a class
(or ``"module:Class"``) with keyword arguments, applied in order to the task env before HACL's
own wrappers. On the CLI: ``--wrapper module:Class[:kwargs-json]``, repeatable.
"""

from __future__ import annotations

import json
import pkgutil
from collections.abc import Iterable, Sequence
from typing import Any, NamedTuple, Optional, Union

import gymnasium as gym

from sb3_hacl.save_util import class_name, resolve_class


class ResolvedWrapper(NamedTuple):
    """A wrapper read from a file and resolved: the name it was saved under, its class, its kwargs."""

    name: str
    cls: type
    kwargs: dict[str, Any]


#: a wrapper as the caller gives it: a class, ``"module:Class"``, or either with its keyword arguments
WrapperLike = Union[type, str, tuple[Union[type, str], dict[str, Any]], dict[str, Any], ResolvedWrapper]


def parse_wrapper(text: str) -> dict[str, Any]:
    """
    ``"module:Class"`` or ``"module:Class:{json kwargs}"`` as a wrapper spec
    ``{"class": "module:Class", "kwargs": {...}}`` (the class is not imported here).

    :raises ValueError: naming the text, for a missing class or kwargs that are not a JSON object
    """
    module, sep, rest = text.partition(":")
    name, sep2, kwargs_text = rest.partition(":")
    if not module or not sep or not name:
        raise ValueError(f"--wrapper expects module:Class[:kwargs-json], got {text!r}")
    kwargs: Any = {}
    if sep2:
        try:
            kwargs = json.loads(kwargs_text)
        except json.JSONDecodeError as error:
            raise ValueError(f"--wrapper {text!r}: its kwargs are not JSON: {error}") from None
        if not isinstance(kwargs, dict):
            raise ValueError(f"--wrapper {text!r}: its kwargs must be a JSON object, got {kwargs!r}")
    return {"class": f"{module}:{name}", "kwargs": kwargs}


def wrapper_specs(wrappers: Optional[Sequence[WrapperLike]]) -> list[dict[str, Any]]:
    """The wrappers as JSON specs ``{"class": "module:Class", "kwargs": {...}}``, in order."""
    specs = []
    for index, wrapper in enumerate(wrappers or ()):
        if isinstance(wrapper, ResolvedWrapper):  # keeps the name it was saved under
            specs.append({"class": wrapper.name, "kwargs": dict(wrapper.kwargs)})
            continue
        if isinstance(wrapper, dict):
            cls, kwargs = wrapper.get("class"), wrapper.get("kwargs", {})
        elif isinstance(wrapper, tuple):
            cls, kwargs = wrapper
        else:
            cls, kwargs = wrapper, {}
        name = class_name(cls) if isinstance(cls, type) else cls
        if not isinstance(name, str) or ":" not in name or not isinstance(kwargs, dict):
            raise ValueError(f"env_wrappers[{index}] must be a class or 'module:Class' with a kwargs dict, got {wrapper!r}")
        specs.append({"class": name, "kwargs": dict(kwargs)})
    return specs


def given_wrappers(wrappers: Optional[Sequence[WrapperLike]]) -> list[tuple[type, dict[str, Any]]]:
    """
    The classes of wrappers the caller gave: classes as they are, names imported (the caller's
    own choice, as a YAML config names one), resolved ones as resolved.
    """
    specs = wrapper_specs(wrappers)
    resolved = []
    for wrapper, spec in zip(wrappers or (), specs, strict=True):
        cls = wrapper.cls if isinstance(wrapper, ResolvedWrapper) else wrapper[0] if isinstance(wrapper, tuple) else wrapper
        if isinstance(cls, type):
            if not issubclass(cls, gym.Wrapper):
                raise ValueError(f"env wrapper {spec['class']!r} is not a gymnasium.Wrapper subclass")
            resolved.append((cls, dict(spec["kwargs"])))
        else:
            resolved.extend(resolve_wrappers([spec]))
    return resolved


def resolve_wrappers(
    specs: Sequence[dict[str, Any]], trust: bool = True, custom_classes: Iterable[type] = (), path: object = None
) -> list[tuple[type, dict[str, Any]]]:
    """
    The wrapper classes of ``specs``. Given by the caller (``trust=True``), any importable class
    is taken; read from a file, only the known ones (gymnasium's, MiniGrid's, SB3's) and
    ``custom_classes`` are, unless ``trust``.

    :raises ValueError: for a name that does not resolve, or a class that is not a gymnasium wrapper
    """
    resolved = []
    for spec in specs:
        name = spec["class"]
        if trust:
            try:
                cls = pkgutil.resolve_name(name)
            except (ImportError, AttributeError, ValueError) as error:
                raise ValueError(f"env wrapper {name!r} cannot be imported: {error}") from None
        else:
            cls = resolve_class(name, "env wrapper", custom_classes, False, path)
            if cls in _side_effect_wrappers() and cls not in tuple(custom_classes):
                raise ValueError(
                    f"{path}: env wrapper {name!r} writes files or opens windows where its arguments say; a file may "
                    "not ask for it: pass it in custom_classes, or trust=True (--trust)"
                )
        if not (isinstance(cls, type) and issubclass(cls, gym.Wrapper)):
            raise ValueError(f"env wrapper {name!r} is not a gymnasium.Wrapper subclass")
        resolved.append((cls, dict(spec.get("kwargs", {}))))
    return resolved


def _side_effect_wrappers() -> tuple[type, ...]:
    """gymnasium's wrappers that act outside the env (video files, a window): named by a file, refused."""
    from gymnasium.wrappers import HumanRendering, RecordVideo

    return (RecordVideo, HumanRendering)


def apply_wrappers(env: gym.Env, wrappers: Sequence[tuple[type, dict[str, Any]]]) -> gym.Env:
    """Wrap ``env`` with each ``(class, kwargs)`` in order; a failing wrapper is named."""
    for cls, kwargs in wrappers:
        try:
            env = cls(env, **kwargs)
        except TypeError as error:
            raise ValueError(f"env wrapper {class_name(cls)}(**{kwargs}) failed: {error}") from None
    return env


class WrappedTask:
    """A picklable task factory: ``gym.make(env_id, **env_kwargs)`` and the user's wrappers."""

    def __init__(self, env_id: str, env_kwargs: dict[str, Any], wrappers: Sequence[tuple[type, dict[str, Any]]]) -> None:
        self.env_id, self.env_kwargs, self.wrappers = env_id, dict(env_kwargs), list(wrappers)

    def __call__(self) -> gym.Env:
        from sb3_hacl.envs import make_task_env

        return apply_wrappers(make_task_env(self.env_id, **self.env_kwargs), self.wrappers)
