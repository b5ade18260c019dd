"""
Pickle-free saving of an SB3 algorithm and its replay buffer.

SB3's own ``save`` writes every attribute it cannot put in JSON with cloudpickle, and its
``load`` unpickles them: loading such a file runs whatever code the file says. Here an
algorithm is saved as three parts that load without running anything:

- a JSON description of its attributes (numbers, strings, lists, dicts, spaces, SB3's schedules,
  classes *by name*),
- its arrays as ``.npz`` (read with ``allow_pickle=False``),
- its weights and optimizer states as a torch file (read with ``torch.load(weights_only=True)``).

A class named in a file resolves only through :func:`known_classes` (SB3's and sb3-contrib's
algorithms, policies, extractors, buffers, torch's activations and optimizers) or the classes the
caller passes as ``custom_classes``; nothing is imported by a name read from a file unless the
caller passes ``trust=True``. An attribute that has no pickle-free form (a lambda schedule, an
action-noise object) is listed as *unsaved*; loading then needs it in ``custom_objects``.
"""

from __future__ import annotations

import collections
import enum
import functools
import importlib
import io
import json
import math
import pickle  # only for the error torch.load(weights_only=True) raises on a bad file
import pkgutil
import zipfile
from collections.abc import Callable, Iterable
from typing import Any, Optional

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.utils import ConstantSchedule, FloatSchedule, LinearSchedule

from sb3_hacl.io_utils import loads_json, read_npz

#: modules whose classes a saved file may name (imported here, by this fixed list, never by a file)
KNOWN_MODULES = (
    "stable_baselines3",
    "stable_baselines3.common.policies",
    "stable_baselines3.common.torch_layers",
    "stable_baselines3.common.buffers",
    "stable_baselines3.common.noise",
    "stable_baselines3.common.type_aliases",
    "stable_baselines3.common.sb2_compat.rmsprop_tf_like",
    "stable_baselines3.her",
    "stable_baselines3.her.goal_selection_strategy",
    "stable_baselines3.dqn.policies",
    "stable_baselines3.sac.policies",
    "stable_baselines3.td3.policies",
    "torch.nn.modules.activation",
    "torch.optim",
    "sb3_contrib",
    "sb3_contrib.common.recurrent.type_aliases",
    "sb3_contrib.common.maskable.policies",
    "sb3_contrib.common.recurrent.policies",
    "gymnasium.wrappers",
)


def describe_space(space: Any) -> str:
    """A space in a few words: its kind, shape and dtype (a Box's bounds can fill a screen)."""
    if hasattr(space, "spaces") and isinstance(space.spaces, dict):
        return "Dict(" + ", ".join(f"{key}: {describe_space(sub)}" for key, sub in space.spaces.items()) + ")"
    if type(space).__name__ == "Discrete":
        return f"Discrete({space.n})"
    return f"{type(space).__name__}(shape={getattr(space, 'shape', None)}, dtype={getattr(space, 'dtype', None)})"


#: the packages whose classes in :data:`KNOWN_MODULES` are known (not what those modules import from
#: elsewhere); a task family's :attr:`~sb3_hacl.envs.TaskAdapter.class_modules` add their own packages
KNOWN_PACKAGES = ("stable_baselines3", "sb3_contrib", "torch", "gymnasium", "sb3_hacl")


def space_mismatch(first: BaseAlgorithm, second: BaseAlgorithm) -> Optional[tuple[str, str, str]]:
    """
    The first space two algorithms differ in: ``("observation space" | "action space", first's,
    second's)``, each described by :func:`describe_space`; ``None`` if both match.
    """
    for what in ("observation_space", "action_space"):
        ours, theirs = getattr(first, what), getattr(second, what)
        if ours != theirs:
            return what.replace("_", " "), describe_space(ours), describe_space(theirs)
    return None


def class_name(cls: type) -> str:
    """``"module:QualName"``, how a saved file names a class."""
    return f"{cls.__module__}:{cls.__qualname__}"


def known_classes() -> dict[str, type]:
    """
    The classes a file may name without ``trust``: those of :data:`KNOWN_MODULES` and of the
    registered task families' ``class_modules`` (each only where installed), and each known
    algorithm's policy classes.
    """
    from sb3_hacl.envs.adapter import family_class_modules

    return _known_classes((*KNOWN_MODULES, *family_class_modules()))


