"""
The agent's file (format 2): one zip, no pickle. ``hacl.json`` holds the config, the graph's and the
target set's JSON, the conductors' tallies and the metadata; ``tables.npz`` the graph's positions and
edges and the conductors' live block; ``executor.json``/``.npz``/``.pt`` the executor
(:mod:`sb3_hacl.save_util`). :class:`~sb3_hacl.agent.HierarchicalAgent`'s ``save`` and ``load`` are
the public calls; this module is what they write and read, every entry checked before use.

The format's name, ``sb3-hacl/hierarchical-policy``, is the class's old name: files keep it.
"""

from __future__ import annotations

import io
import json
import zipfile
from collections.abc import Iterable
from typing import Any, Optional, Union

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_hacl._version import package_version
from sb3_hacl.conductor import expand_live_block
from sb3_hacl.high_level import HighLevel
from sb3_hacl.io_utils import (
    DEFAULT_LIMITS,
    ArrayCheck,
    PathLike,
    ReadLimits,
    atomic_write,
    check_format_or_trusted,
    read_archive,
    read_npz,
)
from sb3_hacl.save_util import (
    algorithm_from_parts,
    algorithm_to_parts,
    class_name,
    resolve_class,
    space_from_json,
    space_to_json,
)

FORMAT = "sb3-hacl/hierarchical-policy"
FORMAT_VERSION = 2


def write_agent_file(
    path: Union[PathLike, io.IOBase],
    executor: BaseAlgorithm,
    learner: HighLevel,
    metadata: dict[str, Any],
    task_observation_space: spaces.Space,
    custom_classes: Iterable[type] = (),
) -> None:
    """
    Write an agent (:meth:`~sb3_hacl.agent.HierarchicalAgent.save`), atomically to a path or to a binary stream.

    :param executor: the trained SB3 model
    :param learner: the high level (graph, target set, conductors, config)
    :param metadata: JSON-able facts saved with it
    :param task_observation_space: the task's observation space
    :param custom_classes: classes the executor's attributes name besides SB3's and sb3-contrib's
    """
    executor_parts = algorithm_to_parts(executor, custom_classes)
    state = learner.state_dict()
    arrays: dict[str, np.ndarray] = {
        "graph_positions": state["graph"]["positions"],
        "graph_edges": state["graph"]["edges"],
    }
    # the conductors' live block only, when nothing lies outside it (the tables are max_targets^3:
    # 67 MB of zeros for 202 targets, which the zip had to deflate at every save)
    conductors = learner.conductors
    n_live = learner.n_live
    block = all(conductor.block_is_whole(n_live) for conductor in conductors.values())
    for role, tables in state["conductors"].items():
        logits, values = conductors[role].live_block(n_live) if block else (tables["logits"], tables["values"])
        arrays[f"{role}_logits"], arrays[f"{role}_values"] = logits, values
    meta = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "sb3_hacl_version": package_version(),
        "executor_class": class_name(type(executor)),
        "config": state["config"],
        "graph": {k: v for k, v in state["graph"].items() if k not in ("positions", "edges")},
        "targets": state["targets"],
        "conductor_updates": {role: tables["updates"] for role, tables in state["conductors"].items()},
        "conductor_advantage_rms": {role: tables["advantage_rms"] for role, tables in state["conductors"].items()},
        "conductor_block": (
            {"n_live": n_live, "contexts": {role: c.n_target_contexts for role, c in conductors.items()}} if block else None
        ),
        "seed_frames": state["seed_frames"],
        "walk_frames": state["walk_frames"],
        "reward": state["reward"],
        "arrivals": state["arrivals"],
        "statistics": state["statistics"],
        "metadata": metadata,
        "task_observation_space": _space_to_json(task_observation_space),
    }
    tables = io.BytesIO()
    np.savez(tables, **arrays)  # type: ignore[arg-type]

    def write(stream: Any) -> None:
        with zipfile.ZipFile(stream, "w", compression=zipfile.ZIP_DEFLATED) as archive:
            archive.writestr("hacl.json", json.dumps(meta, indent=1))
            archive.writestr("tables.npz", tables.getvalue())
            for name, data in executor_parts.items():
                archive.writestr(name, data)

    if isinstance(path, io.IOBase):  # a stream (a checkpoint embeds the policy)
        write(path)
    else:
        atomic_write(path, write)


