"""
The checkpoint file of a whole HACL run: its format and the generic pieces of saving and loading
it. Saving and resuming belong to the run, :meth:`HACL.save_checkpoint
<sb3_hacl.hacl.HACL.save_checkpoint>` and :meth:`HACL.load_checkpoint
<sb3_hacl.hacl.HACL.load_checkpoint>`; this module imports nothing above the policy.

A checkpoint is one zip file, written atomically (temporary file, fsync, rename), so a run killed
at any moment leaves either the previous checkpoint or the new one, never a torn file. It holds:

- ``agent.zip``: the :class:`~sb3_hacl.policy.HierarchicalPolicy` (the executor in SB3's format,
  optimizer state included; the state graph; the target set with its stage history, decision
  counter and success window; both conductors' tables; the learner's statistics; the config);
- ``replay_buffer.pkl``: the off-policy executor's replay buffer, when asked for;
- ``checkpoint.json``: the frame count, how to rebuild the run (the ``HACL`` arguments), the
  callback's state (recent returns and metrics), the states of the random generators
  (Python, numpy, torch, each env's subgoal sampler and task ``np_random``), and the caller's
  ``extra`` values.

Resuming rebuilds the envs, so every env starts a new episode; the conductor decisions of the
interrupted high-level episodes are dropped. Everything the learner knows is restored exactly.
"""

from __future__ import annotations

import base64
import io
import json
import random
import zipfile
from typing import Any, Optional

import numpy as np
import torch
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnv

from sb3_hacl._version import package_version
from sb3_hacl.io_utils import PathLike, atomic_write, check_format, moved_names, read_archive
from sb3_hacl.policy import HierarchicalPolicy
from sb3_hacl.validation import check_int

FORMAT = "sb3-hacl/checkpoint"
FORMAT_VERSION = 1


def write_checkpoint(path: PathLike, meta: dict[str, Any], agent: bytes, replay_buffer: Optional[bytes] = None) -> None:
    """
    Write a checkpoint file atomically.

    :param path: the checkpoint file (``.zip``)
    :param meta: the JSON header (:data:`FORMAT` and :data:`FORMAT_VERSION` are added)
    :param agent: the :class:`~sb3_hacl.policy.HierarchicalPolicy` file's bytes
    :param replay_buffer: an off-policy executor's replay buffer, as SB3 saves it, or ``None``
    """
    header = {"format": FORMAT, "format_version": FORMAT_VERSION, "sb3_hacl_version": package_version(), **meta}

    def write(stream: Any) -> None:
        with zipfile.ZipFile(stream, "w", compression=zipfile.ZIP_DEFLATED) as archive:
            archive.writestr("checkpoint.json", json.dumps(header, indent=1))
            archive.writestr("agent.zip", agent)
            if replay_buffer is not None:
                archive.writestr("replay_buffer.pkl", replay_buffer)

    atomic_write(path, write)


def read_checkpoint(path: PathLike) -> tuple[dict[str, Any], HierarchicalPolicy, Optional[bytes]]:
    """
    The checkpoint's metadata, its agent, and its replay buffer bytes (``None`` if not stored).

    :raises ValueError: on a truncated, corrupt or foreign file, or another format version
    """
    meta, members = read_archive(path, "checkpoint", "checkpoint.json", ("agent.zip",), ("replay_buffer.pkl",))
    check_format(meta, path, "checkpoint", FORMAT, FORMAT_VERSION)
    agent_bytes, buffer_bytes = members["agent.zip"], members.get("replay_buffer.pkl")
    policy = HierarchicalPolicy.load(io.BytesIO(agent_bytes))
    if "option_stats" in meta:  # checkpoints written before the policy file held the learner's statistics
        policy.learner.load_statistics_state(
            {"option_stats": meta["option_stats"], "capacity_warned": meta["capacity_warned"]}
        )
    return meta, policy, buffer_bytes


def capture_rng(env: VecEnv) -> dict[str, Any]:
    """The states of the random generators a run draws from: Python's, numpy's, torch's and each env's."""
    return {
        "python": _encode(random.getstate()),
        "numpy": _encode(np.random.get_state()),
        "torch": base64.b64encode(torch.get_rng_state().numpy().tobytes()).decode("ascii"),
        "envs": env.env_method("hacl_rng_state"),
    }


def restore_rng(state: dict[str, Any], env: VecEnv) -> None:
    """Put back the generator states :func:`capture_rng` took (the first ``env.num_envs`` envs')."""
    random.setstate(_decode(state["python"]))
    np.random.set_state(_decode(state["numpy"]))
    torch.set_rng_state(torch.from_numpy(np.frombuffer(base64.b64decode(state["torch"]), dtype=np.uint8).copy()))
    for index, env_state in enumerate(state["envs"][: env.num_envs]):
        env.env_method("hacl_set_rng_state", env_state, indices=[index])


def save_checkpoint(
    agent: Any, path: PathLike, include_replay_buffer: bool = False, extra: Optional[dict[str, Any]] = None
) -> None:
    """The function form of :meth:`HACL.save_checkpoint <sb3_hacl.hacl.HACL.save_checkpoint>`."""
    agent.save_checkpoint(path, include_replay_buffer=include_replay_buffer, extra=extra)


class HACLCheckpointCallback(BaseCallback):
    """
    Checkpoint a :class:`~sb3_hacl.hacl.HACL` run every ``checkpoint_freq`` executor steps and at
    training end (see :meth:`HACL.save_checkpoint <sb3_hacl.hacl.HACL.save_checkpoint>`).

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
        super().__init__()
        self.agent = agent
        self.path = path
        self.checkpoint_freq = check_int("checkpoint_freq", checkpoint_freq, minimum=1)
        self.include_replay_buffer = include_replay_buffer
        self.extra = extra
        self._last = 0
        self.saved = 0

    def _on_training_start(self) -> None:
        self._last = self.num_timesteps

    def _on_step(self) -> bool:
        if self.num_timesteps - self._last >= self.checkpoint_freq:
            self._save()
        return True

    def _on_training_end(self) -> None:
        self._save()

    def _save(self) -> None:
        extra = self.extra() if callable(self.extra) else self.extra
        self.agent.save_checkpoint(self.path, self.include_replay_buffer, extra)
        self._last = self.num_timesteps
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
        return np.array(value["array"], dtype=value["dtype"])
    if isinstance(value, list):
        return [_decode(item) for item in value]
    return value


#: moved onto the run it rebuilds (resolved on access, so this module imports nothing above the policy)
__getattr__ = moved_names("sb3_hacl.checkpoint", {"load_checkpoint": "sb3_hacl.hacl:HACL.load_checkpoint"})