@functools.lru_cache(maxsize=4)
def _known_classes(module_names: tuple[str, ...]) -> dict[str, type]:
    packages = {*KNOWN_PACKAGES, *(name.split(".")[0] for name in module_names)}
    found: dict[str, type] = {}
    for module_name in module_names:
        try:
            module = importlib.import_module(module_name)
        except ImportError:  # sb3-contrib is optional
            continue
        public = set(getattr(module, "__all__", ()))
        for attribute in [*public, *vars(module)]:  # __all__: lazily loaded names too
            try:
                value = getattr(module, attribute)
            except Exception:  # a lazy name whose optional dependency is missing or broken
                continue
            if not isinstance(value, type):
                continue
            if value.__module__.split(".")[0] in packages:
                found[class_name(value)] = value
            if attribute in public or value.__module__.split(".")[0] in packages:
                # the public path too (gymnasium.wrappers:TimeLimit), whatever the process put there
                # (rl_zoo3 replaces gymnasium.wrappers.TimeLimit with its own subclass)
                found[f"{module_name}:{attribute}"] = value
    for cls in list(found.values()):
        if isinstance(cls, type) and issubclass(cls, BaseAlgorithm):
            for policy in getattr(cls, "policy_aliases", {}).values():
                found[class_name(policy)] = policy
    return found


def resolve_class(name: str, what: str, custom_classes: Iterable[type] = (), trust: bool = False, path: object = None) -> type:
    """
    The class a saved file names.

    :param name: ``"module:QualName"``
    :param what: what it is, for the error
    :param custom_classes: classes the caller allows besides :func:`known_classes`
    :param trust: import any module the name says (runs that module's code)
    :param path: the file, for the error
    :raises ValueError: if it is neither known nor allowed, or (with ``trust``) does not import
    """
    allowed = {**known_classes(), **{class_name(cls): cls for cls in custom_classes}}
    if name in allowed:
        return allowed[name]
    where = f"{path}: " if path is not None else ""
    if not trust:
        raise ValueError(
            f"{where}{what} {name!r} is not a known class (of SB3, sb3-contrib, torch, gymnasium, MiniGrid or sb3-hacl); "
            "pass it in custom_classes "
            "(or trust=True / --trust to import the module the file names, which runs its code)"
        )
    try:
        value = pkgutil.resolve_name(name)
    except (ImportError, AttributeError, ValueError) as error:
        raise ValueError(f"{where}{what} {name!r} cannot be imported: {error}") from None
    if not isinstance(value, type):
        raise ValueError(f"{where}{what} {name!r} is not a class")
    return value


#: the named tuples and enums a file may rebuild without ``trust``: pure values, whose
#: construction runs no code of consequence (never an algorithm, env or wrapper)
VALUE_TYPES = (
    "stable_baselines3.common.type_aliases:TrainFreq",
    "stable_baselines3.common.type_aliases:TrainFrequencyUnit",
    "stable_baselines3.her.goal_selection_strategy:GoalSelectionStrategy",
    "sb3_contrib.common.recurrent.type_aliases:RNNStates",
)


@functools.lru_cache(maxsize=1)
def _field_bases() -> dict[str, tuple[type, ...]]:
    """What each attribute that names a class may name (SB3 builds these classes in ``_setup_model``)."""
    from stable_baselines3.common.buffers import BaseBuffer, RolloutBuffer
    from stable_baselines3.common.policies import BasePolicy
    from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

    return {
        "policy_class": (BasePolicy,),
        "replay_buffer_class": (ReplayBuffer,),
        "rollout_buffer_class": (RolloutBuffer,),
        "features_extractor_class": (BaseFeaturesExtractor,),
        "activation_fn": (torch.nn.Module,),
        "optimizer_class": (torch.optim.Optimizer,),
        # any other place: only the kinds of class SB3's settings hold, never an algorithm or env
        "": (BasePolicy, BaseFeaturesExtractor, BaseBuffer, torch.nn.Module, torch.optim.Optimizer),
    }


