"""
The hierarchy's learning check (issue 3): HACL on a task over several seeds, each until the exactly
optimal policy or the frame budget, and flat SB3 baselines with the same budget. Two runs at a time,
one torch thread each. Raw per-run JSON and a summary JSON are written to --out.

    .venv/bin/python scripts/learning_check.py hacl --env HACL/Maze15-v0 --seeds 0 1 2 3 4 --budget 2000000
    .venv/bin/python scripts/learning_check.py flat --env HACL/Maze15-v0 --algo ppo --seeds 0 --budget 2000000
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def run_hacl(env: str, algo: str, seed: int, budget: int, out: str, extra: list[str]) -> dict:
    run_dir = os.path.join(out, f"{env.replace('/', '_')}-{algo}-seed{seed}")
    command = [
        sys.executable,
        "-m",
        "sb3_hacl.cli",
        "train",
        "--env",
        env,
        "--algo",
        algo,
        "--seed",
        str(seed),
        "--timesteps",
        str(budget),
        "--stop-on-solve",
        "--no-progress-bar",
        "--threads",
        "1",
        "--out",
        run_dir,
        *extra,
    ]
    start = time.time()
    proc = subprocess.run(command, capture_output=True, text=True, cwd=ROOT)
    if proc.returncode != 0:
        return {"seed": seed, "error": proc.stderr[-2000:]}
    with open(os.path.join(run_dir, "summary.json")) as stream:
        summary = json.load(stream)
    return {
        "seed": seed,
        "solved_at_frames": summary["solved_at_frames"],
        "frames": summary["frames"],
        "seed_frames": summary["seed_frames"],
        "wall_seconds": round(time.time() - start, 1),
        "evaluation": summary["evaluation"],
        "stages": len(summary["curriculum"]),
        "command": " ".join(command[1:]),
    }


def run_flat(env: str, algo: str, seed: int, budget: int, out: str, check_freq: int) -> dict:
    """Flat SB3 on the raw task; exact optimality checked every check_freq steps."""
    import gymnasium as gym
    import numpy as np
    import torch
    from stable_baselines3 import A2C, DQN, PPO
    from stable_baselines3.common.callbacks import BaseCallback

    import sb3_hacl  # noqa: F401
    from sb3_hacl.envs import GridMazeEnv, is_optimal_chain_policy, is_optimal_maze_policy

    torch.set_num_threads(1)
    algo_class = {"ppo": PPO, "a2c": A2C, "dqn": DQN}[algo]
    from sb3_hacl.hacl import EXECUTOR_DEFAULTS

    kwargs = EXECUTOR_DEFAULTS[algo]  # the same hyperparameters as HACL's executor
    n_envs = 1 if algo == "dqn" else 6
    model = algo_class("MlpPolicy", _vec(env, n_envs, seed), seed=seed, verbose=0, **kwargs)
    probe = gym.make(env)

    def step_fn(obs, state):
        action, _ = model.predict(obs, deterministic=True)
        return int(action), state

    checks = []

    class Check(BaseCallback):
        def _on_step(self) -> bool:
            if self.n_calls % max(1, check_freq // self.training_env.num_envs) == 0:
                if isinstance(probe.unwrapped, GridMazeEnv):
                    optimal = is_optimal_maze_policy(step_fn, probe).optimal
                else:
                    optimal = is_optimal_chain_policy(step_fn, probe.unwrapped.n_states).optimal
                returns = [ep["r"] for ep in self.model.ep_info_buffer] or [0.0]
                checks.append(
                    {"frames": int(self.num_timesteps), "optimal": bool(optimal), "mean_return": float(np.mean(returns))}
                )
                if optimal:
                    return False
            return True

    start = time.time()
    model.learn(budget, callback=Check())
    solved = next((c["frames"] for c in checks if c["optimal"]), None)
    result = {
        "seed": seed,
        "algo": algo,
        "env": env,
        "budget": budget,
        "solved_at_frames": solved,
        "frames": int(model.num_timesteps),
        "wall_seconds": round(time.time() - start, 1),
        "final_mean_return": checks[-1]["mean_return"] if checks else None,
        "checks": checks,
    }
    os.makedirs(out, exist_ok=True)
    with open(os.path.join(out, f"flat-run-{env.replace('/', '_')}-{algo}-seed{seed}.json"), "w") as stream:
        json.dump(result, stream, indent=1)
    return result


def _vec(env: str, n_envs: int, seed: int):
    from stable_baselines3.common.env_util import make_vec_env

    import sb3_hacl  # noqa: F401

    return make_vec_env(env, n_envs=n_envs, seed=seed)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("mode", choices=["hacl", "flat"])
    parser.add_argument("--env", required=True)
    parser.add_argument("--algo", default="ppo")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--budget", type=int, default=2_000_000)
    parser.add_argument("--parallel", type=int, default=2)
    parser.add_argument("--check-freq", type=int, default=20_000, help="flat: steps between optimality checks")
    parser.add_argument("--out", default=os.path.join(ROOT, "docs", "results", "hierarchy"))
    args, extra = parser.parse_known_args()  # anything else goes to 'sb3-hacl train'
    extra = [a for a in extra if a != "--"]
    os.makedirs(args.out, exist_ok=True)
    if args.mode == "hacl":
        with ThreadPoolExecutor(args.parallel) as pool:
            runs = list(pool.map(lambda s: run_hacl(args.env, args.algo, s, args.budget, args.out, extra), args.seeds))
    else:
        import multiprocessing as mp

        with mp.get_context("spawn").Pool(args.parallel) as pool:
            runs = pool.starmap(
                run_flat, [(args.env, args.algo, s, args.budget, args.out, args.check_freq) for s in args.seeds]
            )
    solved = [r["solved_at_frames"] for r in runs if r.get("solved_at_frames") is not None]
    summary = {
        "mode": args.mode,
        "env": args.env,
        "algo": args.algo,
        "seeds": args.seeds,
        "budget": args.budget,
        "extra_args": extra,
        "solved": f"{len(solved)}/{len(runs)}",
        "frames_to_solve": [r.get("solved_at_frames") for r in runs],
        "machine": f"{platform.node()} {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}",
        "date": time.strftime("%Y-%m-%d %H:%M"),
        "command": " ".join(sys.argv),
        "runs": runs,
    }
    seeds = f"seeds{args.seeds[0]}-{args.seeds[-1]}" if len(args.seeds) > 1 else f"seed{args.seeds[0]}"
    name = f"{args.mode}-{args.env.replace('/', '_')}-{args.algo}-{seeds}.json"
    with open(os.path.join(args.out, name), "w") as stream:
        json.dump(summary, stream, indent=1)
    print(json.dumps({k: summary[k] for k in ("env", "algo", "solved", "frames_to_solve")}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
