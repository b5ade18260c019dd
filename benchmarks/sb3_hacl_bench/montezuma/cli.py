"""``python -m sb3_hacl_bench.montezuma``: run, report and study."""

from __future__ import annotations

import argparse
import json
import os
from collections.abc import Sequence
from typing import Optional

from sb3_hacl_bench.montezuma.checkpoint import CheckpointSettingsError, run_path
from sb3_hacl_bench.montezuma.methods import METHODS
from sb3_hacl_bench.montezuma.report import write_report
from sb3_hacl_bench.montezuma.run import run_montezuma

#: the commands' one-line description (the package's first paragraph)
DESCRIPTION = (
    "The CPU benchmark of Montezuma's Revenge: HACL+PPO against plain PPO, PPO with a count bonus on "
    "HACL's cells, PPO with RND and random play over a fixed budget, recording the four key points of "
    "the paper's Fig. 5 over training, as one JSON per run."
)


def _study(path: str, image: Optional[str], min_attempts: int) -> int:
    from sb3_hacl_bench.study import plot_study, study_markdown

    if min_attempts < 1:
        raise SystemExit(f"--min-attempts must be at least 1, got {min_attempts}")
    try:
        with open(path) as stream:
            run = json.load(stream)
        text = study_markdown(run, min_attempts)
        print(text, end="")
        if image:
            plot_study(run, image, min_attempts)
            print(f"wrote {image}")
    except (OSError, json.JSONDecodeError, KeyError, ValueError) as error:
        raise SystemExit(f"study: cannot read {path}: {error}") from None
    return 0


def main(argv: Optional[Sequence[str]] = None) -> int:
    from sb3_hacl.cli import _param

    parser = argparse.ArgumentParser(prog="python -m sb3_hacl_bench.montezuma", description=DESCRIPTION)
    commands = parser.add_subparsers(dest="command", required=True)
    run = commands.add_parser("run", help="one run (skipped if its JSON exists)")
    run.add_argument("--method", choices=METHODS, required=True)
    run.add_argument("--seed", type=int, default=0)
    run.add_argument("--frames", type=int, default=1_000_000, help="agent steps (default: 1M = 4M emulator frames)")
    run.add_argument("--n-envs", type=int, default=10)
    run.add_argument("--record-every", type=int, default=25_000)
    run.add_argument("--threads", type=int, default=None)
    run.add_argument(
        "--param",
        type=_param,
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a baseline's setting (repeatable; JSON values)",
    )
    run.add_argument(
        "--checkpoint-every",
        type=int,
        default=None,
        help="agent steps between checkpoints; run the same command again to continue a killed run",
    )
    run.add_argument("--out", default="docs/results/montezuma")
    report = commands.add_parser("report", help="plot and markdown table of the finished runs")
    report.add_argument("dir", nargs="+", help="folders of runs (one table; a method's other settings are rows of their own)")
    report.add_argument("--img", default="docs/img")
    report.add_argument("--png", default="montezuma_keypoints.png", help="the plot's file name in --img")
    report.add_argument(
        "--md", default=None, help="where to write the table (default: the first folder's report.md, for docs/benchmarks.md)"
    )
    study = commands.add_parser("study", help="HACL's success per target over a finished run (markdown; --img: a heat map)")
    study.add_argument("run", help="a HACL run's JSON")
    study.add_argument("--img", default=None, help="where to write the heat map (PNG)")
    study.add_argument("--min-attempts", type=int, default=5, help="the fewest attempts for a window's rate")
    args = parser.parse_args(argv)
    if args.command == "study":
        return _study(args.run, args.img, args.min_attempts)
    if args.command == "run":
        if os.path.exists(run_path(args.out, args.method, args.seed)):
            print(f"{run_path(args.out, args.method, args.seed)} exists: skipped")
            return 0
        try:
            result = run_montezuma(
                args.method,
                args.seed,
                args.frames,
                args.out,
                args.n_envs,
                args.record_every,
                args.threads,
                dict(args.param),
                args.checkpoint_every,
            )
        except CheckpointSettingsError as error:
            parser.error(str(error))  # exits 2, as for any bad argument
        print(json.dumps({k: result[k] for k in ("method", "seed", "frames", "wall_seconds", "first_reached")}))
        return 0
    return write_report(args.dir, args.img, args.png, args.md)