def read_agent_file(
    path: Union[PathLike, io.IOBase],
    device: str = "auto",
    custom_objects: Optional[dict[str, Any]] = None,
    *,
    trust: bool = False,
    custom_classes: Iterable[type] = (),
    env: Any = None,
    learner_only: bool = False,
    limits: ReadLimits = DEFAULT_LIMITS,
) -> tuple[HighLevel, dict[str, Any], Optional[BaseAlgorithm], Optional[spaces.Space]]:
    """
    Read an agent file (:meth:`~sb3_hacl.agent.HierarchicalAgent.load`, which documents the
    parameters): ``(learner, metadata, executor, task observation space)``, the last two ``None``
    with ``learner_only``.

    :raises ValueError: on a truncated, corrupt or foreign file, another format version, or a
        format-1 file without ``trust``; the error names the file and what is wrong
    """
    meta, members = read_archive(
        path, "policy", "hacl.json", ("tables.npz",), lambda meta: _executor_members(meta, learner_only, trust), limits
    )
    name = file_name(path)
    check_format_or_trusted(
        meta,
        name,
        "policy",
        FORMAT,
        FORMAT_VERSION,
        trust,
        danger="its executor is in SB3's own format, which unpickles on load and so can run any code",
        verb="Load",
        after="saving it again writes the pickle-free format 2",
    )
    learner = _learner_from_file(meta, members["tables.npz"], name)
    metadata = meta.get("metadata") or {}
    if not isinstance(metadata, dict):
        raise ValueError(f"{name}: hacl.json's metadata must be an object, got {type(metadata).__name__}")
    if learner_only:
        return learner, dict(metadata), None, None
    executor = _executor_from_file(meta, members, name, device, env, custom_objects, custom_classes, trust)
    task_space = meta.get("task_observation_space")
    saved_space = None if task_space is None else space_from_json(task_space, path=name)
    return learner, dict(metadata), executor, saved_space


def _space_to_json(space: spaces.Space) -> Optional[dict[str, Any]]:
    """The task observation space as JSON (:func:`~sb3_hacl.save_util.space_to_json`), ``None`` for a kind no file holds."""
    try:
        return space_to_json(space)
    except TypeError:
        return None


#: the members that may hold the executor: format 2's pickle-free parts, format 1's SB3 zip
EXECUTOR_MEMBERS = ("executor.json", "executor.npz", "executor.pt", "executor.zip")


def _executor_members(meta: Any, learner_only: bool, trust: bool) -> tuple[str, ...]:
    """The members a load reads besides ``tables.npz``: none for the learner alone, format 1's SB3 zip only with trust."""
    if learner_only:
        return ()
    if trust and isinstance(meta, dict) and meta.get("format_version") == 1:
        return EXECUTOR_MEMBERS
    return EXECUTOR_MEMBERS[:3]


def file_name(path: object) -> str:
    return "the policy stream" if isinstance(path, io.IOBase) else str(path)


def _learner_from_file(meta: dict[str, Any], tables: bytes, name: str) -> HighLevel:
    """The learner of a policy file; every missing or malformed entry is a ``ValueError`` naming the file."""
    block = _conductor_block(meta, name)
    arrays = read_npz(tables, f"{name}: tables.npz", _table_shapes(meta, name, block))
    try:
        graph_state = dict(meta["graph"], positions=arrays["graph_positions"], edges=arrays["graph_edges"])
        tables_of = {role: (arrays[f"{role}_logits"], arrays[f"{role}_values"]) for role in meta["conductor_updates"]}
        if block is not None:
            n_live, contexts = block
            targets = int(meta["config"]["max_targets"])
            tables_of = {
                role: expand_live_block(logits, values, n_live, contexts[role], targets)
                for role, (logits, values) in tables_of.items()
            }
        state = {
            "config": meta["config"],
            "graph": graph_state,
            "targets": meta["targets"],
            "conductors": {
                role: {
                    "logits": tables_of[role][0],
                    "values": tables_of[role][1],
                    "updates": updates,
                    "advantage_rms": meta.get("conductor_advantage_rms", {}).get(role, 1.0),
                }
                for role, updates in meta["conductor_updates"].items()
            },
            "seed_frames": meta["seed_frames"],
            "walk_frames": meta.get("walk_frames", 0),
            "reward": meta.get("reward"),
            "arrivals": meta.get("arrivals"),
            "statistics": meta.get("statistics"),
        }
    except KeyError as error:
        raise ValueError(f"{name} is not a complete sb3-hacl policy: it lacks {error}") from None
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name}: malformed hacl.json: {error}") from None
    try:
        return HighLevel.from_state_dict(state)
    except KeyError as error:
        raise ValueError(f"{name} is not a complete sb3-hacl policy: its learner state lacks {error}") from None
    except (TypeError, ValueError, IndexError, AttributeError) as error:
        raise ValueError(f"{name}: invalid learner state: {error}") from None


