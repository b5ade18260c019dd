"""
HACL on your own env, end to end, with the warehouse of ``warehouse.py``:

1. draw the graphs a few deltas give (``sb3_hacl.delta.choose_delta``, as ``sb3-hacl delta``), to see;
2. train HACL + PPO on an env built by your own factory (your wrapper included), checkpointing,
   with no HACL setting set by hand: ``auto`` chooses them from the env (``agent.auto``);
3. resume the run from its checkpoint, giving the factory again, and train on;
4. save the agent, load it, and evaluate it with SB3's ``evaluate_policy``.

    python examples/warehouse/run_example.py --frames 300000 --out runs/warehouse

Writes into ``--out``: the delta pictures and report, ``checkpoint.zip``, ``agent.zip`` and
``result.json`` (what was measured).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import gymnasium as gym
from stable_baselines3.common.evaluation import evaluate_policy

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import warehouse  # registers the "warehouse" adapter and Warehouse-v0

from sb3_hacl import HACL, HierarchicalAgent, make_eval_env
from sb3_hacl.delta import choose_delta


class ShorterShifts(gym.Wrapper):
    """Your own wrapper: shifts (episodes) of at most ``limit`` steps."""

    def __init__(self, env: gym.Env, limit: int = 300) -> None:
        super().__init__(env)
        self.limit, self.steps = limit, 0

    def reset(self, **kwargs):
        self.steps = 0
        return self.env.reset(**kwargs)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.steps += 1
        return obs, reward, terminated, truncated or self.steps >= self.limit, info


def make_warehouse() -> gym.Env:
    """The factory: how you build your env, wrappers and all."""
    return ShorterShifts(warehouse.WarehouseEnv(), limit=300)


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=300_000, help="frames in all (default: 300000)")
    parser.add_argument("--out", default="runs/warehouse", help="output folder (default: runs/warehouse)")
    parser.add_argument("--seed", type=int, default=0, help="seed (default: 0)")
    parser.add_argument("--delta-episodes", type=int, default=200, help="random walks for the delta pictures (default: 200)")
    args = parser.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    start = time.time()

    # 1. what delta does: the graphs of one cell apart, sqrt(2) and 2 (for the pictures; HACL chooses its own)
    reports, walk_frames = choose_delta(
        make_warehouse(), [1.0, 2**0.5, 2.0], os.path.join(args.out, "delta"), n_episodes=args.delta_episodes, seed=args.seed
    )

    # 2. train on the factory's env, with a checkpoint at the end of each piece; no config: auto
    checkpoint = os.path.join(args.out, "checkpoint.zip")
    agent = HACL(make_warehouse, algo="ppo", n_envs=6, seed=args.seed)
    assert agent.auto is not None
    print(agent.auto.describe())
    auto = agent.auto.to_dict()
    agent.learn(args.frames // 2, checkpoint_path=checkpoint, checkpoint_freq=max(args.frames // 10, 1000))
    first_piece = agent.frames
    agent.close()

    # 3. resume: the factory cannot be saved in a file, so it is given again
    agent = HACL.resume(checkpoint, env=make_warehouse)
    agent.learn(args.frames, checkpoint_path=checkpoint)
    agent.save(os.path.join(args.out, "agent.zip"))
    frames = agent.frames
    agent.close()

    # 4. a saved agent is an SB3-style policy: evaluate_policy plays it on the plain env
    policy = HierarchicalAgent.load(os.path.join(args.out, "agent.zip"))
    eval_env = make_eval_env(make_warehouse())
    mean_return, std_return = evaluate_policy(policy, eval_env, n_eval_episodes=10, deterministic=True)
    returns, lengths = evaluate_policy(
        policy, make_eval_env(make_warehouse()), n_eval_episodes=1, deterministic=True, return_episode_rewards=True
    )
    result = {
        "command": "python examples/warehouse/run_example.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        "delta_report": [{"delta": r.delta, "n_macros": r.n_macros, "n_edges": r.n_edges} for r in reports],
        "delta_walk_frames": walk_frames,
        "auto": auto,
        "frames_first_piece": first_piece,
        "frames": frames,
        "mean_return": mean_return,
        "std_return": std_return,
        "greedy_episode_return": float(returns[0]),
        "greedy_episode_length": int(lengths[0]),
        "shortest_path": warehouse.WarehouseEnv().shortest_path_length(),
        "wall_seconds": round(time.time() - start, 1),
    }
    with open(os.path.join(args.out, "result.json"), "w") as stream:
        json.dump(result, stream, indent=1)
    print(json.dumps(result, indent=1))
    return result


if __name__ == "__main__":
    main()
