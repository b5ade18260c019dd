"""What ``sb3-hacl bench run`` and ``sb3-hacl bench report`` do."""

from __future__ import annotations

import argparse
import os
from typing import Any

from sb3_hacl_bench.grid import make_cells, pending_cells, run_grid
from sb3_hacl_bench.report import write_report


def bench_command(args: argparse.Namespace) -> int:
    if args.bench_command == "report":
        write_report(
            args.dir,
            args.markdown,
            args.img,
            command=args.run_command,
            throughput=[path for path in args.throughput if os.path.exists(path)],
            montezuma=args.montezuma or None,
        )
        print(f"wrote {args.markdown} and its plots in {args.img}")
        return 0
    cells = make_cells(
        args.tasks,
        args.methods,
        args.seeds,
        args.budget,
        args.flat_budget or args.budget,
        args.flat_seeds,
        check_freq=args.check_freq,
        rule=args.rule,
        params=args.param,
    )
    todo = pending_cells(cells, args.out)
    print(f"{len(cells)} cells, {len(cells) - len(todo)} finished, {len(todo)} to run")
    if args.dry_run:
        for cell in todo:
            print(f"  {cell.name} (budget {cell.budget:,})")
        return 0

    def report(result: dict[str, Any]) -> None:
        if "error" in result:
            print(f"FAILED {result['cell']}: {result['error']}", flush=True)
        else:
            solved = result["frames_to_solve"]
            print(
                f"{result['task']}/{result['method']}/seed{result['seed']}: "
                f"{'solved at ' + format(solved, ',') if solved is not None else 'unsolved'} "
                f"({result['frames']:,} frames, {result['wall_seconds']:.0f} s)",
                flush=True,
            )

    results = run_grid(
        cells,
        args.out,
        use_ray=False if args.no_ray else None,
        address=args.address,
        max_parallel=args.max_parallel,
        on_result=report,
    )
    failed = sum("error" in r for r in results)
    left = len(pending_cells(cells, args.out))
    print(f"ran {len(results)} cells ({failed} failed); {left} unfinished")
    return 1 if failed else 0
