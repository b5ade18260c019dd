"""
Memory over a long run: HACL+PPO on Maze20, the resident set size (current and peak) and the
size of every growing container when the executor has taken the given numbers of steps (the
graph's seeding frames come on top), as JSON.

    .venv/bin/python scripts/memory_check.py --steps 100000 1000000 --seed 0 --out docs/results/memory.json

Without --out it only prints, so a trial run never overwrites the committed result.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import time

import torch
from stable_baselines3.common.callbacks import BaseCallback

import sb3_hacl
from sb3_hacl import HACL
from sb3_hacl.io_utils import atomic_write_text

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def current_rss_mib() -> float:
    with open("/proc/self/statm") as stream:
        pages = int(stream.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def peak_rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # kilobytes on Linux


class Probe(BaseCallback):
    """Record memory and container sizes when the executor's step count passes each mark."""

    def __init__(self, agent: HACL, marks: list[int]) -> None:
        super().__init__()
        self.agent, self.marks, self.records = agent, sorted(marks), []

    def _on_step(self) -> bool:
        if self.marks and self.num_timesteps >= self.marks[0]:
            self.marks.pop(0)
            self.records.append(self.snapshot())
        return True

    def snapshot(self) -> dict:
        learner = self.agent.learner
        env = self.agent.env
        recorders = [len(e.env._buffer) for e in env.envs]  # GraphRecorder below each option wrapper
        return {
            "executor_steps": self.num_timesteps,
            "frames": self.agent.frames,
            "rss_mib": round(current_rss_mib(), 1),
            "peak_rss_mib": round(peak_rss_mib(), 1),
            "n_macros": learner.graph.n_macros,
            "n_targets": len(learner.targets),
            "stage_history": len(learner.targets.history),
            "option_stats": len(learner._option_stats),
            "pending_decisions": sum(len(p) for p in learner._pending.values()),
            "nearest_cache": len(learner.graph._cache),
            "recorder_buffers_max": max(recorders),
            "callback_returns": len(self.agent.callback._returns),
            "ep_info_buffer": len(self.agent.model.ep_info_buffer or []),
        }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="HACL/Maze20-v0")
    parser.add_argument("--steps", type=int, nargs="+", default=[100_000, 1_000_000])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--out", default=None, help="JSON to write (default: print only; the committed one is docs/results/memory.json)"
    )
    args = parser.parse_args()
    torch.set_num_threads(1)
    agent = HACL(args.env, algo="ppo", seed=args.seed)
    probe = Probe(agent, args.steps)
    start = time.time()
    agent.learn(agent.seed_graph() + max(args.steps), callback=probe)
    steps = " ".join(map(str, args.steps))
    result = {
        "command": f"python scripts/memory_check.py --env {args.env} --steps {steps} --seed {args.seed}",
        "env": args.env,
        "executor": "PPO (sb3_hacl.hacl.EXECUTOR_DEFAULTS), 6 DummyVecEnv envs, the task's preset",
        "records": probe.records,
        "wall_seconds": round(time.time() - start, 1),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
        f"torch {torch.__version__}",
        "sb3_hacl": sb3_hacl.__version__,
        "date": time.strftime("%Y-%m-%d %H:%M"),
    }
    if args.out:
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        atomic_write_text(args.out, json.dumps(result, indent=1))
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
