"""What ``sb3-hacl evaluate`` does: play a saved agent on the env it names, or towards a goal."""

from __future__ import annotations

import argparse

from sb3_hacl.agent import HierarchicalAgent
from sb3_hacl.cli.smoke import SMOKE_EPISODES, smoke_count, smoke_task
from sb3_hacl.envs.user_wrappers import WrappedTask, resolve_wrappers
from sb3_hacl.evaluation import evaluate_agent, evaluate_goal, is_solved


def evaluate_command(args: argparse.Namespace) -> int:
    args.episodes = smoke_count(args.episodes, SMOKE_EPISODES, "episodes")
    policy = HierarchicalAgent.load(args.path, trust=args.trust)
    env_id = args.env or policy.metadata.get("env_id")
    if not env_id:
        raise SystemExit("sb3-hacl: the agent does not say which env it was trained on; pass --env")
    if not isinstance(env_id, str):
        raise SystemExit(f"sb3-hacl: {args.path}: its env_id must be a gymnasium id, got {env_id!r}; pass --env")
    if args.env is None and ":" in env_id and not args.trust:  # gymnasium would import the module it names
        raise SystemExit(
            f"sb3-hacl: {args.path}: its env_id {env_id!r} names a module to import, which runs its code; "
            "pass --env ID again, or --trust to import it"
        )
    env_kwargs = policy.metadata.get("env_kwargs") if args.env is None else None
    if env_kwargs is not None and not isinstance(env_kwargs, dict):
        raise SystemExit(f"sb3-hacl: {args.path}: its env_kwargs must be a JSON object, got {type(env_kwargs).__name__}")
    wrappers = resolve_wrappers(policy.metadata.get("env_wrappers") or [], trust=args.trust, path=args.path)
    make_task = smoke_task(WrappedTask(env_id, env_kwargs or {}, wrappers))
    if args.goal is not None:
        try:
            reached = evaluate_goal(policy, make_task, args.goal, args.episodes, not args.stochastic, args.seed)
        except ValueError as error:
            raise SystemExit(f"sb3-hacl evaluate --goal: {error}") from None
        print(
            f"{env_id}: goal {tuple(reached['goal'])} (nearest macro-state {tuple(reached['macro_position'])}, "
            f"{reached['macro_distance']:.2f} away), {args.episodes} episodes, reached in {reached['success_rate']:.2f} "
            f"of them, in {reached['mean_steps']:.1f} steps on average"
        )
        return 0
    result = evaluate_agent(policy, make_task, args.episodes, deterministic=not args.stochastic, seed=args.seed)
    optimal = is_solved(policy, make_task())
    print(
        f"{env_id}: {args.episodes} episodes, success rate {result['success_rate']:.2f}, "
        f"return {result['mean_return']:.3f} +- {result['std_return']:.3f}, length {result['mean_length']:.1f}"
        + ("" if optimal is None else f", optimal policy: {optimal.optimal}")
    )
    return 0
