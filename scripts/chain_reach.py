"""
Why a long chain is slow for ``auto``: how often the executor presses RIGHT when its subgoal lies to
the right, and what that does to an explorer's chance of reaching the frontier.

    .venv/bin/python scripts/chain_reach.py --n-states 30 --seed 100 --frames 600000 \\
        --out docs/results/long-horizon/chain30-seed100-reach.json

On the chain (:class:`~sb3_hacl.envs.chain.StochasticChainEnv`) RIGHT moves right with
probability 1/2 and left otherwise, LEFT moves left, and ``s0`` ends the episode. Pressing RIGHT
with probability ``q`` gives a walk that steps right with ``q / 2``; the chance of reaching state
``k`` from ``s1`` before ``s0`` is then the gambler's-ruin one, ``(r - 1) / (r**k - 1)`` with
``r = (1 - q / 2) / (q / 2)`` (``1 / k`` at ``q = 1``, the best any policy can do). The graph gains
a state only when someone stands on the frontier and the coin falls right.

It trains ``HACL(StochasticChain(n), seed=seed)`` (no config: ``auto``) and, in slices of
``--slice`` frames, counts every executor step whose subgoal lies to the right of the agent and
whether the action was RIGHT (explorers and exploiters apart), the episodes and their furthest
state, and the graph's size. Each slice's ``q`` gives the predicted reach of the frontier per
episode beside the measured one.
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import numpy as np

from sb3_hacl import HACL
from sb3_hacl.envs.chain import RIGHT, StochasticChainEnv
from sb3_hacl.io_utils import atomic_write_text
from sb3_hacl.type_aliases import EXPLORE
from sb3_hacl.wrappers import option


def reach_probability(q: float, k: int) -> float:
    """The chance that a walk pressing RIGHT with probability ``q`` reaches state ``k`` from ``s1`` before ``s0``."""
    if k <= 1:
        return 1.0
    right = q / 2
    if right <= 0:
        return 0.0
    ratio = (1 - right) / right
    if abs(ratio - 1) < 1e-12:
        return 1.0 / k
    return float((ratio - 1) / (ratio**k - 1))


class _Counts:
    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        # role -> [steps with the subgoal to the right, RIGHT among them]
        self.steps = {"explore": [0, 0], "exploit": [0, 0]}
        # role -> steps with the subgoal to the right, on the agent's state, to its left, none
        self.subgoals = {role: {"right": 0, "here": 0, "left": 0, "none": 0} for role in ("explore", "exploit")}
        self.episodes = 0
        self.reached_frontier = 0
        self.furthest: list[int] = []


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--n-states", type=int, default=30)
    parser.add_argument("--seed", type=int, default=100)
    parser.add_argument("--frames", type=int, default=600_000)
    parser.add_argument("--slice", type=int, default=100_000)
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    counts = _Counts()
    frontier = {"state": 1, "max": 1}
    step = option.HACLOptionWrapper.step

    def counted_step(self: option.HACLOptionWrapper, action: Any) -> Any:
        macro = self._state.subgoal_macro
        position = float(self._position[0])
        role = "explore" if self.role == EXPLORE else "exploit"
        if macro >= 0:
            goal = float(self.learner.graph.position_of(macro)[0])
            where = "right" if goal > position else "here" if goal == position else "left"
            if goal > position:
                tally = counts.steps[role]
                tally[0] += 1
                tally[1] += int(int(action) == RIGHT)
        else:
            where = "none"
        counts.subgoals[role][where] += 1
        return step(self, action)

    class Furthest(StochasticChainEnv):
        """The chain, counting each episode's furthest state against the frontier at its start."""

        def reset(self, **kwargs: Any) -> Any:
            if getattr(self, "_started", False):
                counts.episodes += 1
                counts.furthest.append(self._furthest)
                counts.reached_frontier += int(self._furthest >= self._frontier_then)
            self._started, self._furthest, self._frontier_then = True, 1, frontier["max"]
            return super().reset(**kwargs)

        def step(self, action: int) -> Any:
            result = super().step(action)
            self._furthest = max(self._furthest, self.state)
            frontier["max"] = max(frontier["max"], self.state)
            return result

    option.HACLOptionWrapper.step = counted_step
    from gymnasium.wrappers import TimeLimit

    agent = HACL(lambda: TimeLimit(Furthest(n_states=args.n_states, max_episode_steps=None), 500), seed=args.seed)
    slices = []
    goal = 0
    while goal < args.frames:
        counts.reset()
        frontier_start = frontier["max"]
        goal = min(goal + args.slice, args.frames)
        agent.learn(goal)
        row: dict[str, Any] = {"frames": agent.frames, "frontier_start": frontier_start, "frontier_end": frontier["max"]}
        row["n_macros"] = agent.learner.graph.n_macros
        for role, (right_goal, pressed) in counts.steps.items():
            row[f"{role}_steps_goal_right"] = right_goal
            row[f"{role}_q"] = pressed / right_goal if right_goal else None
        for role, shares in counts.subgoals.items():
            total = sum(shares.values())
            row[f"{role}_subgoal_share"] = {k: round(v / total, 4) if total else None for k, v in shares.items()}
        row["episodes"] = counts.episodes
        row["episodes_reaching_frontier"] = counts.reached_frontier
        row["reach_measured"] = counts.reached_frontier / counts.episodes if counts.episodes else None
        q = row["explore_q"]
        row["reach_predicted_at_q"] = reach_probability(q, frontier_start) if q is not None else None
        row["reach_best_policy"] = reach_probability(1.0, frontier_start)
        row["furthest_median"] = float(np.median(counts.furthest)) if counts.furthest else None
        slices.append(row)
        print(json.dumps(row))
    result = {
        "n_states": args.n_states,
        "seed": args.seed,
        "frames": agent.frames,
        "auto": agent.auto.to_dict()["chosen"] if agent.auto is not None else None,
        "slices": slices,
        "date": time.strftime("%Y-%m-%d %H:%M"),
        "command": f"python scripts/chain_reach.py --n-states {args.n_states} --seed {args.seed} "
        f"--frames {args.frames} --slice {args.slice}" + (f" --out {args.out}" if args.out else ""),
    }
    agent.close()
    if args.out:
        atomic_write_text(args.out, json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
