"""
Training throughput: HACL with an SB3 executor against the same SB3 algorithm on the raw task,
same n_envs, network and PPO settings, measured one after the other in one process (repeated,
alternating, to spread machine drift over all). HACL runs with what a user gets: no config
(``auto``, the default) and the task's tuned planner preset (``maze15-plan``; the chain's own
preset, which has no planner). Each repeat's ratio is taken against the plain run of the same
repeat: of SB3 steps per second (``ratio_*``), and of env frames per second (``frame_ratio_mean``),
which also counts the explorers' random walks (``probe_walk``), env steps that are not SB3 steps.
Also the wrappers' per-step cost against the raw env.

    .venv/bin/python scripts/throughput.py --env HACL/Maze15-v0 --steps 100000 --repeats 2
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from typing import Optional

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env

import sb3_hacl
from sb3_hacl.hacl import EXECUTOR_DEFAULTS, HACL
from sb3_hacl.io_utils import atomic_write_text
from sb3_hacl.wrappers import make_hacl_env

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def task_configs(env_id: str) -> dict[str, Optional[str]]:
    """``auto`` (no config) and the task's planner preset where it has one, else its own preset."""
    preset = sb3_hacl.presets.TASK_PRESETS[env_id]
    if f"{preset}-plan" in sb3_hacl.presets.PRESETS:
        preset = f"{preset}-plan"
    return {"auto": None, preset: preset}


def time_hacl(env_id: str, steps: int, seed: int, config: Optional[str]) -> tuple[float, float]:
    """SB3 steps per second, and env frames per second (the explorers' random walks included)."""
    agent = HACL(env_id, algo="ppo", config=config, seed=seed)
    agent.seed_graph()  # seeding is not training: time learn() only
    walked = agent.learner.walk_frames
    start = time.perf_counter()
    agent.model.learn(steps, callback=agent.callback)
    elapsed = time.perf_counter() - start
    walked = agent.learner.walk_frames - walked
    agent.close()
    return steps / elapsed, (steps + walked) / elapsed


def time_flat(env_id: str, steps: int, seed: int) -> float:
    model = PPO("MlpPolicy", make_vec_env(env_id, n_envs=6, seed=seed), seed=seed, verbose=0, **EXECUTOR_DEFAULTS["ppo"])
    start = time.perf_counter()
    model.learn(steps)
    elapsed = time.perf_counter() - start
    model.env.close()
    return steps / elapsed


def _seconds_for_random_steps(env: gym.Env, actions: np.ndarray) -> float:
    env.reset(seed=0)
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(int(action))
        if terminated or truncated:
            env.reset()
    return time.perf_counter() - start


def wrapper_step_cost(env_id: str, steps: int) -> dict[str, float]:
    """Microseconds per random step: the raw task env, and the whole HACL wrapper stack on it."""
    actions = np.random.default_rng(0).integers(4 if "Maze" in env_id else 2, size=steps)
    raw_time = _seconds_for_random_steps(gym.make(env_id), actions)
    preset = sb3_hacl.presets.get_preset(sb3_hacl.presets.TASK_PRESETS[env_id]).replace(seed_episodes=20)
    wrapped = make_hacl_env(gym.make(env_id), preset)
    wrapped.seed_graph(seed=0)
    wrapped_time = _seconds_for_random_steps(wrapped, actions)
    return {"raw_us_per_step": 1e6 * raw_time / steps, "wrapped_us_per_step": 1e6 * wrapped_time / steps}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="HACL/Maze15-v0")
    parser.add_argument("--steps", type=int, default=100_000)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--out", default=os.path.join(ROOT, "docs", "results", "throughput.json"))
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    configs = task_configs(args.env)
    hacl: dict[str, list[float]] = {name: [] for name in configs}
    frames: dict[str, list[float]] = {name: [] for name in configs}
    plain = []
    for repeat in range(args.repeats):  # alternate, so that machine drift hits all three alike
        plain.append(time_flat(args.env, args.steps, repeat))
        for name, config in configs.items():
            steps_per_s, frames_per_s = time_hacl(args.env, args.steps, repeat, config)
            hacl[name].append(steps_per_s)
            frames[name].append(frames_per_s)

    def over_plain(runs: dict[str, list[float]]) -> dict[str, list[float]]:
        return {layout: [h / p for h, p in zip(values, plain, strict=True)] for layout, values in runs.items()}

    ratios, frame_ratios = over_plain(hacl), over_plain(frames)
    result = {
        "env": args.env,
        "steps": args.steps,
        "repeats": args.repeats,
        "torch_threads": args.threads,
        "n_envs": 6,
        "executor": "PPO",
        "ppo_kwargs": {k: str(v) for k, v in EXECUTOR_DEFAULTS["ppo"].items()},
        "hacl_steps_per_s": hacl,
        "plain_steps_per_s": plain,
        "ratio_per_repeat": ratios,
        "ratio_mean": {layout: float(np.mean(values)) for layout, values in ratios.items()},
        "ratio_min": {layout: float(np.min(values)) for layout, values in ratios.items()},
        # env frames per second, the walks' random actions (probe_walk) included: plain PPO's are its steps
        "hacl_frames_per_s": frames,
        "frame_ratio_mean": {layout: float(np.mean(values)) for layout, values in frame_ratios.items()},
        "wrapper_cost": wrapper_step_cost(args.env, 50_000),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
        f"torch {torch.__version__}",
        "date": time.strftime("%Y-%m-%d %H:%M"),
        "command": "python scripts/throughput.py "
        + " ".join(f"--{k.replace('_', '-')} {v}" for k, v in vars(args).items() if k != "out"),
    }
    os.makedirs(os.path.dirname(args.out), exist_ok=True)
    atomic_write_text(args.out, json.dumps(result, indent=1))
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
