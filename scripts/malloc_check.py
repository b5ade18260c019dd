"""
glibc's malloc and a CNN executor: PPO on Montezuma (the bench's Atari executor, 84x84 frames, batch
256) run as a fresh process with glibc's default allocator settings and with the two settings that
keep freed memory in the heap (``MALLOC_MMAP_THRESHOLD_`` and ``MALLOC_TRIM_THRESHOLD_``), one after
the other, alternating, ``--repeats`` times. With the defaults, every large buffer torch frees goes
back to the kernel and the next one is faulted in again page by page; the check reports agent
steps per second, the kernel (sys) time, the minor page faults and the peak memory of each run.
Each repeat's ratio is taken against the default run of the same repeat.

    .venv/bin/python scripts/malloc_check.py --steps 25000 --repeats 2
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
KEEP_FREED_MEMORY = {"MALLOC_MMAP_THRESHOLD_": str(2**30), "MALLOC_TRIM_THRESHOLD_": str(2**30)}


def one_run(steps: int, seed: int, env: dict[str, str]) -> dict[str, float]:
    """One bench run of plain PPO on Montezuma in a fresh process with ``env`` added to its environment."""
    with tempfile.TemporaryDirectory() as out:
        command = [sys.executable, "-m", "sb3_hacl_bench.montezuma", "run", "--method", "ppo", "--seed", str(seed)]
        command += ["--frames", str(steps), "--threads", "1", "--out", out]
        # no pipe: wait4 (for the child's own rusage) would deadlock on a full one; errors go to stderr
        process = subprocess.Popen(command, env={**os.environ, "OMP_NUM_THREADS": "1", **env}, stdout=subprocess.DEVNULL)
        _, status, usage = os.wait4(process.pid, 0)
        if os.waitstatus_to_exitcode(status) != 0:
            raise RuntimeError(f"{' '.join(command)} failed (its stderr is above)")
        with open(os.path.join(out, "ppo", f"seed{seed}.json")) as f:
            result = json.load(f)
    return {
        "agent_steps_per_second": result["agent_steps_per_second"],
        "user_seconds": round(usage.ru_utime, 1),
        "sys_seconds": round(usage.ru_stime, 1),
        "minor_page_faults": usage.ru_minflt,
        "peak_rss_mib": round(usage.ru_maxrss / 1024),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=25_000, help="agent steps per run")
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default=os.path.join(ROOT, "docs", "results", "malloc.json"))
    args = parser.parse_args()
    runs: dict[str, list[dict[str, float]]] = {"glibc defaults": [], "keep freed memory": []}
    for _ in range(args.repeats):  # alternate, so that machine drift hits both alike
        runs["glibc defaults"].append(one_run(args.steps, args.seed, {}))
        runs["keep freed memory"].append(one_run(args.steps, args.seed, KEEP_FREED_MEMORY))
        print(json.dumps({name: rows[-1] for name, rows in runs.items()}))
    ratios = [
        kept["agent_steps_per_second"] / default["agent_steps_per_second"]
        for default, kept in zip(runs["glibc defaults"], runs["keep freed memory"], strict=True)
    ]
    result = {
        "command": " ".join([os.path.relpath(sys.argv[0], ROOT), *sys.argv[1:]]),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}",
        "steps": args.steps,
        "settings": KEEP_FREED_MEMORY,
        "runs": runs,
        "speedup_per_repeat": [round(r, 3) for r in ratios],
        "speedup_median": round(float(np.median(ratios)), 3),
    }
    from sb3_hacl.io_utils import atomic_write_text

    atomic_write_text(args.out, json.dumps(result, indent=1))
    print(f"speed-up {result['speedup_median']}x; wrote {args.out}")


if __name__ == "__main__":
    main()
