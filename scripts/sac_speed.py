"""
SAC on HACL/PointMaze15-v0: env steps per second with SB3's defaults and with cheaper frames
(more envs, fewer gradient steps per step, smaller networks). Writes docs/results/pointmaze/sac-speed.json.

    python scripts/sac_speed.py
"""

from __future__ import annotations

import json
import os
import platform
import time

import torch
from stable_baselines3 import SAC
from stable_baselines3.common.env_util import make_vec_env

import sb3_hacl  # noqa: F401  (registers HACL/PointMaze15-v0)

SMALL = {"policy_kwargs": {"net_arch": [64, 64]}, "train_freq": 4, "batch_size": 128}
SETTINGS = [
    ("sb3-defaults", 1, {}),
    ("small-4envs-tf4", 4, {**SMALL, "gradient_steps": 4}),
    ("small-4envs-tf4-g1", 4, {**SMALL, "gradient_steps": 1}),
]


def main() -> None:
    torch.set_num_threads(1)
    results = []
    for name, n_envs, kwargs in SETTINGS:
        venv = make_vec_env("HACL/PointMaze15-v0", n_envs=n_envs, seed=0)
        model = SAC("MultiInputPolicy", venv, seed=0, learning_starts=500, verbose=0, **json.loads(json.dumps(kwargs)))
        model.learn(500)
        start = time.time()
        model.learn(3000, reset_num_timesteps=False)
        speed = round(3000 / (time.time() - start), 1)
        results.append({"setting": name, "n_envs": n_envs, "kwargs": kwargs, "steps_per_s": speed})
        print(results[-1], flush=True)
    out = os.path.join("docs", "results", "pointmaze", "sac-speed.json")
    os.makedirs(os.path.dirname(out), exist_ok=True)
    machine = f"{platform.machine()}, {os.cpu_count()} cores"
    report = {"command": "python scripts/sac_speed.py", "machine": machine, "results": results}
    with open(out, "w") as stream:
        json.dump(report, stream, indent=1)


if __name__ == "__main__":
    main()
