"""
The CPU benchmark of Montezuma's Revenge (issue 6): HACL+PPO against plain PPO over a fixed
budget, recording the four key points of the paper's Fig. 5 over training, as one JSON per run.

    python -m sb3_hacl.bench.montezuma run --method hacl --seed 0 --frames 1000000 --out DIR
    python -m sb3_hacl.bench.montezuma report DIR --img docs/img

Frames are agent steps (one ``env.step`` of ``ALE/MontezumaRevenge-v5``, i.e. 4 emulator frames);
every one is counted, HACL's graph seeding included, and neither method takes hidden steps (no
no-op starts, no fire-on-reset, no step on life loss).
"""

from __future__ import annotations

import argparse
import json
import os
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
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_hacl.bench.cells import _versions, machine_description
from sb3_hacl.envs import make_task_env
from sb3_hacl.envs.montezuma import (
    KEYPOINTS,
    KEYPOINTS_KEY,
    START_ROOM,
    LifeLossEndsEpisode,
    MontezumaKeyPoints,
    executor_view,
)
from sb3_hacl.hacl import HACL, IMAGE_EXECUTOR_DEFAULTS
from sb3_hacl.io_utils import atomic_write_text

ENV_ID = "ALE/MontezumaRevenge-v5"
#: ``random``: uniform random actions on the same env, the reference for what play finds by chance
METHODS = ("hacl", "ppo", "random")
RUN_FORMAT = "sb3-hacl/montezuma-run"
LABELS = {"hacl": "HACL+PPO", "ppo": "PPO", "random": "random play"}
#: games over which the key-point success rates are taken (as ``hacl/keypoint/*``)
WINDOW = 100


def run_path(out: str, method: str, seed: int) -> str:
    return os.path.join(out, method, f"seed{seed}.json")


class KeyPointCurve(BaseCallback):
    """
    Every ``record_every`` agent steps, the key-point success rates over the last
    :data:`WINDOW` games, the games so far, rooms visited and (for HACL) the graph's size; and the
    frames at the end of the first game that reached each key point.

    :param frames_of: the run's frames so far (HACL adds its graph seeding)
    :param record_every: agent steps between curve points
    :param learner: HACL's learner, for the macro-state and target counts
    """

    def __init__(self, frames_of: Callable[[], int], record_every: int, learner: Any = None) -> None:
        super().__init__()
        self.frames_of, self.record_every, self.learner = frames_of, record_every, learner
        self.games: deque[dict[str, Any]] = deque(maxlen=WINDOW)
        self.n_games = 0
        self.first: dict[str, Optional[int]] = dict.fromkeys(KEYPOINTS)
        self.most_rooms = 0
        self.best_score = 0.0
        self.curve: list[dict[str, Any]] = []
        self._next = record_every

    def _on_step(self) -> bool:
        self.observe(self.locals["infos"])
        if self.num_timesteps >= self._next:
            self._next += self.record_every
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

    def point(self) -> dict[str, Any]:
        games = list(self.games)
        point: dict[str, Any] = {"frames": self.frames_of(), "games": self.n_games}
        for name in KEYPOINTS:
            point[name] = float(np.mean([g[name] for g in games])) if games else 0.0
        point["rooms"] = float(np.mean([g["rooms"] for g in games])) if games else 0.0
        scores = [g["score"] for g in games if "score" in g]
        point["score"] = float(np.mean(scores)) if scores else 0.0
        if self.learner is not None:
            point["n_macros"] = int(self.learner.graph.n_macros)
            point["n_targets"] = len(self.learner.targets)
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


def make_ppo_env(seed: int, n_envs: int) -> DummyVecEnv:
    """
    Plain PPO's env: the image HACL's executor sees, less the subgoal, and the same life-loss
    episodes, so the two differ by HACL alone. Rewards are clipped, as in SB3's Atari setup.
    """

    def make(rank: int) -> Callable[[], gym.Env]:
        def thunk() -> gym.Env:
            env = ClipRewardEnv(PlainExecutorView(_game_env()))
            env.reset(seed=seed + rank)
            env.action_space.seed(seed + rank)
            return env

        return thunk

    venv = DummyVecEnv([make(i) for i in range(n_envs)])
    venv.seed(seed)
    return venv


