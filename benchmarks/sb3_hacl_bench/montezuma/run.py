"""One Montezuma run: a method trained over a fixed budget, its curve recorded, resumable, written as one JSON."""

from __future__ import annotations

import json
import os
import sys
import time
from typing import Any, Optional

import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import unwrap_vec_wrapper

from sb3_hacl.envs.montezuma import (
    KEYPOINTS,
    global_to_room,
)
from sb3_hacl.exploration import RNDCallback, VecCountBonus
from sb3_hacl.hacl import HACL, executor_defaults
from sb3_hacl.io_utils import atomic_write_text
from sb3_hacl.presets import get_preset
from sb3_hacl.validation import check_float
from sb3_hacl_bench.cells import _versions, machine_description
from sb3_hacl_bench.montezuma.checkpoint import check_checkpoint_settings, checkpoint_dir, load_checkpoint, run_path
from sb3_hacl_bench.montezuma.curve import KeyPointCurve, random_play
from sb3_hacl_bench.montezuma.methods import (
    ENV_ID,
    KEYED_POSITION,
    METHODS,
    MONTEZUMA_SETTINGS,
    RUN_FORMAT,
    make_ppo_env,
    method_params,
)


class MontezumaRun:
    """
    One learning method's run: its frames, ``learn`` up to a total, and a checkpoint of itself
    (a folder) that :meth:`restore` continues.

    :param method: a value of :data:`METHODS` other than ``random``
    :param seed: the run's seed
    :param n_envs: parallel envs
    :param params: the method's settings (:func:`method_params`)
    :param folder: a checkpoint written by :meth:`save` to continue (``None``: a new run)
    """

    def __init__(self, method: str, seed: int, n_envs: int, params: dict[str, Any], folder: Optional[str] = None) -> None:
        self.method, self.seed, self.n_envs, self.params = method, seed, n_envs, params
        self.rnd: Optional[RNDCallback] = None
        self.agent: Optional[HACL] = None
        if method == "hacl":
            # one process: two runs at a time already fill this machine's two cores
            position = KEYED_POSITION if params.get("key_macro_states") else None
            if folder is None:
                config = get_preset("montezuma").replace(
                    **{name: params[name] for name in ("n_explore", "decision_budget", "explore_bonus")}
                )
                cell = check_float("explore_bonus_cell", params["explore_bonus_cell"], minimum=0.0, min_inclusive=False)
                if config.explore_bonus > 0:  # the cell side matters only with the bonus on
                    config = config.replace(explore_bonus_cell=cell)
                self.agent = HACL(
                    ENV_ID, algo="ppo", config=config, n_envs=n_envs, vec_env="dummy", seed=seed, position_fn=position
                )
            else:  # our own module's function, named again: the checkpoint needs no trust to resume it
                overrides: dict[str, Any] = {} if position is None else {"position_fn": position}
                self.agent = HACL.resume(os.path.join(folder, "hacl.zip"), **overrides)
            self.model: Any = self.agent.model
            return
        env = self._env()
        if folder is None:
            self.model = PPO("CnnPolicy", env, seed=seed, verbose=0, **executor_defaults("ppo", image=True))
        else:
            if isinstance(env, VecCountBonus):
                with open(os.path.join(folder, "counts.json")) as stream:
                    env.load_state_dict(json.load(stream))
            self.model = PPO.load(os.path.join(folder, "model.zip"), env=env, device="cpu")
        if method == "ppo-rnd":
            self.rnd = RNDCallback(params["int_coef"], params["ext_coef"], warmup_steps=int(params["warmup_steps"]))
            if folder is not None:
                import torch

                self.rnd.load_state_dict(torch.load(os.path.join(folder, "rnd.pt"), weights_only=True))

    def _env(self) -> Any:
        venv = make_ppo_env(self.seed, self.n_envs, position=self.method == "ppo-count")
        if self.method == "ppo-count":
            return VecCountBonus(venv, beta=self.params["beta"], cell_size=self.params["cell_size"])
        return venv

    @property
    def frames(self) -> int:
        if self.agent is not None:
            return self.agent.frames
        return int(self.model.num_timesteps) + (self.rnd.warmup_frames if self.rnd is not None else 0)

    @property
    def learner(self) -> Any:
        return None if self.agent is None else self.agent.learner

    def counts(self) -> Optional[VecCountBonus]:
        """The count bonus under SB3's image transpose (``ppo-count``), else ``None``."""
        env = self.model.get_env()
        return None if env is None else unwrap_vec_wrapper(env, VecCountBonus)

    def learn(self, total: int, callback: BaseCallback) -> None:
        """Train on until ``total`` frames in all."""
        if self.agent is not None:
            self.agent.learn(total, callback=callback)
            return
        remaining = total - self.frames
        if remaining > 0:
            callbacks = [callback] if self.rnd is None else [self.rnd, callback]
            self.model.learn(remaining, callback=callbacks, reset_num_timesteps=False)

    def save(self, folder: str) -> None:
        """Write the run into ``folder`` (a new one; :func:`save_checkpoint` makes it the latest atomically)."""
        os.makedirs(folder)
        if self.agent is not None:
            self.agent.save_checkpoint(os.path.join(folder, "hacl.zip"))
            return
        self.model.save(os.path.join(folder, "model.zip"))
        env = self.counts()
        if env is not None:
            atomic_write_text(os.path.join(folder, "counts.json"), json.dumps(env.state_dict()))
        if self.rnd is not None:
            import torch

            torch.save(self.rnd.state_dict(), os.path.join(folder, "rnd.pt"))

    @classmethod
    def restore(cls, folder: str, method: str, seed: int, n_envs: int, params: dict[str, Any]) -> MontezumaRun:
        """The run saved by :meth:`save` in ``folder``, ready to ``learn`` on."""
        return cls(method, seed, n_envs, params, folder)

    def describe(self) -> dict[str, Any]:
        """What the result file records of the run's end state."""
        if self.agent is None:
            counts = self.counts()
            return {} if counts is None else {"n_cells": counts.n_cells}
        learner = self.agent.learner
        return {
            "config": self.agent.config.to_dict(),
            "seed_frames": learner.seed_frames,
            "n_macros": learner.graph.n_macros,
            "n_targets": len(learner.targets),
            "stage": learner.targets.stage,
            # what the study (``study``) names the targets by, (room, x, y), and when each joined the set
            "macro_positions": [_room_xy(position) for position in learner.graph.positions],
            "targets": list(learner.targets.targets),
            "history": [
                {"stage": r.stage, "frames": r.frames, "reason": r.reason, "added": list(r.added)}
                for r in learner.targets.history
            ],
        }

    def close(self) -> None:
        if self.agent is not None:
            self.agent.close()
        else:
            self.model.get_env().close()


