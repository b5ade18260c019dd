"""The ``sb3-hacl`` command line."""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
from collections.abc import Callable, Sequence
from typing import Any, NoReturn, Optional

import sb3_hacl

_SQRT = re.compile(r"^sqrt\((.+)\)$")


def parse_delta(text: str) -> float:
    """A delta on the command line: a number, or ``sqrt(X)`` (the mazes use ``sqrt(2)``)."""
    match = _SQRT.match(text.strip())
    try:
        value = math.sqrt(float(match.group(1))) if match else float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"delta must be a number >= 0 or sqrt(X), got {text!r}") from None
    if not math.isfinite(value) or value < 0:
        raise argparse.ArgumentTypeError(f"delta must be a finite number >= 0, got {text!r}")
    return value


def _int_at_least(minimum: int) -> Callable[[str], int]:
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer >= {minimum}, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"expected an integer >= {minimum}, got {value}")
        return value

    return parse


_positive_int = _int_at_least(1)


def _json_object(flag: str) -> Callable[[str], dict[str, Any]]:
    def parse(text: str) -> dict[str, Any]:
        try:
            value = json.loads(text)
        except json.JSONDecodeError as error:
            raise argparse.ArgumentTypeError(f"{flag} must be a JSON object: {error}") from None
        if not isinstance(value, dict):
            raise argparse.ArgumentTypeError(f"{flag} must be a JSON object, got {text!r}")
        return value

    return parse


def _seed(text: str) -> int:
    value = _int_at_least(0)(text)
    if value > 2**32 - 1:
        raise argparse.ArgumentTypeError(f"a seed must be at most 2**32-1, got {value}")
    return value


_non_negative_int = _int_at_least(0)


def _position(text: str) -> list[float]:
    """``X,Y[,...]``: a position, finite numbers separated by commas."""
    try:
        values = [float(part) for part in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a position X,Y (numbers separated by commas), got {text!r}") from None
    if not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"a position must be finite, got {text!r}")
    return values


def _param(text: str) -> tuple[str, Any]:
    """``NAME=VALUE``: the value as JSON where it parses (numbers, true/false), else the string."""
    name, sep, raw = text.partition("=")
    if not sep or not name.isidentifier():
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    try:
        value = json.loads(raw)
    except json.JSONDecodeError:
        value = raw
    return name, value


