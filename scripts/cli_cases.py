"""
Bad input to every ``sb3-hacl`` command, run as a user runs it (a subprocess from a fresh shell),
and how each ends: **one line** (a non-zero exit and one ``sb3-hacl`` line naming the parameter or
file), a **traceback**, or **silent** (exit 0: the bad input was accepted, clamped or ignored).

    python scripts/cli_cases.py --out docs/results/reliability/cli-cases.json

``tests/test_cli_cases.py`` runs a sample of the cases in the default suite; this script runs all.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
import zipfile
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
import hostile_files

CLI = [sys.executable, "-m", "sb3_hacl.cli"]
TRAIN = [
    "train",
    "--no-progress-bar",
    "--timesteps",
    "2000",
    "--set",
    "seed_episodes=2",
    "--n-envs",
    "2",
    "--set",
    "n_explore=1",
]


@dataclass
class Case:
    """One bad input: the arguments (``{run}``, ``{agent}``, ``{dir}`` filled in) and what prepares its files."""

    command: str
    name: str
    argv: list[str]
    setup: Callable[[Path, Path], None] | None = None  # (this case's copy of the base run, its folder)


def _edit_train_args(edit: Callable[[dict[str, Any]], Any]) -> Callable[[Path, Path], None]:
    def setup(run: Path, folder: Path) -> None:
        args = json.loads((run / "train_args.json").read_text())
        result = edit(args)
        (run / "train_args.json").write_text(json.dumps(args if result is None else result))

    return setup


def _edit_checkpoint(edit: Callable[[dict[str, Any]], Any]) -> Callable[[Path, Path], None]:
    def setup(run: Path, folder: Path) -> None:
        members = hostile_files._members(run / "checkpoint.zip")
        hostile_files._zip(run / "checkpoint.zip", hostile_files._edit_json(members, "checkpoint.json", edit))

    return setup


def _write(name: str, data: bytes) -> Callable[[Path, Path], None]:
    return lambda run, folder: (folder / name).write_bytes(data)


def _rename_step_column(run: Path, folder: Path) -> None:
    text = (run / "metrics.csv").read_text()
    (run / "metrics.csv").write_text(text.replace("time/total_timesteps", "time/steps", 1))


def _no_checkpoint(run: Path, folder: Path) -> None:
    (run / "checkpoint.zip").unlink()
    (run / "agent.zip").unlink()
    (run / "summary.json").unlink()


def _truncate(name: str) -> Callable[[Path, Path], None]:
    def setup(run: Path, folder: Path) -> None:
        data = (run / name).read_bytes()
        (run / name).write_bytes(data[: len(data) // 2])

    return setup


def _hacl_json(edit: Callable[[dict[str, Any]], Any]) -> Callable[[Path, Path], None]:
    def setup(run: Path, folder: Path) -> None:
        members = hostile_files._members(run / "agent.zip")
        hostile_files._zip(run / "agent.zip", hostile_files._edit_json(members, "hacl.json", edit))

    return setup


def _huge_array_claim(run: Path, folder: Path) -> None:
    members = hostile_files._members(run / "agent.zip")
    tables = hostile_files._members_of(members["tables.npz"])
    tables["graph_positions.npy"] = hostile_files._lying_npy((1 << 40, 2))
    members["tables.npz"] = hostile_files._zip_bytes(tables)
    hostile_files._zip(run / "agent.zip", members)


def cases() -> list[Case]:
    """Every bad input, by command."""
    r, a = "{run}", "{agent}"
    train = [
        Case("train", "--timesteps 0", [*TRAIN, "--timesteps", "0", "--out", "{dir}/t"]),
        Case("train", "--timesteps abc", [*TRAIN, "--timesteps", "abc", "--out", "{dir}/t"]),
        Case("train", "--n-envs 0", [*TRAIN, "--n-envs", "0", "--out", "{dir}/t"]),
        Case("train", "--seed -1", [*TRAIN, "--seed", "-1", "--out", "{dir}/t"]),
        Case("train", "--seed 2**33", [*TRAIN, "--seed", str(2**33), "--out", "{dir}/t"]),
        Case("train", "--algo nope", [*TRAIN, "--algo", "nope", "--out", "{dir}/t"]),
        Case("train", "--algo-kwargs not JSON", [*TRAIN, "--algo-kwargs", "{nope", "--out", "{dir}/t"]),
        Case("train", "--algo-kwargs a list", [*TRAIN, "--algo-kwargs", "[1]", "--out", "{dir}/t"]),
        Case("train", "--algo-kwargs n_steps -1", [*TRAIN, "--algo-kwargs", '{"n_steps": -1}', "--out", "{dir}/t"]),
        Case("train", "--algo-kwargs unknown key", [*TRAIN, "--algo-kwargs", '{"nope": 1}', "--out", "{dir}/t"]),
        Case(
            "train",
            "--env-kwargs max_episode_steps -1",
            [*TRAIN, "--env-kwargs", '{"max_episode_steps": -1}', "--out", "{dir}/t"],
        ),
        Case(
            "train",
            "--env-kwargs max_episode_steps text",
            [*TRAIN, "--env-kwargs", '{"max_episode_steps": "x"}', "--out", "{dir}/t"],
        ),
        Case("train", "--env-kwargs unknown key", [*TRAIN, "--env-kwargs", '{"nope": 1}', "--out", "{dir}/t"]),
        Case("train", "--env unknown id", [*TRAIN, "--env", "Nope-v0", "--out", "{dir}/t"]),
        Case(
            "train", "--env unknown id with --preset", [*TRAIN, "--env", "Nope-v0", "--preset", "maze15", "--out", "{dir}/t"]
        ),
        Case(
            "train",
            "--env unknown module",
            [*TRAIN, "--env", "no_such_module:Nope-v0", "--preset", "maze15", "--out", "{dir}/t"],
        ),
        Case("train", "--preset nope", [*TRAIN, "--preset", "nope", "--out", "{dir}/t"]),
        Case("train", "--set without =", [*TRAIN, "--set", "delta", "--out", "{dir}/t"]),
        Case(
            "train",
            "--set huge capacity",
            [*TRAIN, "--set", "max_macros=1000000", "--set", "max_targets=100000", "--out", "{dir}/t"],
        ),
        Case("train", "--set delta=-1", [*TRAIN, "--set", "delta=-1", "--out", "{dir}/t"]),
        Case("train", "--set unknown key", [*TRAIN, "--set", "nope=1", "--out", "{dir}/t"]),
        Case("train", "--set max_targets=0", [*TRAIN, "--set", "max_targets=0", "--out", "{dir}/t"]),
        Case("train", "--set option_steps=text", [*TRAIN, "--set", "option_steps=abc", "--out", "{dir}/t"]),
        Case("train", "--wrapper unknown module", [*TRAIN, "--wrapper", "no_such_module:W", "--out", "{dir}/t"]),
        Case("train", "--wrapper bad kwargs", [*TRAIN, "--wrapper", "gymnasium.wrappers:TimeLimit:{x", "--out", "{dir}/t"]),
        Case("train", "--wrapper not a wrapper", [*TRAIN, "--wrapper", "collections:OrderedDict", "--out", "{dir}/t"]),
        Case(
            "train",
            "--wrapper wrong kwargs",
            [*TRAIN, "--wrapper", 'gymnasium.wrappers:TimeLimit:{"nope": 1}', "--out", "{dir}/t"],
        ),
        Case("train", "--check-freq 0", [*TRAIN, "--check-freq", "0", "--out", "{dir}/t"]),
        Case("train", "--eval-episodes 0", [*TRAIN, "--eval-episodes", "0", "--out", "{dir}/t"]),
        Case("train", "--checkpoint-freq -1", [*TRAIN, "--checkpoint-freq", "-1", "--out", "{dir}/t"]),
        Case("train", "--vec-env bogus", [*TRAIN, "--vec-env", "bogus", "--out", "{dir}/t"]),
        Case("train", "--rule bogus", [*TRAIN, "--rule", "bogus", "--out", "{dir}/t"]),
        Case("train", "--ablation bogus", [*TRAIN, "--ablation", "bogus", "--out", "{dir}/t"]),
        Case("train", "--threads 0", [*TRAIN, "--threads", "0", "--out", "{dir}/t"]),
        Case("train", "--device bogus", [*TRAIN, "--device", "bogus", "--out", "{dir}/t"]),
        Case("train", "--timesteps used up by the seeding", [*TRAIN, "--timesteps", "10", "--out", "{dir}/t"]),
        Case("train", "--out is a file", [*TRAIN, "--out", "{dir}/file"], _write("file", b"x")),
        Case("train", "--out holds a run without a checkpoint", [*TRAIN, "--out", r], _no_checkpoint),
        Case("train", "--out holds a run", [*TRAIN, "--out", r]),
        Case("train", "--unknown flag", ["train", "--bogus"]),
        Case("train", "--timesteps abbreviated", ["train", "--time", "5"]),
    ]
    resume = [
        Case("resume", "--resume a missing folder", ["train", "--resume", "{dir}/nope"]),
        Case(
            "resume",
            "--resume a folder without a run",
            ["train", "--resume", "{dir}/empty"],
            lambda run, folder: (folder / "empty").mkdir(),
        ),
        Case("resume", "--resume with --overwrite", ["train", "--resume", r, "--overwrite"]),
        Case("resume", "--resume with --seed", ["train", "--resume", r, "--seed", "3"]),
        Case("resume", "--resume with --set", ["train", "--resume", r, "--set", "delta=2"]),
        Case("resume", "--resume --timesteps not more", ["train", "--resume", r, "--timesteps", "100"]),
        Case("resume", "--resume a finished run", ["train", "--resume", r]),
        Case(
            "resume",
            "train_args.json not JSON",
            ["train", "--resume", r, "--timesteps", "4000"],
            lambda run, f: (run / "train_args.json").write_text("{x"),
        ),
        Case(
            "resume",
            "train_args.json a list",
            ["train", "--resume", r, "--timesteps", "4000"],
            lambda run, f: (run / "train_args.json").write_text("[1]"),
        ),
        Case(
            "resume",
            "train_args.json without env",
            ["train", "--resume", r, "--timesteps", "4000"],
            _edit_train_args(lambda args: args.pop("env")),
        ),
        Case(
            "resume",
            "train_args.json env a number",
            ["train", "--resume", r, "--timesteps", "4000"],
            _edit_train_args(lambda args: args.update(env=3)),
        ),
        Case(
            "resume",
            "train_args.json set edited",
            ["train", "--resume", r, "--timesteps", "4000"],
            _edit_train_args(lambda args: args["set"].append("conductor_lr=0.3")),
        ),
        Case(
            "resume",
            "train_args.json unknown entry",
            ["train", "--resume", r, "--timesteps", "4000"],
            _edit_train_args(lambda args: args.update(nope=1)),
        ),
        Case(
            "resume",
            "train_args.json seed differs",
            ["train", "--resume", r, "--timesteps", "4000"],
            _edit_train_args(lambda args: args.update(seed=5)),
        ),
        Case(
            "resume", "metrics.csv step column renamed", ["train", "--resume", r, "--timesteps", "4000"], _rename_step_column
        ),
        Case(
            "resume",
            "checkpoint torch rng garbled",
            ["train", "--resume", r, "--timesteps", "4000"],
            _edit_checkpoint(lambda m: m["rng"].update(torch="AAAA")),
        ),
        Case(
            "resume",
            "checkpoint numpy rng garbled",
            ["train", "--resume", r, "--timesteps", "4000"],
            _edit_checkpoint(lambda m: m["rng"].update(numpy=[1, 2])),
        ),
        Case("resume", "checkpoint truncated", ["train", "--resume", r, "--timesteps", "4000"], _truncate("checkpoint.zip")),
        Case(
            "resume",
            "checkpoint.json init_args a list",
            ["train", "--resume", r, "--timesteps", "4000"],
            _edit_checkpoint(lambda m: m.update(init_args=[1])),
        ),
        Case(
            "resume",
            "checkpoint frames negative",
            ["train", "--resume", r, "--timesteps", "4000"],
            _edit_checkpoint(lambda m: m.update(frames=-5)),
        ),
    ]
    evaluate = [
        Case("evaluate", "a missing file", ["evaluate", "{dir}/nope.zip"]),
        Case("evaluate", "not a zip", ["evaluate", "{dir}/bad.zip"], _write("bad.zip", b"not a zip")),
        Case("evaluate", "an empty file", ["evaluate", "{dir}/empty.zip"], _write("empty.zip", b"")),
        Case("evaluate", "a folder", ["evaluate", r]),
        Case("evaluate", "a truncated agent", ["evaluate", a], _truncate("agent.zip")),
        Case(
            "evaluate",
            "a zip of something else",
            ["evaluate", "{dir}/other.zip"],
            lambda run, f: zipfile.ZipFile(f / "other.zip", "w").writestr("x", "y"),
        ),
        Case("evaluate", "--episodes 0", ["evaluate", a, "--episodes", "0"]),
        Case("evaluate", "--seed -1", ["evaluate", a, "--seed", "-1"]),
        Case("evaluate", "--env unknown id", ["evaluate", a, "--env", "Nope-v0"]),
        Case("evaluate", "--env another space", ["evaluate", a, "--env", "HACL/Maze20-v0", "--episodes", "1"]),
        Case("evaluate", "--goal not numbers", ["evaluate", a, "--goal", "a,b"]),
        Case("evaluate", "--goal wrong dimension", ["evaluate", a, "--goal", "1,2,3", "--episodes", "1"]),
        Case("evaluate", "--goal nan", ["evaluate", a, "--goal", "nan,1"]),
        Case("evaluate", "an array header claiming 16 TiB", ["evaluate", a], _huge_array_claim),
        Case(
            "evaluate",
            "max_targets 100000 in the file",
            ["evaluate", a],
            _hacl_json(lambda m: m["config"].update(max_targets=100_000, max_macros=1_000_000)),
        ),
        Case(
            "evaluate",
            "observation space bound -1",
            ["evaluate", a],
            _hacl_json(lambda m: m.update(task_observation_space={"type": "Discrete", "n": -1})),
        ),
        Case(
            "evaluate",
            "metadata env_kwargs a list",
            ["evaluate", a],
            _hacl_json(lambda m: m["metadata"].update(env_kwargs=[1])),
        ),
        Case("evaluate", "format version 99", ["evaluate", a], _hacl_json(lambda m: m.update(format_version=99))),
    ]
    plot = [
        Case("plot", "a missing folder", ["plot", "{dir}/nope"]),
        Case("plot", "a folder without a run", ["plot", "{dir}/empty"], lambda run, f: (f / "empty").mkdir()),
        Case("plot", "metrics.csv empty", ["plot", r], lambda run, f: (run / "metrics.csv").write_text("")),
        Case("plot", "metrics.csv torn row", ["plot", r], lambda run, f: (run / "metrics.csv").write_text("a,b\n1\n")),
        Case("plot", "--out is a file", ["plot", r, "--out", "{dir}/file"], _write("file", b"x")),
    ]
    delta = [
        Case("delta", "--env unknown id", ["delta", "--env", "Nope-v0", "--out", "{dir}/d"]),
        Case("delta", "--seed -1", ["delta", "--seed", "-1", "--out", "{dir}/d"]),
        Case("delta", "--deltas -1", ["delta", "--deltas", "-1", "--out", "{dir}/d"]),
        Case("delta", "--deltas abc", ["delta", "--deltas", "abc", "--out", "{dir}/d"]),
        Case("delta", "--episodes 0", ["delta", "--episodes", "0", "--out", "{dir}/d"]),
        Case("delta", "--clip -1", ["delta", "--clip", "-1", "--out", "{dir}/d"]),
        Case("delta", "--max-macros 1", ["delta", "--max-macros", "1", "--episodes", "1", "--out", "{dir}/d"]),
        Case("delta", "--m1 0", ["delta", "--m1", "0", "--out", "{dir}/d"]),
    ]
    others = [
        Case("bench", "run --tasks unknown", ["bench", "run", "--tasks", "nope", "--dry-run", "--out", "{dir}/b"]),
        Case("bench", "run --methods unknown", ["bench", "run", "--methods", "nope", "--dry-run", "--out", "{dir}/b"]),
        Case("bench", "run --budget 0", ["bench", "run", "--budget", "0", "--dry-run", "--out", "{dir}/b"]),
        Case("bench", "run --param without =", ["bench", "run", "--param", "beta", "--dry-run", "--out", "{dir}/b"]),
        Case(
            "bench",
            "report a missing folder",
            ["bench", "report", "{dir}/nope", "--markdown", "{dir}/b.md", "--img", "{dir}/img"],
        ),
        Case("upgrade", "without --trust", ["upgrade", a]),
        Case("upgrade", "a missing file", ["upgrade", "{dir}/nope.zip", "--trust"]),
        Case("cli", "no command", []),
        Case("cli", "an unknown command", ["bogus"]),
        Case("cli", "an unknown option", ["--bogus"]),
    ]
    return train + resume + evaluate + plot + delta + others


def run_case(case: Case, base: Path, workdir: Path) -> dict[str, Any]:
    """Run one case in a fresh copy of the base run; classify how it ended."""
    folder = Path(tempfile.mkdtemp(dir=workdir))
    run = folder / "run"
    shutil.copytree(base, run)
    if case.setup is not None:
        case.setup(run, folder)
    argv = [
        part.replace("{run}", str(run)).replace("{agent}", str(run / "agent.zip")).replace("{dir}", str(folder))
        for part in case.argv
    ]
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    completed = subprocess.run([*CLI, *argv], capture_output=True, text=True, cwd=folder, env=env, timeout=600)
    lines = [line for line in completed.stderr.splitlines() if line.strip()]
    if "Traceback" in completed.stderr:
        ending = "traceback"
    elif completed.returncode == 0:
        ending = "silent"
    elif len(lines) == 1 and lines[0].startswith("sb3-hacl"):
        ending = "one line"
    else:
        ending = "several lines"
    shutil.rmtree(folder, ignore_errors=True)
    return {
        "command": case.command,
        "case": case.name,
        "ending": ending,
        "returncode": completed.returncode,
        "message": (lines[-1] if lines else (completed.stdout.strip().splitlines() or [""])[-1])[:300],
    }


def run(workdir: Path, selected: list[Case] | None = None, workers: int = 2) -> dict[str, Any]:
    base = hostile_files.make_base_run(workdir)
    chosen = cases() if selected is None else selected
    with ThreadPoolExecutor(max_workers=workers) as pool:
        records = list(pool.map(lambda case: run_case(case, base, workdir), chosen))
    table: dict[str, dict[str, int]] = {}
    for record in records:
        row = table.setdefault(record["command"], {"tried": 0, "one line": 0, "several lines": 0, "traceback": 0, "silent": 0})
        row["tried"] += 1
        row[record["ending"]] += 1
    return {"table": table, "records": records}


def markdown(result: dict[str, Any]) -> str:
    """The table docs/reliability.md shows: per command, how the cases ended."""
    rows = ["| command | tried | one line | several lines | traceback | silent |", "|---|---:|---:|---:|---:|---:|"]
    total = dict.fromkeys(("tried", "one line", "several lines", "traceback", "silent"), 0)
    for command, row in result["table"].items():
        rows.append(f"| `{command}` | " + " | ".join(str(row[key]) for key in total) + " |")
        for key in total:
            total[key] += row[key]
    rows.append("| all | " + " | ".join(f"**{total[key]}**" for key in total) + " |")
    return "\n".join(rows)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default="docs/results/reliability/cli-cases.json")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    start = time.time()
    with tempfile.TemporaryDirectory() as workdir:
        result = run(Path(workdir), workers=args.workers)
    result["machine"] = {"platform": platform.platform(), "cpus": os.cpu_count(), "python": platform.python_version()}
    result["command"] = "python scripts/cli_cases.py " + " ".join(sys.argv[1:])
    result["seconds"] = round(time.time() - start, 1)
    result["date"] = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=1) + "\n")
    print(markdown(result))
    bad = [r for r in result["records"] if r["ending"] != "one line"]
    for record in bad:
        print(f"{record['ending']}: {record['command']} {record['case']}: {record['message']}")
    print(f"{len(result['records'])} cases, {len(bad)} not one line")
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