#: numpy scalar kinds a file may hold: booleans, integers, reals, complex numbers
_NUMBER_KINDS = "biufc"


class _Unsaveable(TypeError):
    """A value with no pickle-free form."""


class _Encoder:
    """JSON for an algorithm's attributes; arrays and tensors go to side tables, referenced by key."""

    def __init__(self, custom_classes: Iterable[type] = ()) -> None:
        self.arrays: dict[str, np.ndarray] = {}
        self.tensors: dict[str, torch.Tensor] = {}
        self.classes = {cls: class_name(cls) for cls in (*known_classes().values(), *custom_classes)}

    def encode(self, value: Any) -> Any:  # noqa: C901 - one branch per kind of value
        if value is None or (isinstance(value, (bool, int, float, str)) and not isinstance(value, enum.Enum)):
            return value
        if isinstance(value, np.generic):
            return {"__numpy__": value.item(), "dtype": str(value.dtype)}
        if isinstance(value, np.ndarray):
            if value.dtype == object:
                raise _Unsaveable("an object array")
            key = f"a{len(self.arrays)}"
            self.arrays[key] = value
            return {"__array__": key}
        if isinstance(value, torch.Tensor):
            key = f"t{len(self.tensors)}"
            self.tensors[key] = value.detach().cpu()
            return {"__tensor__": key}
        if isinstance(value, spaces.Space):
            return {"__space__": self._space(value)}
        if isinstance(value, type):
            if value not in self.classes:
                raise _Unsaveable(f"the class {class_name(value)} (pass it in custom_classes)")
            return {"__class__": self.classes[value]}
        if isinstance(value, enum.Enum):
            return {"__enum__": self.encode(type(value)), "value": self.encode(value.value)}
        if isinstance(value, (FloatSchedule, ConstantSchedule, LinearSchedule)):
            return {"__schedule__": type(value).__name__, "fields": self.encode(dict(vars(value)))}
        if isinstance(value, tuple) and hasattr(value, "_fields"):  # a NamedTuple (TrainFreq, RNNStates)
            return {"__namedtuple__": self.encode(type(value)), "values": [self.encode(item) for item in value]}
        if isinstance(value, tuple):
            return {"__tuple__": [self.encode(item) for item in value]}
        if isinstance(value, collections.deque):
            return {"__deque__": [self.encode(item) for item in value], "maxlen": value.maxlen}
        if isinstance(value, list):
            return [self.encode(item) for item in value]
        if isinstance(value, dict):
            if not all(isinstance(key, str) and not key.startswith("__") for key in value):
                raise _Unsaveable("a dict whose keys are not plain strings")
            return {key: self.encode(item) for key, item in value.items()}
        raise _Unsaveable(f"a {type(value).__module__}.{type(value).__qualname__}")

    def _space(self, space: spaces.Space) -> dict[str, Any]:
        return space_to_json(space, self.encode)


