"""
A tuning run (tuning seeds 100+ only, never the reported seeds 0-9): one benchmark cell of any
task and method, with a HACL preset's fields overridden, written under ``<out>/<variant>/`` and
summarised as one line of ``<out>.jsonl``. It is the benchmark's own cell (same checks, same
frames, the stays-solved rule), so a tuning result reads like a reported one.

    python scripts/tune_cell.py --variant probe100 --task pointmaze15 --method hacl-sac \
        --preset pointmaze --override probe_steps=100 --seed 100 --out docs/results/tuning/pointmaze
"""

from __future__ import annotations

import argparse
import json
import os

from sb3_hacl.hacl import EXECUTOR_DEFAULTS
from sb3_hacl.presets import PRESETS
from sb3_hacl_bench import cells
from sb3_hacl_bench.cells import Cell, run_cell


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--variant", required=True)
    parser.add_argument("--method", default="hacl-sac")
    parser.add_argument("--task", default="pointmaze15")
    parser.add_argument("--override", action="append", default=[], help="preset field=JSON value")
    parser.add_argument(
        "--preset",
        default="pointmaze",
        help="the preset the overrides change (the method's; hacl-auto: none)",
    )
    parser.add_argument(
        "--executor",
        action="append",
        default=[],
        help="ALGO:field=JSON over EXECUTOR_DEFAULTS[ALGO], e.g. sac:gradient_steps=8 (HACL and the baselines alike)",
    )
    parser.add_argument("--seed", type=int, default=100)
    parser.add_argument("--budget", type=int, default=500_000)
    parser.add_argument("--check-freq", type=int, default=25_000)
    parser.add_argument("--out", default="docs/results/tuning/pointmaze")
    args = parser.parse_args()
    if args.seed < 100:
        raise SystemExit(f"--seed {args.seed}: tuning uses seeds 100+ only; seeds below 100 are reported")
    overrides = {}
    for item in args.override:
        name, _, value = item.partition("=")
        overrides[name] = json.loads(value)
    if overrides and args.method == "hacl-auto":  # auto chooses the rest around the overrides
        choose = cells._hacl_config
        cells._hacl_config = lambda cell, out: (
            {"preset": "auto", **overrides} if cell.method == "hacl-auto" else choose(cell, out)
        )
    elif overrides:
        PRESETS[args.preset] = PRESETS[args.preset].replace(**overrides)
    executor: dict[str, dict[str, object]] = {}
    for item in args.executor:
        algo, _, setting = item.partition(":")
        name, _, value = setting.partition("=")
        if algo not in EXECUTOR_DEFAULTS or not name or not value:
            raise SystemExit(f"--executor {item!r}: expected ALGO:field=value with ALGO in {sorted(EXECUTOR_DEFAULTS)}")
        try:
            parsed = json.loads(value)
        except json.JSONDecodeError as error:
            raise SystemExit(f"--executor {item!r}: the value {value!r} is not JSON ({error})") from None
        executor.setdefault(algo, {})[name] = EXECUTOR_DEFAULTS[algo][name] = parsed
    out = os.path.join(args.out, args.variant)
    result = run_cell(Cell(args.task, args.method, args.seed, args.budget, check_freq=args.check_freq), out)
    summary = {
        "variant": args.variant,
        "method": args.method,
        "task": args.task,
        "seed": args.seed,
        "preset": "auto" if args.method == "hacl-auto" else args.preset,
        "overrides": overrides,
        **({"executor": executor} if executor else {}),
        "budget": args.budget,
        "frames_to_solve": result["frames_to_solve"],
        "first_optimal": result["first_optimal"],
        "best_success": max((point.get("success_rate", 0.0) for point in result["curve"]), default=0.0),
        "final_success": result["curve"][-1].get("success_rate") if result["curve"] else None,
        "wall_seconds": result["wall_seconds"],
        "file": os.path.join(out, args.task, result["method"], f"seed{args.seed}.json"),
    }
    with open(args.out + ".jsonl", "a") as stream:
        stream.write(json.dumps(summary) + "\n")
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
