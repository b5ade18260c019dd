"""
One exploratory HACL run (the tuning log in docs/results/tuning/): PPO executor through the HACL
facade, exact optimality checked every 2000 steps, SB3 CSV log in /tmp/exp/NAME.

    .venv/bin/python scripts/tune_run.py ENV_ID FRAMES SEED NAME '{"config_field": value}' '{"ppo_kwarg": value}'
"""

import json
import sys
import time

import gymnasium as gym
import torch
from stable_baselines3.common.logger import configure

import sb3_hacl
from sb3_hacl.evaluation import SolvedCallback
from sb3_hacl.hacl import HACL


def main() -> None:
    torch.set_num_threads(1)
    env_id, frames, seed, name = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
    overrides = json.loads(sys.argv[5]) if len(sys.argv) > 5 else {}
    algo_kwargs = json.loads(sys.argv[6]) if len(sys.argv) > 6 else {}
    preset = overrides.pop("preset", None) or sb3_hacl.presets.TASK_PRESETS[env_id]
    config = sb3_hacl.get_preset(preset).replace(**overrides)
    agent = HACL(env_id, "ppo", config=config, seed=seed, algo_kwargs=algo_kwargs, verbose=0)
    agent.model.set_logger(configure(f"/tmp/exp/{name}", ["csv"]))
    solved = SolvedCallback(agent.callback, gym.make(env_id), check_freq=2000)
    start = time.time()
    agent.learn(frames, callback=solved)
    print(
        json.dumps(
            {
                "name": name,
                "solved_at": solved.solved_at,
                "frames": agent.frames,
                "wall": round(time.time() - start),
                "stage": agent.learner.targets.stage,
                "targets": len(agent.learner.targets),
                "macros": agent.learner.graph.n_macros,
            }
        )
    )


if __name__ == "__main__":
    main()