def run_montezuma(
    method: str,
    seed: int,
    frames: int,
    out: str,
    n_envs: int = 10,
    record_every: int = 25_000,
    threads: Optional[int] = None,
) -> dict[str, Any]:
    """
    One run, written atomically to ``run_path(out, method, seed)``; returns its result.

    :param method: ``"hacl"`` (preset ``montezuma``, PPO executor with
        :data:`~sb3_hacl.hacl.IMAGE_EXECUTOR_DEFAULTS`), ``"ppo"`` (the same PPO settings and image,
        CnnPolicy) or ``"random"``
    :param seed: the run's seed
    :param frames: agent steps in all (HACL's graph seeding included)
    :param out: results folder
    :param n_envs: parallel envs (Table B.4: 10, one of them HC-explore for HACL)
    :param record_every: agent steps between curve points
    :param threads: torch threads (default: torch's choice)
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    for name, value in (("frames", frames), ("n_envs", n_envs), ("record_every", record_every)):
        if not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be a positive integer, got {value!r}")
    import torch

    if threads is not None:
        torch.set_num_threads(threads)
    start = time.time()
    extra: dict[str, Any] = {}
    if method == "hacl":
        # one process: two runs at a time already fill this machine's two cores
        agent = HACL(ENV_ID, algo="ppo", n_envs=n_envs, vec_env="dummy", seed=seed)
        agent.seed_graph()
        curve = KeyPointCurve(lambda: agent.frames, record_every, agent.learner)
        agent.learn(frames, callback=curve)
        done_frames = agent.frames
        extra = {
            "config": agent.config.to_dict(),
            "seed_frames": agent.learner.seed_frames,
            "n_macros": agent.learner.graph.n_macros,
            "n_targets": len(agent.learner.targets),
            "stage": agent.learner.targets.stage,
        }
        executor_kwargs = {**IMAGE_EXECUTOR_DEFAULTS["ppo"]}
        agent.close()
    elif method == "random":
        executor_kwargs = {}
        curve = _random_play(seed, frames, record_every)
        done_frames = frames
    else:
        executor_kwargs = {**IMAGE_EXECUTOR_DEFAULTS["ppo"]}
        model = PPO("CnnPolicy", make_ppo_env(seed, n_envs), seed=seed, verbose=0, **executor_kwargs)
        curve = KeyPointCurve(lambda: int(model.num_timesteps), record_every)
        model.learn(frames, callback=curve)
        done_frames = int(model.num_timesteps)
        model.get_env().close()  # type: ignore[union-attr]
    wall = time.time() - start
    curve.curve.append(curve.point())
    result = {
        "format": RUN_FORMAT,
        "command": f"python -m sb3_hacl.bench.montezuma run --method {method} --seed {seed} --frames {frames} "
        f"--n-envs {n_envs} --record-every {record_every}" + (f" --threads {threads}" if threads else ""),
        "method": method,
        "seed": seed,
        "env_id": ENV_ID,
        "budget": frames,
        "frames": done_frames,
        "emulator_frames": 4 * done_frames,
        "n_envs": n_envs,
        "executor_kwargs": executor_kwargs,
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
        **extra,
    }
    path = run_path(out, method, seed)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    atomic_write_text(path, json.dumps(result, indent=1) + "\n")
    return result


def load_runs(out: str) -> list[dict[str, Any]]:
    """Every finished run under ``out``, HACL first, by seed."""
    runs = []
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
    return sorted(runs, key=lambda run: (METHODS.index(run["method"]), run["seed"]))


def plot_runs(runs: Sequence[dict[str, Any]], path: str) -> None:
    """Key-point success rates over training, one line per run, and HACL's macro-state count."""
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
    hacl_colours = ["tab:blue", "tab:green", "tab:purple", "tab:red", "tab:brown"]
    for axis, panel in zip(axes.flat, panels, strict=True):
        for run in runs:
            xs = [p["frames"] / 1e6 for p in run["curve"] if panel in p]
            ys = [p[panel] for p in run["curve"] if panel in p]
            if not xs:
                continue
            if run["method"] == "hacl":
                colour, style = hacl_colours[run["seed"] % len(hacl_colours)], "-"
            else:
                colour, style = ("tab:orange", "--") if run["method"] == "ppo" else ("tab:grey", ":")
            axis.plot(xs, ys, style, color=colour, label=f"{LABELS[run['method']]} seed {run['seed']}")
        axis.set_title(titles[panel])
        axis.grid(alpha=0.3)
        if panel in KEYPOINTS:
            axis.set_ylim(-0.03, 1.03)
            axis.set_ylabel(f"success rate, last {WINDOW} games")
    for axis in axes[1]:
        axis.set_xlabel("agent steps (M); x4 for emulator frames")
    axes.flat[0].legend(fontsize=8)
    figure.suptitle("Montezuma's Revenge on 2 CPU cores: key points of Fig. 5 over training")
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
        name = f"{LABELS[run['method']]}, seed {run['seed']}"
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


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sb3_hacl.bench.montezuma", description=__doc__.split("\n\n")[0])
    commands = parser.add_subparsers(dest="command", required=True)
    run = commands.add_parser("run", help="one run (skipped if its JSON exists)")
    run.add_argument("--method", choices=METHODS, required=True)
    run.add_argument("--seed", type=int, default=0)
    run.add_argument("--frames", type=int, default=1_000_000, help="agent steps (default: 1M = 4M emulator frames)")
    run.add_argument("--n-envs", type=int, default=10)
    run.add_argument("--record-every", type=int, default=25_000)
    run.add_argument("--threads", type=int, default=None)
    run.add_argument("--out", default="docs/results/montezuma")
    report = commands.add_parser("report", help="plot and markdown table of the finished runs")
    report.add_argument("dir")
    report.add_argument("--img", default="docs/img")
    args = parser.parse_args(argv)
    if args.command == "run":
        if os.path.exists(run_path(args.out, args.method, args.seed)):
            print(f"{run_path(args.out, args.method, args.seed)} exists: skipped")
            return 0
        result = run_montezuma(args.method, args.seed, args.frames, args.out, args.n_envs, args.record_every, args.threads)
        print(json.dumps({k: result[k] for k in ("method", "seed", "frames", "wall_seconds", "first_reached")}))
        return 0
    runs = load_runs(args.dir)
    if not runs:
        raise SystemExit(f"no Montezuma runs under {args.dir}")
    image = os.path.join(args.img, "montezuma_keypoints.png")
    plot_runs(runs, image)
    atomic_write_text(os.path.join(args.dir, "report.md"), report_markdown(runs, "img/montezuma_keypoints.png"))
    print(f"wrote {image} and {os.path.join(args.dir, 'report.md')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