class _Decoder:
    """
    The inverse of :class:`_Encoder`, which builds data only: classes resolve through
    :func:`resolve_class` and must be of the kind their field holds (:func:`_field_bases`);
    named tuples and enums only of :data:`VALUE_TYPES` (or the caller's ``custom_classes``).
    """

    def __init__(
        self,
        arrays: dict[str, np.ndarray],
        tensors: dict[str, torch.Tensor],
        custom_classes: Iterable[type],
        trust: bool,
        path: object,
    ) -> None:
        self.arrays, self.tensors = arrays, tensors
        self.custom_classes, self.trust, self.path = tuple(custom_classes), trust, path

    def decode(self, value: Any, field: str = "") -> Any:  # noqa: C901 - one branch per kind of value
        if isinstance(value, list):
            return [self.decode(item, field) for item in value]
        if not isinstance(value, dict):
            return value
        if "__numpy__" in value:
            return self._dtype(value["dtype"], field).type(value["__numpy__"])
        if "__array__" in value:
            return self._lookup(self.arrays, value["__array__"], "array")
        if "__tensor__" in value:
            return self._lookup(self.tensors, value["__tensor__"], "tensor")
        if "__space__" in value:
            return self._space(value["__space__"])
        if "__class__" in value:
            return self._class(value["__class__"], field)
        if "__enum__" in value:
            enum_class = self._value_type(value["__enum__"], field)
            if not issubclass(enum_class, enum.Enum):
                what = field or "attribute"
                raise ValueError(f"{self.path}: the executor's {what} names {class_name(enum_class)} as an enum")
            return enum_class(self.decode(value["value"], field))
        if "__schedule__" in value:
            return self._schedule(value["__schedule__"], self.decode(value["fields"], field))
        if "__namedtuple__" in value:
            tuple_class = self._value_type(value["__namedtuple__"], field)
            items = self.decode(value["values"], field)
            fields = getattr(tuple_class, "_fields", None)
            if not (issubclass(tuple_class, tuple) and isinstance(fields, tuple)) or len(items) != len(fields):
                raise ValueError(f"{self.path}: the executor's {field or 'attribute'} is not a {class_name(tuple_class)}")
            return tuple_class(*items)
        if "__tuple__" in value:
            return tuple(self.decode(item, field) for item in value["__tuple__"])
        if "__deque__" in value:
            maxlen = value.get("maxlen")
            if maxlen is not None and (isinstance(maxlen, bool) or not isinstance(maxlen, int) or maxlen < 0):
                raise ValueError(f"{self.path}: the executor's {field or 'attribute'} has a deque maxlen {maxlen!r}")
            return collections.deque(self.decode(value["__deque__"], field), maxlen=maxlen)
        return {key: self.decode(item, key) for key, item in value.items()}

    def _class(self, name: Any, field: str) -> type:
        """A class the file names, of the kind its field may hold."""
        cls = resolve_class(str(name), "class", self.custom_classes, self.trust, self.path)
        bases = _field_bases().get(field, _field_bases()[""])
        if not issubclass(cls, bases) and not self.trust:
            kinds = " or ".join(base.__name__ for base in bases)
            raise ValueError(f"{self.path}: the executor's {field or 'attribute'} names {name!r}, which is not a {kinds}")
        return cls

    def _value_type(self, value: Any, field: str) -> type:
        """The class of a named tuple or enum: only pure values, never something with side effects."""
        name = value.get("__class__") if isinstance(value, dict) else None
        cls = resolve_class(str(name), "class", self.custom_classes, self.trust, self.path)
        if not (name in VALUE_TYPES or cls in self.custom_classes or self.trust):
            raise ValueError(
                f"{self.path}: the executor's {field or 'attribute'} asks to build a {name!r}; a file may build "
                "only SB3's value types (TrainFreq, RNNStates, their enums), or classes passed in custom_classes"
            )
        return cls

    def _dtype(self, name: Any, field: str) -> np.dtype:
        dtype = np.dtype(str(name))
        if dtype.kind not in _NUMBER_KINDS:
            raise ValueError(f"{self.path}: the executor's {field or 'attribute'} has a numpy scalar of dtype {dtype}")
        return dtype

    def _lookup(self, table: dict[str, Any], key: str, what: str) -> Any:
        if key not in table:
            raise ValueError(f"{self.path}: the executor's {what} {key!r} is missing")
        return table[key]

    def _schedule(self, kind: str, fields: dict[str, Any]) -> Any:
        if kind == "ConstantSchedule":
            return ConstantSchedule(fields["val"])
        if kind == "LinearSchedule":
            return LinearSchedule(fields["start"], fields["end"], fields["end_fraction"])
        if kind == "FloatSchedule":
            return FloatSchedule(fields["value_schedule"])
        raise ValueError(f"{self.path}: unknown schedule {kind!r}")

    def _space(self, value: dict[str, Any]) -> spaces.Space:
        return space_from_json(value, self.decode, self.path)


