"""
HACL tuning runs on the tuning seeds (100+, never reported): one JSON line per run appended to a
log, with the frames at each curriculum stage, so that where the frames go can be read off.

    python scripts/tune_hacl.py LOG ENV_ID PRESET SEEDS BUDGET NAME '{"config_field": value}' ['{"ppo_kwarg": value}']

SEEDS is a comma-separated list. The rule is the benchmark's stays-solved rule.
"""

import json
import sys
import time

import gymnasium as gym
import torch

import sb3_hacl
from sb3_hacl.hacl import HACL
from sb3_hacl_bench.cells import HACLRun, SolveChecks, machine_description


def one_run(env_id: str, preset: str, seed: int, budget: int, overrides: dict, algo_kwargs: dict) -> dict:
    task_env = gym.make(env_id)
    config = sb3_hacl.get_preset(preset).replace(**overrides)
    agent = HACL(env_id, algo="ppo", config=config, n_envs=6, seed=seed, algo_kwargs=algo_kwargs or None)
    run = HACLRun(agent, task_env)
    checks = SolveChecks(lambda: run.check(task_env), lambda: run.frames, 12_000)
    start = time.time()
    run.learn(budget, checks)
    while checks.pending:
        before = run.frames
        run.learn(checks.confirm_at + 12_000 + 6, checks)
        if run.frames == before:
            break
    learner = agent.learner
    result = {
        "seed": seed,
        "solved_at": checks.solved_at,
        "first_optimal": checks.first_optimal,
        "lost": checks.lost,
        "frames": run.frames,
        "wall": round(time.time() - start, 1),
        "seed_frames": learner.seed_frames,
        "stages": [[r.stage, r.reason, r.frames, len(r.targets)] for r in learner.targets.history],
        "n_macros": learner.graph.n_macros,
        "subgoal_success": learner.option_statistics()[0],
    }
    agent.close()
    return result


def main() -> None:
    torch.set_num_threads(1)
    log, env_id, preset, seeds, budget, name = sys.argv[1:7]
    overrides = json.loads(sys.argv[7]) if len(sys.argv) > 7 else {}
    algo_kwargs = json.loads(sys.argv[8]) if len(sys.argv) > 8 else {}
    for seed in (int(s) for s in seeds.split(",")):
        result = one_run(env_id, preset, seed, int(budget), overrides, algo_kwargs)
        record = {"name": name, "env": env_id, "preset": preset, "overrides": overrides, "algo_kwargs": algo_kwargs, **result}
        record["machine"], record["date"] = machine_description(), time.strftime("%Y-%m-%d %H:%M")
        with open(log, "a") as stream:
            stream.write(json.dumps(record) + "\n")
        print(name, seed, result["solved_at"], result["first_optimal"], result["frames"], result["wall"], flush=True)


if __name__ == "__main__":
    main()