def _room_xy(position: np.ndarray) -> list[float]:
    """
    A macro-state's ``(room, x, y)``, and 1 or 0 for the key where its position holds the key
    (``key_macro_states``); its global position where it maps to no room.
    """
    place = global_to_room(position)
    if place is None:
        return [round(float(v), 2) for v in position]
    key = [float(position[2] > 0)] if len(position) > 2 else []
    return [round(float(v), 2) for v in place] + key


def save_checkpoint(
    out: str, method: str, seed: int, run: MontezumaRun, curve: KeyPointCurve, progress: dict[str, Any]
) -> None:
    """
    A new checkpoint of ``run``: a fresh piece folder, then ``latest.json`` naming it (replaced
    atomically, so a kill at any moment leaves the previous checkpoint or this one whole), then
    the older pieces removed.
    """
    import shutil

    root = checkpoint_dir(out, method, seed)
    os.makedirs(root, exist_ok=True)
    piece = f"piece-{run.frames}"
    if os.path.exists(os.path.join(root, piece)):
        shutil.rmtree(os.path.join(root, piece))
    run.save(os.path.join(root, piece))
    latest = {"piece": piece, "frames": run.frames, "curve": curve.state_dict(), **progress}
    atomic_write_text(os.path.join(root, "latest.json"), json.dumps(latest))
    for name in os.listdir(root):
        if name.startswith("piece-") and name != piece:
            shutil.rmtree(os.path.join(root, name), ignore_errors=True)


