"""
The checkpoint file of a whole HACL run: its format and the generic pieces of saving and loading
it. Saving and resuming belong to the run, :meth:`HACL.save_checkpoint
<sb3_hacl.hacl.HACL.save_checkpoint>` and :meth:`HACL.load_checkpoint
<sb3_hacl.hacl.HACL.load_checkpoint>`; this module imports nothing above the policy.

A checkpoint is one zip file with no pickle in it (format 2; format 1 loads only with
``trust``), written atomically (temporary file, fsync, rename), so a run killed at any moment
leaves either the previous checkpoint or the new one, never a torn file. It holds:

- ``agent.zip``: the :class:`~sb3_hacl.agent.HierarchicalAgent` (the executor, pickle-free,
  optimizer state included; the state graph; the target set with its stage history, decision
  counter and success window; both conductors' tables; the learner's statistics; the config);
- ``replay_buffer.json`` and ``replay_buffer.npz``: the off-policy executor's replay buffer, when
  asked for (format 1 pickled it as ``replay_buffer.pkl``);
- ``checkpoint.json``: the frame count, how to rebuild the run (the ``HACL`` arguments), the
  callback's state (recent returns and metrics), the states of the random generators
  (Python, numpy, torch, each env's subgoal sampler and task ``np_random``), and the caller's
  ``extra`` values.

Resuming rebuilds the envs, so every env starts a new episode; the conductor decisions of the
interrupted high-level episodes are dropped. Everything the learner knows is restored exactly.
"""

from __future__ import annotations

import base64
import binascii
import io
import json
import os
import random
import zipfile
from collections.abc import Iterable
from typing import Any, Optional

import numpy as np
import torch
from stable_baselines3.common.callbacks import EveryNTimesteps
from stable_baselines3.common.vec_env import VecEnv

from sb3_hacl._version import package_version
from sb3_hacl.agent import HierarchicalAgent
from sb3_hacl.io_utils import (
    DEFAULT_LIMITS,
    PathLike,
    ReadLimits,
    atomic_write,
    check_format_or_trusted,
    read_archive,
)
from sb3_hacl.save_util import load_replay_buffer_parts, replay_buffer_bytes
from sb3_hacl.validation import check_int

FORMAT = "sb3-hacl/checkpoint"
FORMAT_VERSION = 2


def write_checkpoint(
    path: PathLike, meta: dict[str, Any], agent: bytes, replay_buffer: Optional[dict[str, bytes]] = None
) -> None:
    """
    Write a checkpoint file atomically.

    :param path: the checkpoint file (``.zip``)
    :param meta: the JSON header (:data:`FORMAT` and :data:`FORMAT_VERSION` are added)
    :param agent: the :class:`~sb3_hacl.agent.HierarchicalAgent` file's bytes
    :param replay_buffer: an off-policy executor's replay buffer as
        :func:`~sb3_hacl.save_util.replay_buffer_to_parts` gives it, or ``None``
    """
    header = {"format": FORMAT, "format_version": FORMAT_VERSION, "sb3_hacl_version": package_version(), **meta}

    def write(stream: Any) -> None:
        with zipfile.ZipFile(stream, "w", compression=zipfile.ZIP_DEFLATED) as archive:
            archive.writestr("checkpoint.json", json.dumps(header, indent=1))
            archive.writestr("agent.zip", agent)
            for name, data in (replay_buffer or {}).items():
                archive.writestr(name, data)

    atomic_write(path, write)


#: the members of a checkpoint besides its header and agent
BUFFER_MEMBERS = ("replay_buffer.json", "replay_buffer.npz", "replay_buffer.pkl")
#: what a checkpoint's header must hold
REQUIRED_KEYS = ("frames", "num_timesteps", "init_args", "config", "rng")


def open_checkpoint(
    path: PathLike, trust: bool = False, limits: ReadLimits = DEFAULT_LIMITS
) -> tuple[dict[str, Any], dict[str, bytes]]:
    """
    A checkpoint's header and its ``agent.zip``, checked: its format and version, its header's
    keys; format 1 (whose agent and replay buffer are pickled) only with ``trust``. The replay
    buffer is read by :func:`load_replay_buffer`, once the executor says how big it may be.

    :param limits: the most bytes each member may hold
    :raises ValueError: naming the file and what is wrong
    """
    _refuse_link(path)
    meta, members = read_archive(path, "checkpoint", "checkpoint.json", ("agent.zip",), (), limits)
    check_format_or_trusted(
        meta,
        path,
        "checkpoint",
        FORMAT,
        FORMAT_VERSION,
        trust,
        danger="its executor and replay buffer are pickled, which can run any code on load",
        verb="Resume",
        after="its next checkpoint is written in the pickle-free format 2",
    )
    missing = [key for key in REQUIRED_KEYS if key not in meta]
    if missing:
        raise ValueError(f"{path} is not a complete sb3-hacl checkpoint: checkpoint.json lacks {missing}")
    if not isinstance(meta.get("init_args"), dict) or not isinstance(meta.get("config"), dict):
        raise ValueError(f"{path}: checkpoint.json's init_args and config must be JSON objects")
    init_args = meta["init_args"]
    names_env = isinstance(init_args, dict) and ("env" in init_args or "env" in init_args.get("unsaved", ()))
    if not names_env or "algo" not in init_args:
        raise ValueError(f"{path}: checkpoint.json's init_args must name the run's env and algo")
    return meta, members