def space_to_json(
    space: spaces.Space, encode: Callable[[Any], Any] = lambda array: np.asarray(array).tolist()
) -> dict[str, Any]:
    """
    A space as JSON, ``{"type": "Box", ...}``: the one space codec of the package's files (the
    executor's parts, the policy file, the checkpoint), read back by :func:`space_from_json`.

    :param encode: turns a bound, ``nvec``, ``start`` or ``n`` into JSON (default: nested lists)
    :raises TypeError: for a kind of space no file holds (``Text``, ``Graph``, ...)
    """
    if isinstance(space, spaces.Box):
        return {"type": "Box", "low": encode(space.low), "high": encode(space.high), "dtype": str(space.dtype)}
    if isinstance(space, spaces.Discrete):
        return {"type": "Discrete", "n": int(space.n), "start": int(space.start)}
    if isinstance(space, spaces.MultiDiscrete):
        return {"type": "MultiDiscrete", "nvec": encode(space.nvec), "start": encode(space.start)}
    if isinstance(space, spaces.MultiBinary):
        return {"type": "MultiBinary", "n": encode(space.n)}
    if isinstance(space, spaces.Dict):
        return {"type": "Dict", "spaces": [[key, space_to_json(sub, encode)] for key, sub in space.spaces.items()]}
    if isinstance(space, spaces.Tuple):
        return {"type": "Tuple", "spaces": [space_to_json(sub, encode) for sub in space.spaces]}
    raise _Unsaveable(f"the space {space}")


def space_from_json(value: Any, decode: Callable[[Any], Any] = lambda item: item, path: object = None) -> spaces.Space:
    """
    A space as :class:`_Encoder` (or the policy file) writes it: ``{"type": "Box", ...}``.

    :param decode: turns a saved bound or ``nvec`` into an array (an ``{"__array__": key}`` entry)
    :param path: the file, for the error
    :raises ValueError: naming the file, for an unknown kind, bad numbers or a dtype that is not numeric
    """
    kind = value.get("type") if isinstance(value, dict) else None
    try:
        if kind == "Box":
            dtype = np.dtype(str(value["dtype"]))
            if dtype.kind not in _NUMBER_KINDS:
                raise ValueError(f"its dtype {dtype} is not numeric")
            return spaces.Box(np.asarray(decode(value["low"])), np.asarray(decode(value["high"])), dtype=dtype)
        if kind == "Discrete":
            return spaces.Discrete(_count(value["n"], "n"), start=int(value.get("start", 0)))
        if kind == "MultiDiscrete":
            start = value.get("start")
            nvec = np.asarray(decode(value["nvec"]))
            if nvec.size == 0 or nvec.dtype.kind not in "iu" or np.any(nvec < 1):
                raise ValueError(f"its nvec must be integers >= 1, got {nvec.tolist()!r}")
            return spaces.MultiDiscrete(nvec, start=None if start is None else np.asarray(decode(start)))
        if kind == "MultiBinary":
            n = decode(value["n"])
            sizes = _count(n, "n") if np.ndim(n) == 0 else [_count(item, "n") for item in np.asarray(n).tolist()]
            return spaces.MultiBinary(sizes)
        if kind == "Dict":
            return spaces.Dict({str(key): space_from_json(sub, decode, path) for key, sub in value["spaces"]})
        if kind == "Tuple":
            subs = [sub[1] if isinstance(sub, list) else sub for sub in value["spaces"]]  # the policy file's [index, space]
            return spaces.Tuple([space_from_json(sub, decode, path) for sub in subs])
    except (KeyError, TypeError, ValueError, AssertionError, OverflowError) as error:
        raise ValueError(f"{path}: the saved {kind} space is invalid: {error}") from None
    raise ValueError(f"{path}: unknown observation or action space {value!r}")


