"""
Agent position functions: how the state graph sees where the agent is.

A position function takes a (possibly wrapped) gymnasium env and returns the agent's current
position as a 1-d float array; the graph measures Euclidean distances between positions. Each
task family's function comes with its task adapter (:mod:`sb3_hacl.envs.adapter`):

- ``"native"``: ``env.unwrapped.agent_position()``, the paper's tasks (:mod:`sb3_hacl.envs.native`);
- ``"minigrid"``: ``env.unwrapped.agent_pos`` (:mod:`sb3_hacl.envs.minigrid`);
- ``"montezuma"``: Panama Joe's global position from RAM (:mod:`sb3_hacl.envs.montezuma`);
- the name of any adapter you register, or a ``"module:function"`` path, or a callable.
"""

from __future__ import annotations

import pkgutil
from typing import Optional, Union

import gymnasium as gym

from sb3_hacl.envs.adapter import PositionFn, adapter_for, get_adapter, registered_adapters


def resolve_position_fn(env: gym.Env, position_fn: Union[str, PositionFn, None] = None) -> PositionFn:
    """
    Pick the position function for ``env``.

    :param env: the env whose agent is to be located
    :param position_fn: a callable, a task adapter's name (``"native"``, ``"minigrid"``,
        ``"montezuma"``, ...), a ``"module:function"`` path, or ``None`` to detect it from the env
    :raises ValueError: if no position function fits; pass one explicitly then
    """
    if callable(position_fn):
        return position_fn
    if isinstance(position_fn, str):
        if position_fn in registered_adapters():
            return get_adapter(position_fn).position
        if ":" in position_fn:  # "package.module:function", as YAML configs name it
            return _import_position_fn(position_fn)
        raise ValueError(
            f"position_fn must be a callable, one of {sorted(registered_adapters())} or 'module:function', got {position_fn!r}"
        )
    if position_fn is not None:
        raise TypeError(f"position_fn must be None, a name or a callable, got {type(position_fn).__name__}")
    adapter = adapter_for(env)
    if adapter is None:
        raise ValueError(
            f"cannot find the agent's position in {type(env.unwrapped).__name__}: HACL needs one. "
            "Pass position_fn=callable(env) -> np.ndarray, give the env an agent_position() method, "
            "or register a TaskAdapter for its family (sb3_hacl.envs.adapter)."
        )
    return adapter.position


def position_fn_name(position_fn: Union[str, PositionFn, None]) -> Optional[str]:
    """
    ``position_fn`` as a picklable value for an env's spec: a name or ``None`` as given, a callable
    as ``"module:qualname"`` (how a YAML config names one; a lambda's cannot be imported back).
    """
    if position_fn is None or isinstance(position_fn, str):
        return position_fn
    return f"{getattr(position_fn, '__module__', '?')}:{getattr(position_fn, '__qualname__', type(position_fn).__name__)}"


def _import_position_fn(path: str) -> PositionFn:
    try:
        function = pkgutil.resolve_name(path)
    except (ImportError, AttributeError, ValueError) as error:
        raise ValueError(f"position_fn {path!r} cannot be imported: {error}") from None
    if not callable(function):
        raise ValueError(f"position_fn {path!r} is not callable")
    return function  # type: ignore[no-any-return]


__all__ = ["PositionFn", "position_fn_name", "resolve_position_fn"]