def checkpoint_policy(
    meta: dict[str, Any],
    members: dict[str, bytes],
    path: PathLike,
    env: Optional[VecEnv] = None,
    trust: bool = False,
    custom_classes: Iterable[type] = (),
    limits: ReadLimits = DEFAULT_LIMITS,
) -> HierarchicalAgent:
    """The agent of a checkpoint :func:`open_checkpoint` opened (its executor on ``env`` if given)."""
    try:
        policy = HierarchicalAgent.load(
            io.BytesIO(members["agent.zip"]), trust=trust, custom_classes=custom_classes, env=env, limits=limits
        )
    except ValueError as error:
        raise ValueError(f"{path}: agent.zip: {error}") from None
    if "option_stats" in meta:  # checkpoints written before the policy file held the learner's statistics
        statistics = {"option_stats": meta["option_stats"], "capacity_warned": meta["capacity_warned"]}
        policy.learner.load_state_dict({**policy.learner.state_dict(), "statistics": statistics})
    return policy


def load_replay_buffer(model: Any, path: PathLike, trust: bool = False) -> bool:
    """
    Put a checkpoint's replay buffer into ``model`` (an off-policy executor on the run's envs);
    format 1's pickled buffer only with ``trust``. Returns whether the checkpoint had one.
    ``replay_buffer.npz`` may hold no more than the executor's own buffer (plus the arrays'
    headers), which the run has allocated already; each array must have its shape and dtype.

    :raises ValueError: naming the file and what is wrong
    """
    limit = replay_buffer_bytes(model.replay_buffer) + 64 * 1024  # the arrays' .npy and zip headers: far less
    wanted = BUFFER_MEMBERS if trust else BUFFER_MEMBERS[:2]  # format 1's pickle: only with trust
    _, members = read_archive(path, "checkpoint", "checkpoint.json", (), wanted, ReadLimits(member_bytes=limit))
    if "replay_buffer.json" in members.names:
        if "replay_buffer.npz" not in members:
            raise ValueError(f"{path} is not a complete sb3-hacl checkpoint: replay_buffer.json without replay_buffer.npz")
        load_replay_buffer_parts(model.replay_buffer, members, path)
        if hasattr(model.replay_buffer, "truncate_last_trajectory"):  # HER: the envs start new episodes
            model.replay_buffer.truncate_last_trajectory()
        return True
    if "replay_buffer.pkl" in members.names:
        if not trust:
            raise ValueError(f"{path}: its replay buffer is pickled (format 1); pass trust=True (--trust) to load it")
        model.load_replay_buffer(io.BytesIO(members["replay_buffer.pkl"]))
        return True
    return False


def _refuse_link(path: Any) -> None:
    """A run's checkpoint is never read through a symbolic link (it could point anywhere)."""
    if isinstance(path, (str, os.PathLike)) and os.path.islink(path):
        raise ValueError(f"{os.fspath(path)} is a symbolic link; sb3-hacl does not follow links to a checkpoint")


def read_checkpoint(
    path: PathLike, trust: bool = False, custom_classes: Iterable[type] = ()
) -> tuple[dict[str, Any], HierarchicalAgent, dict[str, bytes]]:
    """
    The checkpoint's metadata, its agent (its executor without an env) and its members.

    :raises ValueError: on a truncated, corrupt or foreign file, another format version, or a
        format-1 file without ``trust``
    """
    meta, members = open_checkpoint(path, trust)
    return meta, checkpoint_policy(meta, members, path, None, trust, custom_classes), members


def rng_state(env: VecEnv) -> dict[str, Any]:
    """The states of the random generators a run draws from: Python's, numpy's, torch's and each env's."""
    return {
        "python": _encode(random.getstate()),
        "numpy": _encode(np.random.get_state()),
        "torch": base64.b64encode(torch.get_rng_state().numpy().tobytes()).decode("ascii"),
        "envs": env.env_method("hacl_rng_state"),
    }


