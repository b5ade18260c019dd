"""
The CPU benchmark of Montezuma's Revenge: HACL+PPO against plain PPO, PPO with a count bonus on
HACL's cells, PPO with RND and random play over a fixed budget, recording the four key points of
the paper's Fig. 5 over training, as one JSON per run.

    python -m sb3_hacl_bench.montezuma run --method hacl --seed 0 --frames 1000000 --out DIR
    python -m sb3_hacl_bench.montezuma report DIR [DIR ...] --img docs/img
    python -m sb3_hacl_bench.montezuma study DIR/hacl/seed0.json --img study.png

Frames are agent steps (one ``env.step`` of ``ALE/MontezumaRevenge-v5``, i.e. 4 emulator frames);
every one is counted, HACL's graph seeding and RND's warm-up included, and no method takes hidden
steps (no no-op starts, no fire-on-reset, no step on life loss).

Methods:

- ``hacl``: preset ``montezuma``, PPO executor (:data:`~sb3_hacl.hacl.IMAGE_EXECUTOR_DEFAULTS`);
- ``ppo``: the same PPO on the executor's image without the subgoal (:class:`PlainExecutorView`);
- ``ppo-count``: that PPO with ``beta / sqrt(n(cell))`` over HACL's cells: room, x and y at the
  preset's ``delta``, and the key (:func:`~sb3_hacl.envs.montezuma.montezuma_position_with_key`);
- ``ppo-rnd``: that PPO with random network distillation on the frames (:class:`~sb3_hacl.exploration.RNDCallback`);
- ``random``: uniform random actions.

Runs are resumable (all but ``random``, which is cheap): with ``--checkpoint-every N`` a run
saves itself every ``N`` agent steps under ``DIR/<method>/seed<k>.ckpt/``, and the same command
run again after a kill continues from the last checkpoint. The model, HACL's whole run, the
count table, RND's networks and statistics and the curve so far are restored; the games that were
under way at the kill are lost, and the new piece starts new games. A checkpoint written with
other ``n_envs``, ``record_every`` or settings is refused (:func:`check_checkpoint_settings`).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any, Optional

import gymnasium as gym
import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.atari_wrappers import ClipRewardEnv
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, unwrap_vec_wrapper

from sb3_hacl.callbacks import EveryNTimestepsOnGrid
from sb3_hacl.envs import make_task_env
from sb3_hacl.envs.montezuma import (
    KEYPOINTS,
    KEYPOINTS_KEY,
    START_ROOM,
    LifeLossEndsEpisode,
    MontezumaKeyPoints,
    executor_view,
    global_to_room,
    montezuma_position_with_key,
)
from sb3_hacl.exploration import RNDCallback, VecCountBonus
from sb3_hacl.hacl import HACL, executor_defaults
from sb3_hacl.io_utils import atomic_write_text
from sb3_hacl.presets import get_preset
from sb3_hacl.validation import check_float
from sb3_hacl.wrappers.position import AgentPositionWrapper
from sb3_hacl_bench.cells import _versions, machine_description
from sb3_hacl_bench.methods import baseline_params

ENV_ID = "ALE/MontezumaRevenge-v5"
#: ``random``: uniform random actions on the same env, the reference for what play finds by chance
METHODS = ("hacl", "ppo", "ppo-count", "ppo-rnd", "random")
RUN_FORMAT = "sb3-hacl/montezuma-run"
LABELS = {
    "hacl": "HACL+PPO",
    "ppo": "PPO",
    "ppo-count": "PPO + count bonus (HACL's cells)",
    "ppo-rnd": "PPO + RND",
    "random": "random play",
}
#: the methods' settings (``--param name=value`` overrides them; the sweep does): HACL's
#: key-aware macro-states (:func:`~sb3_hacl.envs.montezuma.montezuma_macro_position_with_key`),
#: ``beta`` of the bonus on clipped rewards, the cell side (the ``montezuma`` preset's delta), and
#: RND's coefficients and warm-up (vector steps; their frames count)
BASELINE_DEFAULTS: dict[str, dict[str, Any]] = {
    # HACL: macro-states that hold the key bit (issue 17's first candidate fix), the two
    # settings that pace its curriculum, HC-explore's workers and the decision budget D, and the
    # explorers' count bonus (``explore_bonus``, 0: off, over cells of ``explore_bonus_cell``
    # in HACL's positions) (the ``montezuma`` preset's values; other values replace them in it)
    "hacl": {
        "key_macro_states": False,
        **{name: getattr(get_preset("montezuma"), name) for name in ("n_explore", "decision_budget", "explore_bonus")},
        "explore_bonus_cell": get_preset("montezuma").delta,
    },
    "ppo-count": {"beta": 0.01, "cell_size": get_preset("montezuma").delta},
    "ppo-rnd": {"int_coef": 1.0, "ext_coef": 2.0, "warmup_steps": 128},
}
#: HACL's position function with ``--param key_macro_states=true`` (a name: checkpoints resume with it)
KEYED_POSITION = "sb3_hacl.envs.montezuma:montezuma_macro_position_with_key"
#: games over which the key-point success rates are taken (as ``hacl/keypoint/*``)
WINDOW = 100


def run_path(out: str, method: str, seed: int) -> str:
    return os.path.join(out, method, f"seed{seed}.json")


def checkpoint_dir(out: str, method: str, seed: int) -> str:
    """Where a run's checkpoints live (removed once its JSON is written)."""
    return os.path.join(out, method, f"seed{seed}.ckpt")