class _Parser(argparse.ArgumentParser):
    """argparse, with a usage error on one line (naming the option) rather than the whole usage text."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: {message} ({self.prog} --help lists the options)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="sb3-hacl", description="Hierarchical Automatic Curriculum Learning for SB3")
    parser.add_argument("--version", action="version", version=f"sb3-hacl {sb3_hacl.__version__}")
    parser.add_argument("--debug", action="store_true", help="show the traceback of an error (default: one line)")
    commands = parser.add_subparsers(dest="command", required=True)

    delta = commands.add_parser(
        "delta",
        help="build state graphs from random walks for several deltas and draw them (Section 5.2)",
        description="Run random-walk episodes on a task, build the state graph for each delta, write one PNG "
        "per delta with its target set, and print macro-state counts and false transitions.",
    )
    delta.add_argument("--env", default="HACL/Maze15-v0", help="gymnasium id (default: HACL/Maze15-v0)")
    delta.add_argument(
        "--deltas",
        nargs="+",
        type=parse_delta,
        default=[0.0, 1.0, math.sqrt(2), 2.0, 3.0],
        help="thresholds; sqrt(X) accepted (default: 0 1 sqrt(2) 2 3)",
    )
    delta.add_argument("--episodes", type=_positive_int, default=200, help="random-walk episodes (default: 200)")
    delta.add_argument("--seed", type=_seed, default=0, help="random-walk seed, 0 to 2**32-1 (default: 0)")
    delta.add_argument("--clip", type=_non_negative_int, default=0, help="clip length l (default: 0)")
    delta.add_argument("--m1", type=_positive_int, default=6, help="initial target-set size (default: 6)")
    delta.add_argument("--K", type=_positive_int, default=3, help="targets added per expansion (default: 3)")
    delta.add_argument("--max-macros", type=_int_at_least(2), default=5000, help="graph capacity, >= 2 (default: 5000)")
    delta.add_argument("--out", default="delta_out", help="output folder (default: delta_out)")

    train = commands.add_parser(
        "train",
        allow_abbrev=False,  # a resumed run must know exactly which flags were given
        help="train HACL on a task and save the agent, a state-graph picture and metrics",
        description="Train HACL (any SB3 executor) and write agent.zip, graph.png, metrics.csv and summary.json to --out.",
    )
    train.add_argument("--env", default="HACL/Maze15-v0", help="gymnasium id (default: HACL/Maze15-v0)")
    train.add_argument(
        "--algo",
        default="ppo",
        help="executor: an SB3 or sb3-contrib name (ppo, a2c, dqn, qrdqn, trpo, ppo_lstm, ...) or module:Class (default: ppo)",
    )
    train.add_argument(
        "--algo-kwargs", type=_json_object("--algo-kwargs"), default={}, help="executor keyword arguments, a JSON object"
    )
    train.add_argument(
        "--env-kwargs", type=_json_object("--env-kwargs"), default={}, help="keyword arguments of gym.make, a JSON object"
    )
    train.add_argument(
        "--wrapper",
        action="append",
        default=[],
        metavar="MODULE:CLASS[:KWARGS]",
        help="wrap the task env (repeatable, applied in order), e.g. minigrid.wrappers:FlatObsWrapper",
    )
    train.add_argument("--tensorboard-log", default=None, help="SB3's TensorBoard folder (default: none)")
    train.add_argument("--device", default="auto", help="the executor's torch device (default: auto)")
    train.add_argument("--seed", type=_seed, default=0, help="seed, 0 to 2**32-1 (default: 0)")
    train.add_argument(
        "--timesteps",
        type=_positive_int,
        default=None,
        help="frame budget, graph seeding included (default: 1,000,000; with --resume: the interrupted run's)",
    )
    train.add_argument(
        "--preset",
        default=None,
        help="HACL preset (default: auto, chosen from the env by a few random walks; "
        "or a tuned one of sb3_hacl.presets.PRESETS, e.g. maze15-plan)",
    )
    train.add_argument("--ablation", default="none", choices=["none", "noabs", "no2hl", "random"], help="paper ablation")
    train.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override one HACL parameter, e.g. --set conductor_lr=0.3 (repeatable; values are JSON)",
    )
    train.add_argument("--n-envs", type=_positive_int, default=6, help="parallel envs (default: 6)")
    train.add_argument(
        "--vec-env",
        default=None,
        choices=["auto", "dummy", "subproc"],
        help="vectorisation (default: auto, i.e. subproc for ALE/ ids, else dummy)",
    )
    train.add_argument(
        "--stop-on-solve", action="store_true", help="stop once solved (chain, mazes; by --rule, checked every --check-freq)"
    )
    train.add_argument(
        "--check-freq", type=_positive_int, default=12_000, help="timesteps (all envs) between optimality checks"
    )
    train.add_argument(
        "--rule",
        choices=["stays-solved", "first-optimal"],
        default="stays-solved",
        help="solved: optimal at a check and again max(200k, 50%%) frames later (default), or at the first optimal check",
    )
    train.add_argument("--no-progress-bar", action="store_true", help="hide the progress bar")
    train.add_argument("--eval-episodes", type=_positive_int, default=20, help="final evaluation episodes (default: 20)")
    train.add_argument("--threads", type=_positive_int, default=None, help="torch threads (default: torch's choice)")
    train.add_argument(
        "--checkpoint-freq",
        type=_non_negative_int,
        default=None,
        help="executor steps between checkpoints of the whole run in --out/checkpoint.zip; 0: none (default: 50,000)",
    )
    train.add_argument(
        "--resume",
        default=None,
        metavar="DIR",
        help="continue the run whose --out was DIR from its last checkpoint (its own arguments are reused)",
    )
    train.add_argument("--out", default=None, help="output folder (default: runs/<env>-<algo>-<seed>)")
    train.add_argument("--trust", action="store_true", help="with --resume: " + TRUST_HELP)
    train.add_argument("--overwrite", action="store_true", help="replace the run already in --out (default: refuse)")

    bench = commands.add_parser("bench", help="the benchmark grid (Table 1 and ablations) and its report")
    bench_commands = bench.add_subparsers(dest="bench_command", required=True)
    run = bench_commands.add_parser(
        "run",
        help="run the grid's unfinished cells (resumable), on Ray when it is installed",
        description="Run (task x method x seed) cells until the exactly optimal policy or the budget; "
        "one JSON per cell under --out; finished cells are skipped, crashed ones rerun.",
    )
    run.add_argument("--out", default="bench_out", help="results folder (default: bench_out)")
    run.add_argument("--tasks", nargs="+", default=["chain", "maze15", "maze20"], help="tasks (default: all three)")
    run.add_argument(
        "--methods",
        nargs="+",
        default=["hacl", "hacl-paper", "hacl-noabs", "hacl-no2hl", "hacl-nocl", "hacl-random", "ppo", "a2c", "dqn"],
        help="methods (default: the reproduction grid); the baselines: ppo-count, ppo-rnd, dqn-her, rppo-count",
    )
    run.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4], help="HACL seeds (default: 0-4)")
    run.add_argument("--flat-seeds", nargs="+", type=int, default=[0, 1, 2], help="flat baseline seeds (default: 0-2)")
    run.add_argument("--budget", type=_positive_int, default=2_000_000, help="HACL frame budget (default: 2M)")
    run.add_argument(
        "--flat-budget", type=_positive_int, default=None, help="flat baselines' budget (default: --budget, the same)"
    )
    run.add_argument("--check-freq", type=_positive_int, default=12_000, help="executor steps between checks")
    run.add_argument(
        "--rule",
        choices=["stays-solved", "first-optimal"],
        default="stays-solved",
        help="stays-solved (default): optimal at a check and again max(200k, 50%%) frames later; "
        "first-optimal: the reproduction grid's rule",
    )
    run.add_argument(
        "--param",
        type=_param,
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a baseline setting over its default (repeatable), e.g. --param beta=0.03; such cells get their own folder",
    )
    run.add_argument("--address", default=None, help="an existing Ray cluster (default: a local Ray in this process)")
    run.add_argument("--max-parallel", type=_positive_int, default=None, help="most cells at once (default: CPUs)")
    run.add_argument("--no-ray", action="store_true", help="run the cells one by one in this process")
    run.add_argument("--dry-run", action="store_true", help="list the unfinished cells and stop")
    report = bench_commands.add_parser("report", help="write the benchmark page and plots from a results folder")
    report.add_argument("dir", help="results folder of 'sb3-hacl bench run'")
    report.add_argument("--markdown", default="docs/benchmarks.md", help="page to write (default: docs/benchmarks.md)")
    report.add_argument("--img", default="docs/img", help="folder of the plots (default: docs/img)")
    report.add_argument("--run-command", default="", help="the run command to state on the page")
    report.add_argument(
        "--throughput",
        nargs="*",
        default=["docs/results/throughput.json", "docs/results/throughput-chain.json"],
        help="results of scripts/throughput.py to show (default: this repository's; none: --throughput)",
    )
    report.add_argument(
        "--montezuma",
        default="docs/results/montezuma",
        help="folder of the Montezuma benchmark whose report ends the page (default: this repository's; '' for none)",
    )

    evaluate = commands.add_parser("evaluate", help="evaluate a saved agent with SB3's evaluate_policy")
    evaluate.add_argument("path", help="agent file written by 'sb3-hacl train' (agent.zip)")
    evaluate.add_argument("--episodes", type=_positive_int, default=20, help="episodes (default: 20)")
    evaluate.add_argument("--env", default=None, help="gymnasium id (default: the one the agent was trained on)")
    evaluate.add_argument("--stochastic", action="store_true", help="sample actions instead of acting greedily")
    evaluate.add_argument("--seed", type=_seed, default=0, help="seed of the evaluation env, 0 to 2**32-1 (default: 0)")
    evaluate.add_argument("--trust", action="store_true", help=TRUST_HELP)
    evaluate.add_argument(
        "--goal",
        type=_position,
        default=None,
        metavar="X,Y",
        help="go anywhere: head for this position over the agent's state graph instead of the task's goal, "
        "and report how often the agent gets there (within delta / 2)",
    )

    plot = commands.add_parser(
        "plot",
        help="draw a run's curves, its targets' success on the state graph, and its curriculum (PNGs)",
        description="From a folder 'sb3-hacl train' wrote: curves.png (metrics.csv), targets.png and "
        "curriculum.png (agent.zip, or checkpoint.zip while the run goes on), into RUN_DIR/plots.",
    )
    plot.add_argument("run_dir", help="the run folder (sb3-hacl train --out)")
    plot.add_argument("--out", default=None, help="where the PNGs go (default: RUN_DIR/plots)")
    plot.add_argument("--trust", action="store_true", help=TRUST_HELP)

    upgrade = commands.add_parser(
        "upgrade",
        help="rewrite agent files of format 1 (pickled executor) in the pickle-free format 2",
        description="Load each agent file with trust (format 1's executor is unpickled: only for files you trust), "
        "check that the rewritten file acts the same on its task's observations, and replace it atomically.",
    )
    upgrade.add_argument("paths", nargs="+", help="agent files (agent.zip)")
    upgrade.add_argument("--trust", action="store_true", required=True, help="required: you trust these files")
    return parser


TRUST_HELP = (
    "also load files of format 1 and names of modules inside a file; format 1 is unpickled, "
    "which can run any code: only for files you trust (docs/reliability.md)"
)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """
    The command line. An error prints one line (``sb3-hacl: ...``) and returns 1; ``--debug``
    (or ``SB3_HACL_DEBUG=1``) raises it with its traceback instead.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command == "train":
        args.given = given_flags(parser, "train", argv)
    try:
        return _run(args)
    except (*_ONE_LINE_ERRORS, gym_error()) as error:
        if args.debug or os.environ.get("SB3_HACL_DEBUG"):
            raise
        print(f"sb3-hacl: {one_line(error)} (--debug shows the traceback)", file=sys.stderr)
        return 1


