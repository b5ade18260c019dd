"""
The best any policy does on the chain within a step limit: the chance that a fair walk from
``s1`` (always RIGHT on :class:`~sb3_hacl.envs.chain.StochasticChainEnv`) reaches state ``k``
within ``T`` steps before ``s0`` ends the episode, computed exactly over the walk's distribution.
With ``--home``, the chance that it also walks back to ``s0`` (``k`` LEFT steps, deterministic)
within the same ``T``: the most often any policy earns the chain's high reward.

    .venv/bin/python scripts/chain_walk_reach.py --state 59 --steps 500
    .venv/bin/python scripts/chain_walk_reach.py --state 59 --steps 500 --home
"""

from __future__ import annotations

import argparse

import numpy as np


def reach_probability(k: int, steps: int) -> float:
    """P(a fair walk from 1, absorbed at 0, hits ``k`` within ``steps`` steps)."""
    if k < 2:
        raise ValueError(f"state must be at least 2, got {k}")
    mass = np.zeros(k + 1)
    mass[1] = 1.0
    hit = 0.0
    for _ in range(steps):
        moved = np.zeros(k + 1)
        moved[2:] += 0.5 * mass[1:k]
        moved[: k - 1] += 0.5 * mass[1:k]
        hit += moved[k]
        moved[0] = moved[k] = 0.0
        mass = moved
    return hit


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--state", type=int, required=True, help="the state k to reach")
    parser.add_argument("--steps", type=int, required=True, help="the step limit T")
    parser.add_argument("--home", action="store_true", help="and back to s0 within the same limit")
    args = parser.parse_args()
    if args.home:
        # the way home is k LEFT steps, so the end must be hit by step T - k (none left: 0)
        p = reach_probability(args.state, args.steps - args.state)
        print(f"state {args.state} and back to s0 within {args.steps} steps: {p:.5f}")
        return
    p = reach_probability(args.state, args.steps)
    print(f"state {args.state} within {args.steps} steps: {p:.4f} (no limit: 1/{args.state} = {1 / args.state:.4f})")


if __name__ == "__main__":
    main()