def _count(value: Any, name: str) -> int:
    """A space's size: an integer >= 1 (gymnasium asserts it, without naming the file)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"its {name} must be an integer >= 1, got {value!r}")
    return int(value)


#: attributes ``_setup_model`` computes again from others (the schedules from their settings)
REBUILT = frozenset({"lr_schedule", "exploration_schedule", "batch_norm_stats", "batch_norm_stats_target"})

#: what reading a damaged JSON, npz or torch member raises (JSONDecodeError is a ValueError)
_READ_ERRORS = (KeyError, ValueError, OSError, EOFError, zipfile.BadZipFile)

EXECUTOR_FORMAT = "sb3-hacl/sb3-algorithm"
EXECUTOR_FORMAT_VERSION = 1


def algorithm_to_parts(model: BaseAlgorithm, custom_classes: Iterable[type] = ()) -> dict[str, bytes]:
    """
    ``model`` as the members of a pickle-free file: ``executor.json``, ``executor.npz`` and
    ``executor.pt`` (its state dicts and torch variables, as SB3's ``save`` takes them).

    :param custom_classes: classes the saved attributes may name besides :func:`known_classes`
    """
    encoder = _Encoder(custom_classes)
    excluded = set(model._excluded_save_params()) | REBUILT
    data: dict[str, Any] = {}
    unsaved: dict[str, str] = {}
    for name, value in vars(model).items():
        if name in excluded or isinstance(value, (torch.nn.Module, torch.optim.Optimizer)):
            continue  # networks and optimizers: rebuilt by _setup_model, their states are in the state dicts
        try:
            data[name] = encoder.encode(value)
        except _Unsaveable as error:
            unsaved[name] = str(error)
    state_dict_names, variable_names = model._get_torch_save_params()
    weights = {
        "state_dicts": {name: _attribute(model, name).state_dict() for name in state_dict_names},
        "variables": {name: _attribute(model, name) for name in variable_names},
        "tensors": encoder.tensors,
    }
    meta = {
        "format": EXECUTOR_FORMAT,
        "format_version": EXECUTOR_FORMAT_VERSION,
        "class": class_name(type(model)),
        "data": data,
        "unsaved": unsaved,
    }
    arrays, pt = io.BytesIO(), io.BytesIO()
    np.savez(arrays, **encoder.arrays)  # type: ignore[arg-type]
    torch.save(weights, pt)
    return {"executor.json": json.dumps(meta).encode("utf-8"), "executor.npz": arrays.getvalue(), "executor.pt": pt.getvalue()}


def algorithm_from_parts(
    parts: dict[str, bytes],
    path: object,
    device: str = "auto",
    env: Any = None,
    custom_objects: Optional[dict[str, Any]] = None,
    custom_classes: Iterable[type] = (),
    trust: bool = False,
) -> BaseAlgorithm:
    """
    Rebuild an algorithm from :func:`algorithm_to_parts`'s members, as SB3's ``load`` does, with
    no unpickling: ``torch.load(weights_only=True)``, ``np.load(allow_pickle=False)``.

    :param path: the file, for the errors
    :param env: the env to attach (needed to rebuild a ``HerReplayBuffer``; without one the
        model predicts but has no replay buffer)
    :param custom_objects: attributes to set instead of the saved ones (required for the unsaved ones)
    :raises ValueError: on a corrupt part, an unknown class, or an unsaved attribute not in ``custom_objects``
    """
    custom_objects = dict(custom_objects or {})
    try:
        meta = loads_json(parts["executor.json"], "executor.json")
        arrays = read_npz(parts["executor.npz"], "executor.npz")
        weights = torch.load(io.BytesIO(parts["executor.pt"]), weights_only=True, map_location="cpu")
    except (
        KeyError,
        ValueError,
        OSError,
        EOFError,
        RuntimeError,
        TypeError,
        MemoryError,
        pickle.UnpicklingError,
        zipfile.BadZipFile,
    ) as error:
        kind = "" if isinstance(error, ValueError) else f"{type(error).__name__}: "
        raise ValueError(f"{path}: the executor is not readable: {kind}{error}") from None
    if not isinstance(meta, dict) or meta.get("format") != EXECUTOR_FORMAT or not isinstance(weights, dict):
        found = meta.get("format") if isinstance(meta, dict) else None
        raise ValueError(f"{path}: the executor is not an sb3-hacl executor (format {found!r})")
    lacking = [key for key in ("class", "data") if key not in meta] + [key for key in ("state_dicts",) if key not in weights]
    if lacking or not isinstance(meta["data"], dict) or "policy_class" not in meta["data"]:
        raise ValueError(f"{path}: the executor's description is incomplete (it lacks {lacking or ['data.policy_class']})")
    unsaved = meta.get("unsaved", {})
    if not isinstance(unsaved, dict):
        raise ValueError(f"{path}: the executor's unsaved entry must be an object, got {type(unsaved).__name__}")
    missing = sorted(set(unsaved) - set(custom_objects))
    if missing:
        details = ", ".join(f"{name} ({unsaved[name]})" for name in missing)
        raise ValueError(f"{path}: the executor's {details} could not be saved without pickle; pass them in custom_objects")
    cls = resolve_class(str(meta["class"]), "executor class", custom_classes, trust, path)
    if not issubclass(cls, BaseAlgorithm):
        raise ValueError(f"{path}: executor class {meta['class']!r} is not an SB3 algorithm")
    _check_attribute_names(meta["data"], path)
    decoder = _Decoder(arrays, weights.get("tensors", {}), custom_classes, trust, path)
    try:
        data = {name: decoder.decode(value, name) for name, value in meta["data"].items()}
    except (KeyError, TypeError, AttributeError, ValueError, AssertionError, OverflowError) as error:
        message = str(error) if isinstance(error, ValueError) and str(error).startswith(f"{path}") else None
        raise ValueError(message or f"{path}: the executor's attributes are malformed: {error!r}") from None
    data.update(custom_objects)
    try:
        return _rebuild(cls, data, weights, device, env)
    except _REBUILD_ERRORS as error:
        raise ValueError(f"{path}: the executor cannot be rebuilt from its file: {type(error).__name__}: {error}") from None


#: what rebuilding an algorithm from bad attributes raises (a huge space: MemoryError)
_REBUILD_ERRORS = (KeyError, TypeError, ValueError, RuntimeError, AttributeError, AssertionError, MemoryError, OverflowError)

#: what SB3's ``load`` never takes from a file: the env, the networks and buffers it builds itself
_NOT_FROM_FILE = frozenset(
    {"policy", "device", "env", "replay_buffer", "rollout_buffer", "_vec_normalize_env", "_logger", "_custom_logger"}
)


def _check_attribute_names(data: dict[str, Any], path: object) -> None:
    """Refuse attributes a file may not set: the env, the networks and buffers, dunder names."""
    for name in data:
        if not name.isidentifier() or name.startswith("__") or name in _NOT_FROM_FILE:
            raise ValueError(f"{path}: the executor's file sets the attribute {name!r}, which a file may not set")


def _rebuild(cls: type[BaseAlgorithm], data: dict[str, Any], weights: dict[str, Any], device: str, env: Any) -> BaseAlgorithm:
    """SB3's ``load``, from decoded attributes and weights."""
    if env is not None:
        env = cls._wrap_env(env, data.get("verbose", 0))
        data["n_envs"] = env.num_envs
        data["_last_obs"] = None  # the env starts anew (as SB3's load with an env)
    model = cls(policy=data["policy_class"], env=env, device=device, _init_setup_model=False)  # type: ignore[call-arg]
    model.__dict__.update(data)
    _setup_without_buffer_env(model, env)
    state_dict_names, variable_names = model._get_torch_save_params()  # the weights name only these
    if set(weights["state_dicts"]) != set(state_dict_names) or not set(weights.get("variables", {})) <= set(variable_names):
        raise ValueError(
            f"its weights name {sorted(weights['state_dicts'])} and {sorted(weights.get('variables', {}))}, "
            f"a {cls.__name__} has {sorted(state_dict_names)} and {sorted(variable_names)}"
        )
    model.set_parameters(weights["state_dicts"], exact_match=True, device=device)
    for name, value in weights.get("variables", {}).items():
        if value is not None:
            _set_attribute(model, f"{name}.data", value.data.to(model.device))
    if model.use_sde:
        model.policy.reset_noise()  # type: ignore[operator]
    return model


def _setup_without_buffer_env(model: BaseAlgorithm, env: Any) -> None:
    """``model._setup_model()``; a HER buffer needs an env, so without one the model gets no buffer."""
    from stable_baselines3 import HerReplayBuffer

    buffer_class = getattr(model, "replay_buffer_class", None)
    if env is None and isinstance(buffer_class, type) and issubclass(buffer_class, HerReplayBuffer):
        model.replay_buffer = _NO_BUFFER  # type: ignore[attr-defined]
        model._setup_model()
        model.replay_buffer = None  # type: ignore[attr-defined]
    else:
        model._setup_model()


_NO_BUFFER = object()


def _attribute(obj: Any, dotted: str) -> Any:
    return functools.reduce(getattr, dotted.split("."), obj)


def _set_attribute(obj: Any, dotted: str, value: Any) -> None:
    owner, _, last = dotted.rpartition(".")
    setattr(_attribute(obj, owner) if owner else obj, last, value)


# --- replay buffers -------------------------------------------------------------------------------------
def replay_buffer_to_parts(buffer: ReplayBuffer) -> dict[str, bytes]:
    """
    A replay buffer's contents as ``replay_buffer.npz`` (its arrays; a Dict buffer's as
    ``name/key``) and ``replay_buffer.json`` (its class and its position counters).
    """
    arrays = _buffer_arrays(buffer)
    scalars = {
        name: value
        for name, value in vars(buffer).items()
        if isinstance(value, (bool, int, float)) and not isinstance(value, enum.Enum)
    }
    stream = io.BytesIO()
    np.savez(stream, **arrays)  # type: ignore[arg-type]
    meta = {"class": class_name(type(buffer)), "scalars": scalars}
    return {"replay_buffer.json": json.dumps(meta).encode("utf-8"), "replay_buffer.npz": stream.getvalue()}


def load_replay_buffer_parts(buffer: ReplayBuffer, parts: dict[str, bytes], path: object) -> None:
    """
    Fill ``buffer`` (built by the model for the same spaces and size) with what
    :func:`replay_buffer_to_parts` wrote, checking every array's shape and dtype.

    :raises ValueError: on a corrupt part, another buffer class, or an array that does not fit
        (each array's shape and dtype are checked from its header, before its data is read)
    """
    targets = _buffer_arrays(buffer)

    def check(key: str, shape: tuple[int, ...], dtype: np.dtype) -> Optional[str]:
        target = targets.get(key)
        if target is None or target.shape != shape or target.dtype != dtype:
            found = None if target is None else (target.shape, str(target.dtype))
            return f"the executor's is {found}"
        return None

    meta = loads_json(parts["replay_buffer.json"], f"{path}: replay_buffer.json")
    arrays = read_npz(parts["replay_buffer.npz"], f"{path}: replay_buffer.npz", check)
    if not isinstance(meta, dict):
        raise ValueError(f"{path}: replay_buffer.json must be a JSON object")
    if meta.get("class") != class_name(type(buffer)):
        raise ValueError(f"{path}: the replay buffer is a {meta.get('class')}, the executor has a {class_name(type(buffer))}")
    for key, array in arrays.items():
        targets[key][...] = array
    scalars = meta.get("scalars", {})
    if not isinstance(scalars, dict):
        raise ValueError(f"{path}: replay_buffer.json's scalars must be an object")
    for name, value in scalars.items():
        current = getattr(buffer, name, None)
        if not isinstance(current, (bool, int, float)) or isinstance(current, enum.Enum):
            continue  # a counter this buffer class does not have
        kind_differs = isinstance(value, bool) != isinstance(current, bool)
        if kind_differs or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ValueError(f"{path}: replay_buffer.json's {name} must be a {type(current).__name__}, got {value!r}")
        if name == "pos" and not 0 <= value <= buffer.buffer_size:
            raise ValueError(f"{path}: replay_buffer.json's pos {value!r} is outside the buffer's 0..{buffer.buffer_size}")
        setattr(buffer, name, type(current)(value))


def _buffer_arrays(buffer: ReplayBuffer) -> dict[str, np.ndarray]:
    """A buffer's arrays by the names :func:`replay_buffer_to_parts` gives them (a Dict buffer's as ``name/key``)."""
    arrays: dict[str, np.ndarray] = {}
    for name, value in vars(buffer).items():
        if isinstance(value, np.ndarray) and value.dtype != object:
            arrays[name] = value
        elif isinstance(value, dict) and value and all(isinstance(item, np.ndarray) for item in value.values()):
            arrays.update({f"{name}/{key}": item for key, item in value.items()})
    return arrays


def replay_buffer_bytes(buffer: ReplayBuffer) -> int:
    """The bytes of a buffer's arrays: what its ``replay_buffer.npz`` holds, less the headers."""
    return sum(array.nbytes for array in _buffer_arrays(buffer).values())