def method_params(method: str, params: Optional[dict[str, Any]] = None) -> dict[str, Any]:
    """A method's settings: :data:`BASELINE_DEFAULTS` with ``params`` over them (unknown names refused)."""
    return baseline_params(method, dict(params or {}), BASELINE_DEFAULTS)


class KeyPointCurve(EveryNTimestepsOnGrid):
    """
    Every ``record_every`` agent steps, the key-point success rates over the last
    :data:`WINDOW` games, the games so far, rooms visited and (for HACL) the graph's size, the
    curriculum's stage and its per-target tallies (attempts, reached), and the policy's entropy
    after its last update (SB3's ``train/entropy_loss``, negated; absent before the first); and
    the frames at the end of the first game that reached each key point.

    :param frames_of: the run's frames so far (HACL adds its graph seeding)
    :param record_every: agent steps between curve points
    :param learner: HACL's learner, for the macro-state and target counts
    """

    def __init__(self, frames_of: Callable[[], int], record_every: int, learner: Any = None) -> None:
        super().__init__(record_every)
        self.frames_of, self.record_every, self.learner = frames_of, record_every, learner
        self.games: deque[dict[str, Any]] = deque(maxlen=WINDOW)
        self.n_games = 0
        self.first: dict[str, Optional[int]] = dict.fromkeys(KEYPOINTS)
        self.most_rooms = 0
        self.best_score = 0.0
        self.curve: list[dict[str, Any]] = []

    def _on_step(self) -> bool:
        self.observe(self.locals["infos"])
        return super()._on_step()

    def _on_event(self) -> bool:
        self.curve.append(self.point())
        return True

    def observe(self, infos: Sequence[dict[str, Any]]) -> None:
        """Take in one step's infos (a finished game carries its key points)."""
        for info in infos:
            keypoints = info.get(KEYPOINTS_KEY)
            if keypoints is None:
                continue
            game = dict(keypoints)
            if "episode" in info:
                game["score"] = float(info["episode"]["r"])
                self.best_score = max(self.best_score, game["score"])
            self.games.append(game)
            self.n_games += 1
            self.most_rooms = max(self.most_rooms, int(game["rooms"]))
            for name in KEYPOINTS:
                if game[name] and self.first[name] is None:
                    self.first[name] = self.frames_of()

    def state_dict(self) -> dict[str, Any]:
        """The curve so far, as JSON (a continued run's)."""
        return {
            "games": list(self.games),
            "n_games": self.n_games,
            "first": self.first,
            "most_rooms": self.most_rooms,
            "best_score": self.best_score,
            "curve": self.curve,
            "next": self.next_trigger,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`'s output."""
        self.games = deque(state["games"], maxlen=WINDOW)
        self.n_games, self.first = int(state["n_games"]), dict(state["first"])
        self.most_rooms, self.best_score = int(state["most_rooms"]), float(state["best_score"])
        self.curve, self.last_time_trigger = list(state["curve"]), int(state["next"]) - self.n_steps

    def point(self) -> dict[str, Any]:
        games = list(self.games)
        point: dict[str, Any] = {"frames": self.frames_of(), "games": self.n_games}
        for name in KEYPOINTS:
            point[name] = float(np.mean([g[name] for g in games])) if games else 0.0
        point["rooms"] = float(np.mean([g["rooms"] for g in games])) if games else 0.0
        scores = [g["score"] for g in games if "score" in g]
        point["score"] = float(np.mean(scores)) if scores else 0.0
        # the (executor's) policy entropy at its last update, in nats (ln 18 = 2.89 is uniform):
        # whether a rate that falls goes with a policy that has stopped exploring
        model = getattr(self, "model", None)
        entropy_loss = None if model is None else model.logger.name_to_value.get("train/entropy_loss")
        if entropy_loss is not None:
            point["entropy"] = -float(entropy_loss)
        if self.learner is not None:
            targets = self.learner.targets
            point["n_macros"] = int(self.learner.graph.n_macros)
            point["n_targets"] = len(targets)
            point["stage"] = int(targets.stage)
            # HC-explore's attempts at each target and its successes, cumulative (differences
            # between points give the executor's success per target over time)
            point["tallies"] = {str(target): list(tally) for target, tally in sorted(targets.tallies.items())}
        return point


def _game_env() -> gym.Env:
    return LifeLossEndsEpisode(MontezumaKeyPoints(Monitor(make_task_env(ENV_ID))))


def _random_play(seed: int, frames: int, record_every: int) -> KeyPointCurve:
    env = _game_env()
    env.reset(seed=seed)
    env.action_space.seed(seed)
    steps = 0
    curve = KeyPointCurve(lambda: steps, record_every)
    for steps in range(1, frames + 1):
        _, _, terminated, truncated, info = env.step(env.action_space.sample())
        curve.observe([info])
        if steps % record_every == 0:
            curve.curve.append(curve.point())
        if terminated or truncated:
            env.reset()
    env.close()
    return curve


class PlainExecutorView(gym.ObservationWrapper):
    """HACL's executor image (Appendix B.3: score cropped, grey, 80x80) with no subgoal painted."""

    def __init__(self, env: gym.Env, size: int = 80) -> None:
        super().__init__(env)
        self.size = size
        self.observation_space = gym.spaces.Box(0, 255, (size, size, 1), np.uint8)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        return executor_view(observation, None, START_ROOM, self.size)


def make_ppo_env(seed: int, n_envs: int, position: bool = False) -> DummyVecEnv:
    """
    Plain PPO's env: the image HACL's executor sees, less the subgoal, and the same life-loss
    episodes, so the two differ by HACL alone. Rewards are clipped, as in SB3's Atari setup.

    :param position: report ``info["agent_position"]`` (HACL's cells with the key) for a count bonus
    """

    def make(rank: int) -> Callable[[], gym.Env]:
        def thunk() -> gym.Env:
            env: gym.Env = ClipRewardEnv(PlainExecutorView(_game_env()))
            if position:
                env = AgentPositionWrapper(env, montezuma_position_with_key)
            env.reset(seed=seed + rank)
            env.action_space.seed(seed + rank)
            return env

        return thunk

    venv = DummyVecEnv([make(i) for i in range(n_envs)])
    venv.seed(seed)
    return venv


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


def load_checkpoint(out: str, method: str, seed: int) -> Optional[dict[str, Any]]:
    """The latest checkpoint's record (``None``: none); its ``piece`` folder is complete."""
    path = os.path.join(checkpoint_dir(out, method, seed), "latest.json")
    if not os.path.exists(path):
        return None
    with open(path) as stream:
        return json.load(stream)  # type: ignore[no-any-return]


class CheckpointSettingsError(ValueError):
    """A checkpoint asked to continue under settings other than its own."""


def check_checkpoint_settings(
    folder: str, saved: dict[str, Any], settings: dict[str, Any], defaults: Optional[dict[str, Any]] = None
) -> None:
    """
    Refuse to continue a checkpoint written with other settings (a run must not mix two).

    :param folder: the checkpoint's folder (named in the error)
    :param saved: its record (:func:`load_checkpoint`); one written before settings were recorded
        is not checked
    :param settings: this run's ``n_envs``, ``record_every`` and resolved ``params``
    :param defaults: the method's defaults: a setting the checkpoint did not record (one added
        to the method since) had its default
    """
    if "settings" not in saved:
        return

    def flat(record: dict[str, Any], under: dict[str, Any]) -> dict[str, Any]:  # "param <name>", beside n_envs
        return {
            **{name: value for name, value in record.items() if name != "params"},
            **{f"param {name}": value for name, value in {**under, **record.get("params", {})}.items()},
        }

    old, new = flat(saved["settings"], defaults or {}), flat(settings, {})
    differ = [
        f"{name}: {old.get(name)!r} there, {new.get(name)!r} here"
        for name in sorted(old.keys() | new.keys())
        if old.get(name) != new.get(name)
    ]
    if differ:
        raise CheckpointSettingsError(
            f"the checkpoint {folder} was written with other settings ({'; '.join(differ)}): "
            "run with its settings to continue it, or remove the folder to start again"
        )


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
        check_checkpoint_settings(checkpoint_dir(out, method, seed), saved, settings, BASELINE_DEFAULTS.get(method))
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
    :param params: a baseline's settings over :data:`BASELINE_DEFAULTS` (``ppo-count``, ``ppo-rnd``)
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
        curve = _random_play(seed, frames, record_every)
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


def load_runs(*outs: str) -> list[dict[str, Any]]:
    """
    Every finished run under the folders ``outs``, by method (HACL first), then variant
    (:func:`run_variant`: the defaults first), then seed.
    """
    runs = []
    for out in outs:
        for method in METHODS:
            folder = os.path.join(out, method)
            if not os.path.isdir(folder):
                continue
            for name in sorted(os.listdir(folder)):
                if name.endswith(".json"):
                    with open(os.path.join(folder, name)) as stream:
                        run = json.load(stream)
                    if run.get("format") == RUN_FORMAT:
                        runs.append(run)
    return sorted(runs, key=lambda run: (METHODS.index(run["method"]), run_variant(run)[1], run["seed"]))


#: colour of each method's lines (its default settings; other settings take :data:`VARIANT_COLOURS`)
COLOURS = {"hacl": "tab:blue", "ppo": "tab:orange", "ppo-count": "tab:green", "ppo-rnd": "tab:red", "random": "tab:grey"}
#: colours of the settings other than a method's defaults, in the order they first appear
VARIANT_COLOURS = ("tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan", "black")


def run_variant(run: dict[str, Any]) -> tuple[str, tuple[tuple[str, str], ...]]:
    """
    A run's method and the settings in which it departs from the method's defaults
    (:data:`BASELINE_DEFAULTS`; a setting the run did not record had its default), as sorted
    ``(name, JSON value)`` pairs: the runs of one variant are the seeds of one line and one row group.
    """
    defaults = BASELINE_DEFAULTS.get(run["method"], {})
    params = run.get("params") or {}
    changed = {name: value for name, value in params.items() if name not in defaults or defaults[name] != value}
    return run["method"], tuple(sorted((name, json.dumps(value)) for name, value in changed.items()))


def variant_label(variant: tuple[str, tuple[tuple[str, str], ...]]) -> str:
    """A variant's name in the table and legend: the method's label, then its changed settings."""
    method, changed = variant
    return LABELS[method] + "".join(f", {name}={value}" for name, value in changed)


def _variant_colours(variants: Sequence[tuple[str, tuple[tuple[str, str], ...]]]) -> dict[Any, str]:
    colours: dict[Any, str] = {}
    extra = iter(VARIANT_COLOURS)
    for variant in variants:
        colours[variant] = COLOURS[variant[0]] if not variant[1] else next(extra, "black")
    return colours


def method_spread(runs: Sequence[dict[str, Any]], panel: str, points: int = 60) -> Optional[tuple[np.ndarray, ...]]:
    """
    One method's curve of ``panel`` over its seeds: frames, median, lowest and highest, with each
    run's curve interpolated onto a common grid up to the shortest run's end (``None``: no data).
    """
    curves = []
    for run in runs:
        xs = np.array([p["frames"] for p in run["curve"] if panel in p], dtype=float)
        ys = np.array([p[panel] for p in run["curve"] if panel in p], dtype=float)
        if len(xs) >= 2:
            curves.append((xs, ys))
    if not curves:
        return None
    end = min(xs[-1] for xs, _ in curves)
    start = max(xs[0] for xs, _ in curves)
    grid = np.linspace(start, end, points) if end > start else np.array([end])
    values = np.stack([np.interp(grid, xs, ys) for xs, ys in curves])
    return grid, np.median(values, axis=0), values.min(axis=0), values.max(axis=0)


def plot_runs(runs: Sequence[dict[str, Any]], path: str) -> None:
    """
    Key-point success rates, score and HACL's macro-states over training: one line per method
    (the median over its seeds) with the band from its lowest to its highest seed.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [*KEYPOINTS, "score", "n_macros"]
    titles = {
        "ladders": "down both ladders",
        "key": "key (+100)",
        "door": "door opened (+300)",
        "sword": "sword (+100, room below)",
        "score": "game score (mean, last 100 games)",
        "n_macros": "HACL macro-states",
    }
    figure, axes = plt.subplots(2, 3, figsize=(13, 7), sharex=True)
    groups: dict[Any, list[dict[str, Any]]] = {}
    for run in runs:
        groups.setdefault(run_variant(run), []).append(run)
    colours = _variant_colours(list(groups))
    for axis, panel in zip(axes.flat, panels, strict=True):
        for variant, mine in groups.items():
            spread = method_spread(mine, panel)
            if spread is None:
                continue
            grid, median, low, high = spread
            seeds = ",".join(str(run["seed"]) for run in mine)
            colour = colours[variant]
            axis.plot(grid / 1e6, median, color=colour, label=f"{variant_label(variant)} (seeds {seeds})")
            if len(mine) > 1:
                axis.fill_between(grid / 1e6, low, high, color=colour, alpha=0.2)
        axis.set_title(titles[panel])
        axis.grid(alpha=0.3)
        if panel in KEYPOINTS:
            axis.set_ylim(-0.03, 1.03)
            axis.set_ylabel(f"success rate, last {WINDOW} games")
    for axis in axes[1]:
        axis.set_xlabel("agent steps (M); x4 for emulator frames")
    axes.flat[0].legend(fontsize=7)
    figure.suptitle("Montezuma's Revenge on 2 CPU cores: key points of Fig. 5 (median over seeds, band: lowest to highest)")
    figure.tight_layout()
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    figure.savefig(path, dpi=90)
    plt.close(figure)


def report_markdown(runs: Sequence[dict[str, Any]], image: str) -> str:
    """The Montezuma section of docs/benchmarks.md."""

    def steps(value: Optional[int]) -> str:
        return "never" if value is None else f"{value / 1e3:,.0f}k"

    lines = [
        "| run | agent steps (emulator frames) | games | ladders | key | door | sword | best score | most rooms in a game "
        "| macro-states | agent steps/s |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for run in runs:
        last = run["curve"][-1]
        peaks = {k: max(point[k] for point in run["curve"]) for k in KEYPOINTS}
        name = f"{variant_label(run_variant(run))}, seed {run['seed']}"
        rates = " | ".join(f"{last[k]:.2f} / {peaks[k]:.2f} / {steps(run['first_reached'][k])}" for k in KEYPOINTS)
        lines.append(
            f"| {name} | {run['frames']:,} ({run['emulator_frames']:,}) | {run['games']:,} | {rates} | "
            f"{run['best_score']:.0f} | {run['most_rooms_in_a_game']} | {run.get('n_macros', '-')} | "
            f"{run['agent_steps_per_second']:.0f} |"
        )
    commands = sorted({run["command"] for run in runs})
    machine = runs[0]["machine"] if runs else ""
    dates = sorted(run["date"] for run in runs)
    text = [
        "Each key-point cell: the success rate over the last 100 games at the end of the run / its highest "
        "value during the run (measured every `record_every` agent steps) / the agent steps at the end of the "
        "first game that reached it (x4 for emulator frames). Frames count every env step, HACL's graph "
        "seeding included.",
        "",
        *lines,
        "",
        f"![Montezuma key points]({image})",
        "",
        f"Machine: {machine}; runs {dates[0]} to {dates[-1]}" if dates else "",
        "",
        "Commands:",
        "",
        *[f"    {command}" for command in commands],
    ]
    return "\n".join(text) + "\n"


def _study(path: str, image: Optional[str], min_attempts: int) -> int:
    from sb3_hacl_bench.study import plot_study, study_markdown

    if min_attempts < 1:
        raise SystemExit(f"--min-attempts must be at least 1, got {min_attempts}")
    try:
        with open(path) as stream:
            run = json.load(stream)
        text = study_markdown(run, min_attempts)
        print(text, end="")
        if image:
            plot_study(run, image, min_attempts)
            print(f"wrote {image}")
    except (OSError, json.JSONDecodeError, KeyError, ValueError) as error:
        raise SystemExit(f"study: cannot read {path}: {error}") from None
    return 0


def main(argv: Optional[Sequence[str]] = None) -> int:
    from sb3_hacl.cli import _param

    parser = argparse.ArgumentParser(prog="python -m sb3_hacl_bench.montezuma", description=__doc__.split("\n\n")[0])
    commands = parser.add_subparsers(dest="command", required=True)
    run = commands.add_parser("run", help="one run (skipped if its JSON exists)")
    run.add_argument("--method", choices=METHODS, required=True)
    run.add_argument("--seed", type=int, default=0)
    run.add_argument("--frames", type=int, default=1_000_000, help="agent steps (default: 1M = 4M emulator frames)")
    run.add_argument("--n-envs", type=int, default=10)
    run.add_argument("--record-every", type=int, default=25_000)
    run.add_argument("--threads", type=int, default=None)
    run.add_argument(
        "--param",
        type=_param,
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a baseline's setting (repeatable; JSON values)",
    )
    run.add_argument(
        "--checkpoint-every",
        type=int,
        default=None,
        help="agent steps between checkpoints; run the same command again to continue a killed run",
    )
    run.add_argument("--out", default="docs/results/montezuma")
    report = commands.add_parser("report", help="plot and markdown table of the finished runs")
    report.add_argument("dir", nargs="+", help="folders of runs (one table; a method's other settings are rows of their own)")
    report.add_argument("--img", default="docs/img")
    report.add_argument("--png", default="montezuma_keypoints.png", help="the plot's file name in --img")
    report.add_argument(
        "--md", default=None, help="where to write the table (default: the first folder's report.md, for docs/benchmarks.md)"
    )
    study = commands.add_parser("study", help="HACL's success per target over a finished run (markdown; --img: a heat map)")
    study.add_argument("run", help="a HACL run's JSON")
    study.add_argument("--img", default=None, help="where to write the heat map (PNG)")
    study.add_argument("--min-attempts", type=int, default=5, help="the fewest attempts for a window's rate")
    args = parser.parse_args(argv)
    if args.command == "study":
        return _study(args.run, args.img, args.min_attempts)
    if args.command == "run":
        if os.path.exists(run_path(args.out, args.method, args.seed)):
            print(f"{run_path(args.out, args.method, args.seed)} exists: skipped")
            return 0
        try:
            result = run_montezuma(
                args.method,
                args.seed,
                args.frames,
                args.out,
                args.n_envs,
                args.record_every,
                args.threads,
                dict(args.param),
                args.checkpoint_every,
            )
        except CheckpointSettingsError as error:
            parser.error(str(error))  # exits 2, as for any bad argument
        print(json.dumps({k: result[k] for k in ("method", "seed", "frames", "wall_seconds", "first_reached")}))
        return 0
    return _report(args.dir, args.img, args.png, args.md)


def _report(folders: Sequence[str], img: str, png: str, md: Optional[str]) -> int:
    if os.path.basename(png) != png or not png.endswith(".png"):
        raise SystemExit(f"--png must be a file name ending in .png (it goes into --img), got {png!r}")
    runs = load_runs(*folders)
    if not runs:
        raise SystemExit(f"no Montezuma runs under {' '.join(folders)}")
    image = os.path.join(img, png)
    plot_runs(runs, image)
    # the first folder's report.md goes into docs/benchmarks.md, whose images are under img/; a
    # table written elsewhere links the plot from where it lies
    link = f"img/{png}" if md is None else os.path.relpath(image, os.path.dirname(os.path.abspath(md)))
    md = md or os.path.join(folders[0], "report.md")
    atomic_write_text(md, report_markdown(runs, link))
    print(f"wrote {image} and {md}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
