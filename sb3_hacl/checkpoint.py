"""
Checkpoints of a whole HACL run, and resuming from them.

A checkpoint is one zip file, written atomically (temporary file, fsync, rename), so a run killed
at any moment leaves either the previous checkpoint or the new one, never a torn file. It holds:

- ``agent.zip``: the :class:`~sb3_hacl.policy.HierarchicalPolicy` (the executor in SB3's format,
  optimizer state included; the state graph; the target set with its stage history, decision
  counter and success window; both conductors' tables; the config);
- ``replay_buffer.pkl``: the off-policy executor's replay buffer, when asked for;
- ``checkpoint.json``: the frame count, how to rebuild the run (the ``HACL`` arguments), the
  learner's statistics, the callback's recent returns, the states of the random generators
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
from collections import deque
from typing import Any, Optional

import numpy as np
import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

from sb3_hacl._version import package_version
from sb3_hacl.config import HACLConfig
from sb3_hacl.io_utils import PathLike, atomic_write, check_format, read_archive
from sb3_hacl.policy import HierarchicalPolicy, _import_class
from sb3_hacl.validation import check_int

FORMAT = "sb3-hacl/checkpoint"
FORMAT_VERSION = 1


def save_checkpoint(
    agent: Any, path: PathLike, include_replay_buffer: bool = False, extra: Optional[dict[str, Any]] = None
) -> None:
    """
    Write a checkpoint of ``agent`` (a :class:`~sb3_hacl.hacl.HACL`) to ``path``, atomically.

    :param agent: the run
    :param path: the checkpoint file (``.zip``)
    :param include_replay_buffer: also store an off-policy executor's replay buffer (large)
    :param extra: JSON-serialisable values to keep with it (e.g. a CLI's arguments)
    """
    if agent.init_args["env"] is None:
        raise ValueError("only runs on a gymnasium id can be checkpointed (the env factory cannot be saved)")
    policy_bytes = io.BytesIO()
    agent.policy().save(policy_bytes)
    buffer_bytes: Optional[bytes] = None
    if include_replay_buffer:
        if not isinstance(agent.model, OffPolicyAlgorithm):
            raise ValueError(f"include_replay_buffer: {type(agent.model).__name__} has no replay buffer")
        stream = io.BytesIO()
        agent.model.save_replay_buffer(stream)
        buffer_bytes = stream.getvalue()
    learner = agent.learner
    meta = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "sb3_hacl_version": package_version(),
        "frames": agent.frames,
        "num_timesteps": int(agent.model.num_timesteps),
        "init_args": _jsonable_init_args(agent.init_args),
        "config": agent.config.to_dict(),
        "option_stats": [[bool(r), int(s)] for r, s in learner._option_stats],
        "capacity_warned": learner._capacity_warned,
        "returns": list(agent.callback._returns),
        "rng": {
            "python": _encode(random.getstate()),
            "numpy": _encode(np.random.get_state()),
            "torch": base64.b64encode(torch.get_rng_state().numpy().tobytes()).decode("ascii"),
            "envs": agent.env.env_method("hacl_rng_state"),
        },
        "extra": extra or {},
    }

    def write(stream: Any) -> None:
        with zipfile.ZipFile(stream, "w", compression=zipfile.ZIP_DEFLATED) as archive:
            archive.writestr("checkpoint.json", json.dumps(meta, indent=1))
            archive.writestr("agent.zip", policy_bytes.getvalue())
            if buffer_bytes is not None:
                archive.writestr("replay_buffer.pkl", buffer_bytes)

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
    return meta, policy, buffer_bytes


def load_checkpoint(path: PathLike, **overrides: Any) -> tuple[Any, dict[str, Any]]:
    """
    Rebuild the run saved at ``path``: a :class:`~sb3_hacl.hacl.HACL` whose executor, learner,
    frame count and random generators are the checkpoint's.

    :param path: a file written by :func:`save_checkpoint`
    :param overrides: ``HACL`` arguments to give again (those a checkpoint cannot store, such as
        ``algo_kwargs`` holding classes) or to change (``vec_env``, ``verbose``)
    :return: ``(agent, extra)``: the run, ready for ``learn``, and the ``extra`` values saved with it
    """
    from sb3_hacl.callbacks import HACLCallback
    from sb3_hacl.hacl import HACL

    meta, policy, buffer_bytes = read_checkpoint(path)
    args = dict(meta["init_args"])
    unsaved = args.pop("unsaved", [])
    missing = [name for name in unsaved if name not in overrides]
    if missing:
        raise ValueError(f"{path}: the run's {missing} could not be saved; pass them again to load_checkpoint")
    args.update(overrides)
    if isinstance(args["algo"], str) and ":" in args["algo"]:
        args["algo"] = _import_class(args["algo"])
    config = HACLConfig.from_dict(meta["config"])
    agent = HACL(args.pop("env"), config=config, **args)
    executor: BaseAlgorithm = policy.executor
    if type(executor) is not type(agent.model):
        raise ValueError(f"{path} holds a {type(executor).__name__} executor, the run builds {type(agent.model).__name__}")
    agent.env.reset()  # consumes the construction seeds, so that the restored generator states stay
    executor.set_env(agent.env)
    executor.tensorboard_log = agent.model.tensorboard_log
    agent.model = executor
    if buffer_bytes is not None and isinstance(executor, OffPolicyAlgorithm):
        executor.load_replay_buffer(io.BytesIO(buffer_bytes))
    learner = policy.learner
    learner._option_stats = deque(((bool(r), int(s)) for r, s in meta["option_stats"]), maxlen=learner._option_stats.maxlen)
    learner._capacity_warned = bool(meta["capacity_warned"])
    agent.learner = learner
    agent.callback = HACLCallback(learner=learner, seed=agent.seed, verbose=agent.verbose)
    agent.callback._returns.extend(float(r) for r in meta["returns"])
    rng = meta["rng"]
    random.setstate(_decode(rng["python"]))
    np.random.set_state(_decode(rng["numpy"]))
    torch.set_rng_state(torch.from_numpy(np.frombuffer(base64.b64decode(rng["torch"]), dtype=np.uint8).copy()))
    for index, state in enumerate(rng["envs"][: agent.env.num_envs]):
        agent.env.env_method("hacl_set_rng_state", state, indices=[index])
    if agent.frames != meta["frames"]:
        raise ValueError(f"{path}: restored {agent.frames} frames, the checkpoint says {meta['frames']}")
    return agent, dict(meta["extra"])


class HACLCheckpointCallback(BaseCallback):
    """
    Checkpoint a :class:`~sb3_hacl.hacl.HACL` run every ``checkpoint_freq`` executor steps and at
    training end (see :func:`save_checkpoint`).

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
        save_checkpoint(self.agent, self.path, self.include_replay_buffer, extra)
        self._last = self.num_timesteps
        self.saved += 1


def _jsonable_init_args(init_args: dict[str, Any]) -> dict[str, Any]:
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