def _conductor_block(meta: Any, name: str) -> Optional[tuple[int, dict[str, int]]]:
    """
    ``(n_live, {role: target contexts})`` of a file that stores the conductors' live block only
    (``None``: the whole tables), checked against the config's ``max_targets``.
    """
    block = meta.get("conductor_block") if isinstance(meta, dict) else None
    if block is None or not isinstance(meta.get("config"), dict):  # a missing config: the table check says so
        return None
    targets = meta["config"].get("max_targets")
    n_live = block.get("n_live") if isinstance(block, dict) else None
    contexts = block.get("contexts") if isinstance(block, dict) else None
    if (
        not isinstance(targets, int)
        or isinstance(n_live, bool)
        or not isinstance(n_live, int)
        or not 0 <= n_live <= targets
        or not isinstance(contexts, dict)
        or not all(
            isinstance(value, int) and not isinstance(value, bool) and value in (1, targets) for value in contexts.values()
        )
    ):
        raise ValueError(
            f"{name}: hacl.json's conductor_block must be {{'n_live': 0..max_targets, "
            f"'contexts': {{role: 1 or max_targets}}}}, got {block!r}"
        )
    return n_live, dict(contexts)


def _table_shapes(meta: dict[str, Any], name: str, block: Optional[tuple[int, dict[str, int]]] = None) -> ArrayCheck:
    """
    The check of ``tables.npz``'s arrays against the sizes ``hacl.json`` gives (``max_macros``,
    ``max_targets``, and the live block's ``n_live`` where the file stores the block only), made
    from their headers before their data is read.
    """
    if not isinstance(meta, dict) or "config" not in meta:
        raise ValueError(f"{name} is not a complete sb3-hacl policy: it lacks 'config'")
    config = meta["config"]
    sizes: dict[str, int] = {}
    for key in ("max_macros", "max_targets"):
        value = config.get(key) if isinstance(config, dict) else None
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name}: hacl.json's config {key} must be an integer >= 1, got {value!r}")
        sizes[key] = value
    macros, targets = sizes["max_macros"], sizes["max_targets"]

    def check(key: str, shape: tuple[int, ...], dtype: np.dtype) -> Optional[str]:
        if key == "graph_positions":
            fits = len(shape) == 2 and shape[0] <= macros
        elif key == "graph_edges":
            fits = len(shape) == 2 and shape[1] == 2 and shape[0] <= macros * (macros - 1) // 2
        elif key.endswith(("_logits", "_values")) and block is not None:
            n_live, contexts = block
            role = key.rsplit("_", 1)[0]
            if role not in contexts:
                return "hacl.json's conductor_block names no such conductor"
            rows = min(n_live, contexts[role])
            fits = shape == ((rows, n_live + 1, n_live) if key.endswith("_logits") else (rows, n_live + 1))
            return None if fits else f"it does not fit a live block of n_live={n_live}"
        elif key.endswith("_logits"):
            fits = len(shape) == 3 and shape[0] in (1, targets) and shape[1:] == (targets + 1, targets)
        elif key.endswith("_values"):
            fits = len(shape) == 2 and shape[0] in (1, targets) and shape[1] == targets + 1
        else:
            return "tables.npz holds no such array"
        return None if fits else f"it does not fit max_macros={macros}, max_targets={targets}"

    return check


def _executor_from_file(
    meta: dict[str, Any],
    members: dict[str, bytes],
    name: str,
    device: str,
    env: Any,
    custom_objects: Optional[dict[str, Any]],
    custom_classes: Iterable[type],
    trust: bool,
) -> BaseAlgorithm:
    """The executor: format 2's pickle-free parts, or (trusted only) format 1's SB3 zip."""
    if "executor.json" in members:
        missing = {"executor.npz", "executor.pt"} - set(members)
        if missing:
            raise ValueError(f"{name} is not a complete sb3-hacl policy: it lacks {sorted(missing)}")
        return algorithm_from_parts(members, name, device, env, custom_objects, custom_classes, trust)
    if "executor.zip" not in getattr(members, "names", members):
        raise ValueError(f"{name} is not a complete sb3-hacl policy: it holds no executor")
    if not trust:  # SB3's zip unpickles: never without the caller's word
        raise ValueError(f"{name} holds its executor in SB3's own format, which unpickles on load; pass trust=True (--trust)")
    executor_class = resolve_class(str(meta.get("executor_class")), "executor class", custom_classes, trust, name)
    try:
        return executor_class.load(  # type: ignore[attr-defined]
            io.BytesIO(members["executor.zip"]), env=env, device=device, custom_objects=custom_objects
        )
    except Exception as error:  # SB3's load raises many kinds on a bad file
        raise ValueError(f"{name}: the executor inside is not a readable SB3 model: {type(error).__name__}: {error}") from None