#: the errors the command line reports in one line (a bug's own error still shows its traceback)
_ONE_LINE_ERRORS = (ValueError, TypeError, OSError, RuntimeError, KeyError, ImportError, MemoryError, RecursionError)


def gym_error() -> type[Exception]:
    """gymnasium's own error class (an unknown env id raises its ``NameNotFound``)."""
    from gymnasium import error

    return error.Error


#: how an error that is not a ValueError reads, by its kind
_WHAT_WENT_WRONG = {
    "MemoryError": "out of memory",
    "RecursionError": "nested too deeply",
}


def one_line(error: BaseException) -> str:
    """The error as one line: what it says, its kind where that helps, a hint for an unknown env id."""
    text = " ".join(str(error).split()) or type(error).__name__
    unknown_id = type(error).__name__ in ("NameNotFound", "NamespaceNotFound", "VersionNotFound")
    if isinstance(error, gym_error()) and unknown_id:
        if "module:id" in text:  # make_task_env's own pointer
            return text
        return (
            f"{text} An env of your own package is named in gymnasium's module:id form, "
            "e.g. --env my_package.envs:MyEnv-v0, which imports my_package.envs first"
        )
    if isinstance(error, (ValueError, FileNotFoundError)):
        return text
    kind = _WHAT_WENT_WRONG.get(type(error).__name__, type(error).__name__)
    return f"{kind}: {text}"


