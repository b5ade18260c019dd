"""
Where HACL+PPO's time goes against plain PPO's: both trained for the same steps under cProfile,
in one process, and their time split into the same buckets (what the issue's "the note says what
limits it, with a profile" asks). The buckets are cumulative times of named functions, so they
nest: ``env step`` holds ``HACL wrappers``, which holds nothing of PPO's.

    .venv/bin/python scripts/throughput_profile.py --env HACL/Maze15-v0 --steps 30000

A profile slows Python code more than torch's C++ kernels, so the shares are of profiled time:
they say which parts grow, not the unprofiled ratio (``scripts/throughput.py`` measures that).
"""

from __future__ import annotations

import argparse
import cProfile
import inspect
import json
import os
import platform
import pstats
import time
from typing import Optional

import gymnasium as gym
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env

from sb3_hacl.hacl import EXECUTOR_DEFAULTS, HACL
from sb3_hacl.io_utils import atomic_write_text

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

#: bucket -> (file suffix, function name): cumulative time of that function
BUCKETS = {
    "collect_rollouts": ("on_policy_algorithm.py", "collect_rollouts"),
    "train (PPO updates)": ("ppo.py", "train"),
    "env step (VecEnv.step_wait, every wrapper)": ("dummy_vec_env.py", "step_wait"),
    "HACL option wrapper (and every env below it)": ("option.py", "step"),
    "HACL graph recorder (and below)": ("recorder.py", "step"),
    "HACL position wrapper (and below)": ("position.py", "step"),
    "Monitor (and below)": ("monitor.py", "step"),
    "executor observation build": ("observation.py", "build"),
    "callback on_step (all callbacks)": ("callbacks.py", "on_step"),
    "HACL callback _on_step": ("sb3_hacl/callbacks.py", "_on_step"),
    "infos deep-copied by DummyVecEnv": ("copy.py", "deepcopy"),
    "policy forward in rollouts": ("policies.py", "forward"),
}


def bucket_times(stats: pstats.Stats, buckets: dict[str, tuple[str, str]]) -> dict[str, float]:
    """Cumulative seconds of each bucket's function (the outermost call: recursion counted once)."""
    out = dict.fromkeys(buckets, 0.0)
    for (filename, _, function), (_, _, _, cumulative, callers) in stats.stats.items():  # type: ignore[attr-defined]
        for bucket, (suffix, name) in buckets.items():
            if function == name and filename.endswith(suffix):
                # a recursive function's cumulative time counts its outermost calls only
                outer = sum(c[3] for caller, c in callers.items() if caller[2] != name)
                out[bucket] += outer if name == "deepcopy" else cumulative
    return out


def profile(run, steps: int, buckets: dict[str, tuple[str, str]]) -> tuple[float, dict[str, float]]:
    profiler = cProfile.Profile()
    start = time.perf_counter()
    profiler.runcall(run, steps)
    elapsed = time.perf_counter() - start
    return elapsed, bucket_times(pstats.Stats(profiler), buckets)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="HACL/Maze15-v0")
    parser.add_argument("--steps", type=int, default=30_000)
    parser.add_argument("--preset", default=None, help="HACL preset (default: auto)")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)
    task = gym.make(args.env).unwrapped
    buckets = {**BUCKETS, "task env step": (os.path.basename(inspect.getsourcefile(type(task)) or "?"), "step")}
    plain = PPO("MlpPolicy", make_vec_env(args.env, n_envs=6, seed=0), seed=0, verbose=0, **EXECUTOR_DEFAULTS["ppo"])
    agent = HACL(args.env, algo="ppo", config=args.preset, seed=0)
    agent.seed_graph()  # seeding is not training

    def run_hacl(steps: int) -> None:
        agent.model.learn(steps, callback=agent.callback)

    results: dict[str, dict[str, object]] = {}
    for name, run in (("plain PPO", plain.learn), ("HACL+PPO", run_hacl)):
        elapsed, times = profile(run, args.steps, buckets)
        results[name] = {
            "profiled_seconds": elapsed,
            "profiled_us_per_step": 1e6 * elapsed / args.steps,
            "buckets_us_per_step": {k: 1e6 * v / args.steps for k, v in times.items()},
        }
    agent.close()
    plain.env.close()
    hacl_buckets: dict[str, float] = results["HACL+PPO"]["buckets_us_per_step"]  # type: ignore[assignment]
    plain_buckets: dict[str, float] = results["plain PPO"]["buckets_us_per_step"]  # type: ignore[assignment]
    result = {
        "env": args.env,
        "preset": args.preset or "auto",
        "steps": args.steps,
        "results": results,
        "extra_us_per_step": {k: hacl_buckets[k] - plain_buckets[k] for k in buckets},
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
        f"torch {torch.__version__}",
        "date": time.strftime("%Y-%m-%d %H:%M"),
        "command": f"python scripts/throughput_profile.py --env {args.env} --steps {args.steps}"
        + (f" --preset {args.preset}" if args.preset else ""),
    }
    out: Optional[str] = args.out
    if out:
        os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
        atomic_write_text(out, json.dumps(result, indent=1))
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
