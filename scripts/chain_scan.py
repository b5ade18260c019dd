"""
What a trained chain agent does, read from its agent file: the exact optimality check with its
first deviation, HC-exploit's greedy subgoal in every context, and every (state, subgoal) pair in
which the executor acts against its subgoal.

    .venv/bin/python scripts/chain_scan.py RUN/agent.zip --n-states 30 [--out scan.json]

On the chain (:class:`~sb3_hacl.envs.chain.StochasticChainEnv`) the optimal policy presses RIGHT
until the last state is visited and LEFT afterwards, so an executor heading for a subgoal to its
right must press RIGHT in every state, however far the subgoal. The scan puts the agent in every
state ``s`` with every target slot's state ``g`` as a fresh option's subgoal and records the
greedy action; a pair is wrong when the action does not point at ``g``. The file is read as
``sb3-hacl evaluate`` reads it (no pickle, no import of a module it names).
"""

from __future__ import annotations

import argparse
import json
from typing import Any

import gymnasium as gym
import numpy as np

import sb3_hacl  # noqa: F401  (registers the HACL/ ids)
from sb3_hacl.agent import HierarchicalAgent
from sb3_hacl.envs.chain import LEFT, RIGHT
from sb3_hacl.evaluation import is_solved
from sb3_hacl.io_utils import atomic_write_text


def scan(path: str, n_states: int) -> dict[str, Any]:
    """The check, the greedy plan and the executor's wrong pairs of the agent file at ``path``."""
    agent = HierarchicalAgent.load(path)
    learner = agent.learner
    targets = learner.targets.targets
    n_live = len(targets)
    state_of = [round(float(learner.graph.position_of(macro)[0])) for macro in targets]
    step = agent.step_fn(lambda s: {"observation": s, "agent_position": np.array([float(s)])})
    start = learner.config.max_targets
    wrong = []
    for s in range(1, n_states):
        for slot, g in enumerate(state_of):
            if g == s:
                continue
            action, _ = step(s, (start, slot, targets[slot], 1))
            if int(action) != (RIGHT if g > s else LEFT):
                wrong.append([s, g])
    logits = learner.conductors["exploit"].logits[0]
    plan = {
        ("START" if row == start else f"s{state_of[row]}"): f"s{state_of[int(np.argmax(logits[row, :n_live]))]}"
        for row in [*range(n_live), start]
    }
    check = is_solved(agent, gym.make("HACL/StochasticChain-v0", n_states=n_states))
    assert check is not None
    deviation = None
    if check.deviation is not None:
        state, visited, policy_state, action = check.deviation
        if policy_state is None:  # the episode's first step: no option yet
            policy_state = (start, -1, -1, 0)
        previous, subgoal = int(policy_state[0]), int(policy_state[1])
        deviation = {
            "state": int(state),
            "visited_end": bool(visited),
            "previous": "START" if previous == start else f"s{state_of[previous]}",
            "subgoal": None if subgoal < 0 else f"s{state_of[subgoal]}",
            "option_steps_taken": int(policy_state[3]),
            "action": "RIGHT" if action == RIGHT else "LEFT",
        }
    return {
        "agent": path,
        "n_states": n_states,
        "graph_states": sorted(state_of),
        "optimal": bool(check.optimal),
        "deviation": deviation,
        "exploit_plan": plan,
        "executor_wrong": wrong,
        "executor_wrong_right_offsets": sorted({g - s for s, g in wrong if g > s}),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("agent", help="agent file written by 'sb3-hacl train' (agent.zip)")
    parser.add_argument("--n-states", type=int, required=True, help="the chain's number of states")
    parser.add_argument("--out", help="write the scan as JSON here")
    args = parser.parse_args()
    result = scan(args.agent, args.n_states)
    print(f"optimal: {result['optimal']}; first deviation: {result['deviation']}")
    wrong, offsets = len(result["executor_wrong"]), result["executor_wrong_right_offsets"]
    print(f"executor: {wrong} wrong (state, subgoal) pairs; offsets to the right with a wrong action: {offsets}")
    print("HC-exploit's greedy subgoal by context:", result["exploit_plan"])
    if args.out:
        atomic_write_text(args.out, json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