def given_flags(parser: argparse.ArgumentParser, command: str, argv: Sequence[str]) -> set[str]:
    """The destinations of the options of ``command`` that ``argv`` gives explicitly."""
    sub = next(action for action in parser._actions if isinstance(action, argparse._SubParsersAction)).choices[command]
    tokens = {token.split("=", 1)[0] for token in argv if token.startswith("-")}
    return {action.dest for action in sub._actions if tokens & set(action.option_strings) and action.dest != "help"}


def _run(args: argparse.Namespace) -> int:
    if args.command == "train" and not args.resume:
        args.timesteps = 1_000_000 if args.timesteps is None else args.timesteps
        args.vec_env = args.vec_env or "auto"
        args.checkpoint_freq = 50_000 if args.checkpoint_freq is None else args.checkpoint_freq
    if args.command == "bench":
        try:
            from sb3_hacl_bench.commands import bench_command
        except ModuleNotFoundError as missing:
            if (missing.name or "").split(".")[0] != "sb3_hacl_bench":
                raise
            raise SystemExit(
                "sb3-hacl bench: the benchmark is not installed; it lives beside the library in the repository: "
                "pip install -e '.[bench]' && pip install -e benchmarks"
            ) from None
        return bench_command(args)
    if args.command == "train":
        from sb3_hacl.cli.train import train_command

        return train_command(args)
    if args.command == "evaluate":
        from sb3_hacl.cli.evaluate import evaluate_command

        return evaluate_command(args)
    if args.command == "plot":
        from sb3_hacl.cli.plot import plot_command

        return plot_command(args)
    if args.command == "upgrade":
        from sb3_hacl.cli.upgrade import upgrade_command

        return upgrade_command(args)
    if args.command == "delta":
        from sb3_hacl.cli.smoke import SMOKE_WALKS, smoke_count
        from sb3_hacl.delta import choose_delta  # matplotlib: only for the command that draws

        args.episodes = smoke_count(args.episodes, SMOKE_WALKS, "random walks")

        reports, frames = choose_delta(
            args.env,
            args.deltas,
            args.out,
            n_episodes=args.episodes,
            seed=args.seed,
            clip_length=args.clip,
            initial_size=args.m1,
            expand_count=args.K,
            max_macros=args.max_macros,
        )
        print(f"{args.env}: {args.episodes} random-walk episodes, {frames} frames, seed {args.seed}")
        print(f"{'delta':>8} {'macros':>7} {'edges':>6} {'targets':>8} {'stages':>7} {'false':>6} {'strict':>6}  image")
        for report in reports:
            false = "n/a" if report.false_transitions is None else str(report.false_transitions)
            strict = "n/a" if report.false_transitions_strict is None else str(report.false_transitions_strict)
            print(
                f"{report.delta:8.4g} {report.n_macros:7d} {report.n_edges:6d} {report.n_targets:8d} "
                f"{report.n_stages:7d} {false:>6} {strict:>6}  {report.image}"
            )
    return 0
