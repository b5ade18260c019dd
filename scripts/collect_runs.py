"""Collect ``sb3-hacl train`` run folders into one ablation JSON (the shape of
``docs/results/long-horizon/ablation-*.json``): per run, its settings, the frames it solved at by
the stays-solved rule, and the graph's growth (frames, macro-states, targets) at every change.

Usage::

    python scripts/collect_runs.py --out docs/results/long-horizon/ablation-stall-draw.json \\
        --note "..." --run "auto=/tmp/stall/m20-auto-s106" --run "auto + stall_draw=100=/tmp/..."

A ``--run`` is ``LABEL=FOLDER[@LAYOUT]`` (the last ``=`` splits them). A run on a layout of its
own (``--env-kwargs``) names it after ``@``; otherwise the layout is the env id's name. A run
stopped by a signal has no ``summary.json``: its frames and first optimal check are read from
its ``metrics.csv``, and it is marked ``stopped_unfinished``.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
from pathlib import Path
from typing import Any


def _growth(metrics: Path) -> list[list[int]]:
    """(frames, n_macros, n_targets) at each row where either count changed."""
    out: list[list[int]] = []
    with metrics.open(newline="") as f:
        for row in csv.DictReader(f):
            if not row.get("hacl/n_macros"):
                continue
            point = [int(float(row["hacl/frames"])), int(float(row["hacl/n_macros"])), int(float(row["hacl/n_targets"]))]
            if not out or out[-1][1:] != point[1:]:
                out.append(point)
    return out


def _stalled_from(metrics: Path) -> int | None:
    """The first frame at which ``hacl/stalled`` read 1 (None: never, or the column is absent)."""
    with metrics.open(newline="") as f:
        for row in csv.DictReader(f):
            if row.get("hacl/stalled") and float(row["hacl/stalled"]) > 0:
                return int(float(row["hacl/frames"]))
    return None


def _summary(folder: Path) -> dict[str, Any]:
    """The run's ``summary.json``; for a run stopped by a signal (no summary), what its metrics say."""
    path = folder / "summary.json"
    if path.is_file():
        return json.loads(path.read_text())  # type: ignore[no-any-return]
    frames, first_optimal = 0, None
    with (folder / "metrics.csv").open(newline="") as f:
        for row in csv.DictReader(f):
            if row.get("hacl/frames"):
                frames = int(float(row["hacl/frames"]))
            if first_optimal is None and row.get("hacl/optimal") and float(row["hacl/optimal"]) > 0:
                first_optimal = frames
    return {"frames": frames, "solved_at_frames": None, "first_optimal_frames": first_optimal}


def collect(label: str, folder: Path, layout: str | None) -> dict[str, Any]:
    args = json.loads((folder / "train_args.json").read_text())
    summary = _summary(folder)
    sets = list(args.get("set") or [])
    command = f"sb3-hacl train --env {args['env']}"
    if args.get("env_kwargs"):
        command += " --env-kwargs '<the layout's kwargs, sb3_hacl_bench.tasks.TASKS[layout].env_kwargs>'"
    command += "".join(f" --set {s}" for s in sets)
    command += (
        f" --seed {args['seed']} --timesteps {args['timesteps']} --check-freq {args['check_freq']}"
        " --stop-on-solve --threads 1 --no-progress-bar --checkpoint-freq 0"
    )
    finished = summary["frames"] >= args["timesteps"] or summary["solved_at_frames"] is not None
    return {
        "run": label,
        "layout": layout or args["env"].split("/")[-1].removesuffix("-v0").lower(),
        "set": sets,
        "seed": args["seed"],
        "check_freq": args["check_freq"],
        "timesteps": args["timesteps"],
        "command": command,
        "finished": bool(finished),
        "frames": summary["frames"],
        "solved_at_frames": summary["solved_at_frames"],
        "first_optimal_frames": summary["first_optimal_frames"],
        "stopped_unfinished": not finished,
        "stalled_from_frames": _stalled_from(folder / "metrics.csv"),
        "growth": _growth(folder / "metrics.csv"),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--note", required=True)
    parser.add_argument("--date", required=True, help="the runs' date, YYYY-MM-DD")
    parser.add_argument("--run", action="append", required=True, help="LABEL=FOLDER[@LAYOUT]")
    ns = parser.parse_args()
    runs = []
    for spec in ns.run:
        label, _, rest = spec.rpartition("=")
        folder, _, layout = rest.partition("@")
        if not label or not Path(folder, "train_args.json").is_file() or not Path(folder, "metrics.csv").is_file():
            parser.error(f"--run {spec!r}: want LABEL=FOLDER with train_args.json and metrics.csv in FOLDER")
        runs.append(collect(label, Path(folder), layout or None))
    machine = f"{platform.machine()}, {len(os.sched_getaffinity(0))} cores, Python {platform.python_version()}"
    ns.out.write_text(json.dumps({"machine": machine, "date": ns.date, "note": ns.note, "runs": runs}, indent=1) + "\n")
    print(f"{len(runs)} runs -> {ns.out}")


if __name__ == "__main__":
    main()