def _train(
    method: str,
    seed: int,
    frames: int,
    out: str,
    n_envs: int,
    record_every: int,
    params: dict[str, Any],
    checkpoint_every: Optional[int],
) -> tuple[KeyPointCurve, int, dict[str, Any], dict[str, Any]]:
    """Train (continuing a checkpoint if there is one); the curve, frames, end state and resume record."""
    saved = load_checkpoint(out, method, seed) if checkpoint_every else None
    # what a continued run must share with its checkpoint (the budget may grow: longer runs in pieces)
    settings = json.loads(json.dumps({"n_envs": n_envs, "record_every": record_every, "params": params}))
    progress: dict[str, Any] = {"wall_seconds": 0.0, "pieces": []}
    if saved is None:
        run = MontezumaRun(method, seed, n_envs, params)
    else:
        check_checkpoint_settings(checkpoint_dir(out, method, seed), saved, settings, MONTEZUMA_SETTINGS.get(method))
        folder = os.path.join(checkpoint_dir(out, method, seed), saved["piece"])
        print(f"continuing {folder} at {saved['frames']} agent steps", file=sys.stderr)
        run = MontezumaRun.restore(folder, method, seed, n_envs, params)
        progress = {"wall_seconds": saved["wall_seconds"], "pieces": saved["pieces"]}
    if run.agent is not None:
        run.agent.seed_graph()
    curve = KeyPointCurve(lambda: run.frames, record_every, run.learner)
    if saved is not None:
        curve.load_state_dict(saved["curve"])
    piece_start, started_at = time.time(), run.frames
    while run.frames < frames:
        target = frames if not checkpoint_every else min(frames, (run.frames // checkpoint_every + 1) * checkpoint_every)
        run.learn(target, curve)
        if checkpoint_every and run.frames < frames:
            wall = progress["wall_seconds"] + time.time() - piece_start
            pieces = [*progress["pieces"], {"from": started_at, "to": run.frames}]
            save_checkpoint(out, method, seed, run, curve, {"wall_seconds": wall, "pieces": pieces, "settings": settings})
    progress["wall_seconds"] += time.time() - piece_start
    progress["pieces"] = [*progress["pieces"], {"from": started_at, "to": run.frames}]
    done_frames, state = run.frames, run.describe()
    run.close()
    return curve, done_frames, state, progress


def run_montezuma(
    method: str,
    seed: int,
    frames: int,
    out: str,
    n_envs: int = 10,
    record_every: int = 25_000,
    threads: Optional[int] = None,
    params: Optional[dict[str, Any]] = None,
    checkpoint_every: Optional[int] = None,
) -> dict[str, Any]:
    """
    One run, written atomically to ``run_path(out, method, seed)``; returns its result.

    :param method: a value of :data:`METHODS` (see the module docstring)
    :param seed: the run's seed
    :param frames: agent steps in all (HACL's graph seeding and RND's warm-up included)
    :param out: results folder
    :param n_envs: parallel envs (Table B.4: 10, one of them HC-explore for HACL)
    :param record_every: agent steps between curve points
    :param threads: torch threads (default: torch's choice)
    :param params: a baseline's settings over :data:`MONTEZUMA_SETTINGS` (``ppo-count``, ``ppo-rnd``)
    :param checkpoint_every: agent steps between checkpoints (``None``: none); a checkpoint left
        by a killed run of the same method and seed is continued (``random`` is not checkpointed)
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    for name, value in (("frames", frames), ("n_envs", n_envs), ("record_every", record_every)):
        if not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be a positive integer, got {value!r}")
    if checkpoint_every is not None and (not isinstance(checkpoint_every, int) or checkpoint_every < 1):
        raise ValueError(f"checkpoint_every must be a positive integer or None, got {checkpoint_every!r}")
    settings = method_params(method, params)
    import torch

    if threads is not None:
        torch.set_num_threads(threads)
    extra: dict[str, Any] = {}
    executor_kwargs: dict[str, Any] = {}
    if method == "random":
        start = time.time()
        curve = random_play(seed, frames, record_every)
        done_frames, wall, progress = frames, time.time() - start, None
    else:
        executor_kwargs = executor_defaults("ppo", image=True)
        curve, done_frames, extra, progress = _train(
            method, seed, frames, out, n_envs, record_every, settings, checkpoint_every
        )
        wall = progress["wall_seconds"]
    curve.curve.append(curve.point())
    command = (
        f"python -m sb3_hacl_bench.montezuma run --method {method} --seed {seed} --frames {frames} "
        f"--n-envs {n_envs} --record-every {record_every}" + (f" --threads {threads}" if threads else "")
    )
    command += "".join(f" --param {name}={value}" for name, value in (params or {}).items())
    if checkpoint_every:
        command += f" --checkpoint-every {checkpoint_every}"
    result = {
        "format": RUN_FORMAT,
        "command": command,
        "method": method,
        "seed": seed,
        "env_id": ENV_ID,
        "budget": frames,
        "frames": done_frames,
        "emulator_frames": 4 * done_frames,
        "n_envs": n_envs,
        "executor_kwargs": executor_kwargs,
        "params": settings,
        "wall_seconds": round(wall, 1),
        "agent_steps_per_second": round(done_frames / wall, 1),
        "games": curve.n_games,
        "first_reached": curve.first,
        "ever_reached": {name: curve.first[name] is not None for name in KEYPOINTS},
        "most_rooms_in_a_game": curve.most_rooms,
        "best_score": curve.best_score,
        "curve": curve.curve,
        "machine": machine_description(),
        "threads": threads,
        "versions": _versions(),
        "date": time.strftime("%Y-%m-%d %H:%M"),
        **({} if progress is None else {"pieces": progress["pieces"]}),
        **extra,
    }
    path = run_path(out, method, seed)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    atomic_write_text(path, json.dumps(result, indent=1) + "\n")
    if checkpoint_every:
        import shutil

        shutil.rmtree(checkpoint_dir(out, method, seed), ignore_errors=True)
    return result
