"""Print the markdown tables of docs/results.md from the raw JSON in docs/results/ (nothing typed by hand)."""

from __future__ import annotations

import glob
import json
import os
import statistics

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def fmt(frames) -> str:
    return "not solved" if frames is None else f"{frames / 1e6:.3f}M"


def main() -> None:
    for path in sorted(glob.glob(os.path.join(ROOT, "docs", "results", "hierarchy", "*.json"))):
        with open(path) as stream:
            summary = json.load(stream)
        if "mode" not in summary or summary["mode"] != "hacl":  # flat baselines have their own table
            continue
        solved = [f for f in summary["frames_to_solve"] if f is not None]
        print(f"### {summary['mode']} {summary['env']} {summary['algo']} {' '.join(summary['extra_args'])}".rstrip())
        print()
        print(f"`{summary['command']}` ({summary['date']}, {summary['machine']})")
        print()
        print("| seed | frames to the optimal policy | frames run | wall s | eval success | eval return |")
        print("|---|---|---|---|---|---|")
        for run in summary["runs"]:
            evaluation = run.get("evaluation") or {}
            success = evaluation.get("success_rate")
            mean_return = evaluation.get("mean_return", run.get("final_mean_return"))
            print(
                f"| {run['seed']} | {fmt(run.get('solved_at_frames'))} | {run.get('frames', 0) / 1e6:.3f}M | "
                f"{run.get('wall_seconds')} | {'-' if success is None else f'{success:.3f}'} | "
                f"{'-' if mean_return is None else f'{mean_return:.3f}'} |"
            )
        line = f"Solved {summary['solved']} within {summary['budget'] / 1e6:g}M frames"
        if solved:
            line += f"; median {fmt(statistics.median(solved))}, range {fmt(min(solved))} to {fmt(max(solved))}"
        print()
        print(line + f". Raw: `docs/results/hierarchy/{os.path.basename(path)}`.")
        print()


if __name__ == "__main__":
    main()