def load_rng_state(state: dict[str, Any], env: VecEnv) -> None:
    """
    Put back the generator states :func:`rng_state` took (the first ``env.num_envs`` envs').
    Every state is decoded and checked before any generator is set.

    :raises ValueError: saying which generator's state is invalid
    """
    decoded: dict[str, Any] = {}
    for name in ("python", "numpy", "torch"):
        try:
            if name == "torch":
                raw = base64.b64decode(str(state["torch"]), validate=True)
                decoded[name] = torch.from_numpy(np.frombuffer(raw, dtype=np.uint8).copy())
                torch.Generator().set_state(decoded[name])  # a spare generator: checks the state
            else:
                decoded[name] = _decode(state[name])
                (random.Random().setstate if name == "python" else np.random.RandomState().set_state)(decoded[name])
        except (KeyError, TypeError, ValueError, RuntimeError, IndexError, binascii.Error) as error:
            raise ValueError(f"the {name} generator's state is invalid: {type(error).__name__}: {error}") from None
    envs = state.get("envs")
    if not isinstance(envs, list) or len(envs) < env.num_envs:
        raise ValueError(f"the envs' generator states must be a list of at least {env.num_envs}")
    random.setstate(decoded["python"])
    np.random.set_state(decoded["numpy"])
    torch.set_rng_state(decoded["torch"])
    for index, env_state in enumerate(envs[: env.num_envs]):
        env.env_method("hacl_load_rng_state", env_state, indices=[index])


def global_rng_state() -> dict[str, Any]:
    """Python's, numpy's and torch's global generator states (restored when a resume fails)."""
    return {"python": random.getstate(), "numpy": np.random.get_state(), "torch": torch.get_rng_state()}


def load_global_rng_state(state: dict[str, Any]) -> None:
    random.setstate(state["python"])
    np.random.set_state(state["numpy"])
    torch.set_rng_state(state["torch"])


def save_checkpoint(
    agent: Any, path: PathLike, include_replay_buffer: bool = False, extra: Optional[dict[str, Any]] = None
) -> None:
    """The function form of :meth:`HACL.save_checkpoint <sb3_hacl.hacl.HACL.save_checkpoint>`."""
    agent.save_checkpoint(path, include_replay_buffer=include_replay_buffer, extra=extra)


class HACLCheckpointCallback(EveryNTimesteps):
    """
    Checkpoint a :class:`~sb3_hacl.hacl.HACL` run every ``checkpoint_freq`` executor steps and at
    training end (see :meth:`HACL.save_checkpoint <sb3_hacl.hacl.HACL.save_checkpoint>`): SB3's
    ``EveryNTimesteps``, counting from the start of this ``learn`` (a resumed run's too).

    :param agent: the run
    :param path: the checkpoint file, rewritten each time
    :param checkpoint_freq: executor steps (over all envs) between checkpoints
    :param include_replay_buffer: also store an off-policy executor's replay buffer
    :param extra: a function returning JSON values to store with each checkpoint
    """

    def __init__(
        self,
        agent: Any,
        path: PathLike,
        checkpoint_freq: int,
        include_replay_buffer: bool = False,
        extra: Optional[Any] = None,
    ) -> None:
        super().__init__(check_int("checkpoint_freq", checkpoint_freq, minimum=1), None)  # type: ignore[arg-type]
        self.agent = agent
        self.path = path
        self.checkpoint_freq = checkpoint_freq
        self.include_replay_buffer = include_replay_buffer
        self.extra = extra
        self.saved = 0

    def _on_training_start(self) -> None:
        self.last_time_trigger = self.num_timesteps

    def _on_event(self) -> bool:
        self._save()
        return True

    def _on_training_end(self) -> None:
        self._save()

    def _save(self) -> None:
        extra = self.extra() if callable(self.extra) else self.extra
        self.agent.save_checkpoint(self.path, self.include_replay_buffer, extra)
        self.saved += 1


def jsonable_init_args(init_args: dict[str, Any]) -> dict[str, Any]:
    """The ``HACL`` arguments as JSON; those that are not (classes in ``algo_kwargs``) are named in ``unsaved``."""
    saved: dict[str, Any] = {}
    unsaved = []
    for name, value in init_args.items():
        try:
            json.dumps(value)
        except TypeError:
            unsaved.append(name)
        else:
            saved[name] = value
    saved["unsaved"] = unsaved
    return saved


def _encode(value: Any) -> Any:
    """Generator states (nested tuples with arrays) as JSON values."""
    if isinstance(value, tuple):
        return {"tuple": [_encode(item) for item in value]}
    if isinstance(value, np.ndarray):
        return {"array": value.tolist(), "dtype": str(value.dtype)}
    return value


def _decode(value: Any) -> Any:
    if isinstance(value, dict) and "tuple" in value:
        return tuple(_decode(item) for item in value["tuple"])
    if isinstance(value, dict) and "array" in value:
        dtype = np.dtype(str(value["dtype"]))
        if dtype.kind not in "biu":
            raise ValueError(f"a generator state holds integers, not {dtype}")
        return np.array(value["array"], dtype=dtype)
    if isinstance(value, list):
        return [_decode(item) for item in value]
    return value
