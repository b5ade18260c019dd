"""
Time one benchmark cell and print what it learned, to compare two checkouts of the code on the same
cell: a change that should only be faster must give the same curve. Run it from each checkout.

    OMP_NUM_THREADS=1 PYTHONPATH=.:benchmarks python scripts/cell_timing.py TASK METHOD OUT FRAMES [--seed 101]

Prints one JSON object: the wall seconds, the frames to solve, the frames, the check curve and the
final record (cut to 300 characters).
"""

from __future__ import annotations

import argparse
import json
import time

import torch

from sb3_hacl_bench.cells import Cell, run_cell


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("task")
    parser.add_argument("method")
    parser.add_argument("out")
    parser.add_argument("frames", type=int)
    parser.add_argument("--seed", type=int, default=101)
    args = parser.parse_args()
    if args.seed < 100:
        raise SystemExit(f"--seed {args.seed}: timing runs use seeds 100+ only; seeds below 100 are reported")
    torch.set_num_threads(1)
    start = time.time()
    result = run_cell(Cell(args.task, args.method, args.seed, args.frames, check_freq=12000), args.out)
    record = {
        "wall": time.time() - start,
        "fts": result["frames_to_solve"],
        "frames": result["frames"],
        "curve": result["curve"],
        "final": str(result.get("final"))[:300],
    }
    print(json.dumps(record))


if __name__ == "__main__":
    main()
