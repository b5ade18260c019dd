"""
Go anywhere: a trained maze agent, asked zero-shot to reach each macro-state of its state graph
in turn (``HierarchicalAgent.predict(..., goal=position)``: the high level plans over the
graph's edges, the executor runs the options). For each macro-state it reports whether the agent
got there (its cell, and its macro-state) and in how many steps against the maze's true
shortest path from the start.

    python scripts/go_anywhere.py runs/maze15/agent.zip --out docs/results/go-anywhere/maze15.json
    python scripts/go_anywhere.py --table docs/results/go-anywhere/maze15.json   # the docs' table
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from typing import Any

import numpy as np
import torch

from sb3_hacl.agent import HierarchicalAgent
from sb3_hacl.envs import make_task_env
from sb3_hacl.io_utils import atomic_write_text
from sb3_hacl.wrappers.evaluation import make_eval_env


def reach(policy: HierarchicalAgent, env: Any, goal: np.ndarray, max_steps: int) -> dict[str, Any]:
    """One episode from the task's start towards ``goal``: reached (exact position, macro-state) and steps."""
    graph = policy.graph
    goal_macro = int(graph.nearest(goal[None])[0][0])
    obs, _ = env.reset()
    state, steps, reached_macro_at = None, 0, None
    while steps < max_steps:
        position = obs["agent_position"]
        if np.array_equal(position, goal):
            return {
                "reached": True,
                "steps": steps,
                "macro_steps": reached_macro_at if reached_macro_at is not None else steps,
            }
        if reached_macro_at is None and int(graph.nearest(position[None])[0][0]) == goal_macro:
            reached_macro_at = steps
        action, state = policy.predict(obs, state, deterministic=True, goal=goal)
        obs, _, terminated, truncated, _ = env.step(action)
        steps += 1
        if terminated or truncated:
            if np.array_equal(obs["agent_position"], goal):
                return {"reached": True, "steps": steps, "macro_steps": reached_macro_at or steps}
            break
    return {"reached": False, "steps": steps, "macro_steps": reached_macro_at}


def go_anywhere(
    path: str,
    env_id: str | None = None,
    max_steps: int | None = None,
    hops: str = "target",
    approach: bool = True,
    unstick: bool = True,
) -> dict[str, Any]:
    torch.manual_seed(0)  # an unstuck option samples the executor's actions
    policy = HierarchicalAgent.load(path)
    policy.goal_hops, policy.goal_approach = hops, approach
    if not unstick:
        policy.unstick_steps = None
    env_id = env_id or policy.metadata["env_id"]
    task = make_task_env(env_id)
    maze = task.unwrapped
    distances = maze.layout.distances_from(maze.layout.start)
    limit = max_steps or (task.spec.max_episode_steps if task.spec is not None else None) or 500
    env = make_eval_env(task, monitor=False)
    env.reset(seed=0)
    records = []
    for macro, position in enumerate(policy.graph.positions):
        x, y = (round(float(v)) for v in position)
        shortest = int(distances[y, x])
        result = reach(policy, env, np.asarray(position, dtype=float), limit)
        records.append({"macro": macro, "position": [x, y], "shortest": shortest, **result})
    env.close()
    reached = [r for r in records if r["reached"]]
    ratios = [r["steps"] / r["shortest"] for r in reached if r["shortest"] > 0]
    return {
        "agent": path,
        "goal_hops": hops,
        "goal_approach": approach,
        "unstick_steps": policy.unstick_steps,
        "env": env_id,
        "macro_states": len(records),
        "success_rate": len(reached) / len(records),
        "macro_success_rate": sum(r["macro_steps"] is not None for r in records) / len(records),
        "optimal_paths": sum(r["steps"] == r["shortest"] for r in reached),
        "median_steps_over_shortest": float(np.median(ratios)) if ratios else None,
        "mean_steps_over_shortest": float(np.mean(ratios)) if ratios else None,
        "step_limit": limit,
        "records": records,
    }


def markdown_table(paths: list[str]) -> str:
    """The docs' table of result files written by ``--out``: one row per agent and setting."""
    lines = [
        "| agent | hops | approach | unstick | macro-states | reached (exact cell) | reached its macro-state "
        "| by a shortest path (of those reached) | median steps / shortest |",
        "|---|---|---|---|---:|---:|---:|---:|---:|",
    ]
    for path in paths:
        with open(path) as stream:
            report = json.load(stream)
        for r in report["results"]:
            agent = os.path.basename(os.path.dirname(r["agent"]))
            reached = sum(x["reached"] for x in r["records"])
            lines.append(
                f"| {agent} | {r['goal_hops']} | {'on' if r.get('goal_approach', False) else 'off'} "
                f"| {'off' if r.get('unstick_steps') is None else r['unstick_steps']} | {r['macro_states']} "
                f"| {r['success_rate']:.3f} | {r['macro_success_rate']:.3f} | {r['optimal_paths']}/{reached} "
                f"| {r['median_steps_over_shortest']:.2f} |"
            )
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("agents", nargs="*", help="agent files (agent.zip) of maze runs")
    parser.add_argument("--table", nargs="+", default=None, help="print the markdown table of these --out files instead")
    parser.add_argument("--env", default=None, help="the maze (default: the agent's)")
    parser.add_argument(
        "--hops", nargs="+", default=["target"], choices=["target", "macro"], help="HierarchicalAgent.goal_hops"
    )
    for flag, what in (
        ("--approach", "HierarchicalAgent.goal_approach: aim the last option at the goal point (on), or not (off)"),
        ("--unstick", "HierarchicalAgent.unstick_steps: sample the executor in a long greedy option (on) or never (off)"),
    ):
        parser.add_argument(flag, nargs="+", default=["on"], choices=["on", "off"], help=what)
    parser.add_argument("--out", default=None, help="JSON to write (default: print the summary only)")
    args = parser.parse_args()
    if args.table:
        print(markdown_table(args.table))
        return 0
    if not args.agents:
        parser.error("give agent files, or --table")
    results = []
    settings = [(h, a, u) for u in args.unstick for a in args.approach for h in args.hops]
    for hops, approach, unstick in settings:
        for path in args.agents:
            result = go_anywhere(path, args.env, hops=hops, approach=approach == "on", unstick=unstick == "on")
            results.append(result)
            print(
                f"{path} ({hops} hops, approach {approach}, unstick {unstick}): {result['env']}, "
                f"{result['macro_states']} macro-states: "
                f"reached {result['success_rate']:.3f} "
                f"(their macro-state {result['macro_success_rate']:.3f}), {result['optimal_paths']} by a shortest path, "
                f"median steps / shortest {result['median_steps_over_shortest']}"
            )
    if args.out:
        report = {
            "command": "python scripts/go_anywhere.py " + " ".join(sys.argv[1:]),
            "machine": f"{platform.platform()}, {os.cpu_count()} CPUs",
            "date": time.strftime("%Y-%m-%d"),
            "results": results,
        }
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        atomic_write_text(args.out, json.dumps(report, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
