"""
Fault injection for `sb3-hacl train` and its files: SIGKILL at random moments, each run resumed
to the end and its result checked; two writers on one folder; every kind of corrupt file; a full
disk during a checkpoint write. Writes the counts as JSON (docs/reliability.md shows them).

    python scripts/fault_injection.py --kills 20 --out docs/results/reliability/fault-injection.json

The default suite runs the same checks with fewer kills (tests/test_fault_injection.py).
"""

from __future__ import annotations

import argparse
import csv
import errno
import json
import os
import platform
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

CLI = [sys.executable, "-m", "sb3_hacl.cli"]
#: a run of a few seconds that checkpoints often, so that kills land in writes too
QUICK = ["--set", "seed_episodes=10", "--set", "n_explore=1", "--n-envs", "3", "--eval-episodes", "1"]
QUICK += ["--no-progress-bar", "--threads", "1", "--checkpoint-freq", "384"]


def _train(out: Path, timesteps: int, seed: int, *extra: str) -> list[str]:
    return [*CLI, "train", *QUICK, "--out", str(out), "--timesteps", str(timesteps), "--seed", str(seed), *extra]


def _steps(path: Path) -> list[float]:
    with open(path, newline="") as stream:
        return [float(row["time/total_timesteps"]) for row in csv.DictReader(stream) if row.get("time/total_timesteps")]


def kill_and_resume(out: Path, seed: int, rng: random.Random, long: bool = True) -> dict[str, Any]:
    """
    Start a run, SIGKILL it after a random delay, resume it, and check the result: exit 0, the
    budget reached, a loadable agent, no stale temporary files, metrics that do not overlap.

    :param long: a 400k-frame run, killed mid-training and resumed to 4,000 frames past its
        checkpoint; else a 20k-frame run, which the kill may catch in training, in its final
        evaluation or already finished, resumed to its own budget
    """
    from sb3_hacl.agent import HierarchicalAgent
    from sb3_hacl.checkpoint import read_checkpoint

    budget = 400_000 if long else 20_000
    process = subprocess.Popen(_train(out, budget, seed), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    delay = rng.uniform(4.0, 24.0)
    time.sleep(delay)
    finished_first = process.poll() is not None
    process.send_signal(signal.SIGKILL)
    process.wait()
    temporaries = [name for name in os.listdir(out) if name.startswith(".tmp-")] if out.exists() else []
    record: dict[str, Any] = {
        "seed": seed,
        "budget": budget,
        "delay_s": round(delay, 2),
        "finished_before_kill": finished_first,
    }
    record["mid_write"] = bool(temporaries)
    checkpoint = out / "checkpoint.zip"
    target = budget
    if (out / "summary.json").exists():  # the kill came after the run's last file: it was finished
        record.update(checkpoint_frames=read_checkpoint(checkpoint)[0]["frames"], resumed=False, ok=True, problems=[])
        return record
    if checkpoint.exists():
        frames = read_checkpoint(checkpoint)[0]["frames"]  # whole, whatever the moment of the kill
        record["checkpoint_frames"] = frames
        command = [*CLI, "train", "--resume", str(out), "--no-progress-bar", "--threads", "1"]
        if long:
            target = frames + 4000
            command += ["--timesteps", str(target)]
    else:  # killed before the first checkpoint: nothing to resume, the folder is started again
        record["checkpoint_frames"] = None
        target = 12_000
        command = _train(out, target, seed, "--overwrite")
    result = subprocess.run(command, capture_output=True, text=True, timeout=600)
    summary = json.loads((out / "summary.json").read_text()) if (out / "summary.json").exists() else {}
    problems = []
    if result.returncode != 0:
        problems.append(f"exit {result.returncode}: {result.stderr.strip().splitlines()[-1:] if result.stderr else ''}")
    if summary.get("frames", 0) < min(target, budget):
        problems.append(f"frames {summary.get('frames')} < {target}")
    try:
        HierarchicalAgent.load(out / "agent.zip")
    except (OSError, ValueError) as error:
        problems.append(f"agent: {error}")
    left = [name for name in os.listdir(out) if name.startswith(".tmp-")]
    if left:
        problems.append(f"temporary files left: {left}")
    parts = sorted(out.glob("metrics-part*.csv"))
    if parts and (out / "metrics.csv").exists():
        earlier, later = _steps(parts[-1]), _steps(out / "metrics.csv")
        if earlier and later and max(earlier) >= min(later):
            problems.append(f"metrics overlap: {max(earlier)} >= {min(later)}")
    record.update(resumed=True, ok=not problems, problems=problems, frames=summary.get("frames"))
    return record


def two_writers(out: Path, seed: int = 0, timesteps: int = 12_000) -> dict[str, Any]:
    """Two runs started together on one folder: exactly one writes it, the other is refused in one line."""
    processes = [
        subprocess.Popen(_train(out, timesteps, seed), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        for _ in range(2)
    ]
    results = [(process.wait(timeout=600), process.stderr.read()) for process in processes]  # type: ignore[union-attr]
    codes = sorted(code for code, _ in results)
    refusal = next((err for code, err in results if code != 0), "")
    ok = codes == [0, 1] and ("being written by another" in refusal or "holds another run" in refusal)
    return {"exit_codes": codes, "refusal": refusal.strip().splitlines()[-1:] if refusal else [], "ok": ok}


def corrupt_variants(path: Path, members: dict[str, bytes]) -> list[tuple[str, bytes]]:
    """Each way a zip file of ours can be damaged: truncations, zeroed spans, each member removed or garbled."""
    data = path.read_bytes()
    variants = [(f"truncated at {fraction:.0%}", data[: int(len(data) * fraction)]) for fraction in (0.0, 0.1, 0.5, 0.9, 0.99)]
    variants += [(f"zeroed at {fraction:.0%}", _zeroed(data, fraction)) for fraction in (0.2, 0.6)]
    for name in members:
        variants.append((f"without {name}", _zip({k: v for k, v in members.items() if k != name})))
        variants.append((f"{name} garbled", _zip({**members, name: b"\x00garbage" * 8})))
        variants.append((f"{name} halved", _zip({**members, name: members[name][: len(members[name]) // 2]})))
        if name.endswith(".json"):
            meta = json.loads(members[name])
            for key in list(meta)[:12]:
                reduced = {k: v for k, v in meta.items() if k != key}
                variants.append((f"{name} without {key!r}", _zip({**members, name: json.dumps(reduced).encode()})))
    return variants


def _zeroed(data: bytes, fraction: float) -> bytes:
    start = int(len(data) * fraction)
    return data[:start] + bytes(min(200, len(data) - start)) + data[start + 200 :]


def _zip(members: dict[str, bytes]) -> bytes:
    import io

    stream = io.BytesIO()
    with zipfile.ZipFile(stream, "w") as archive:
        for name, content in members.items():
            archive.writestr(name, content)
    return stream.getvalue()


def bad_files(folder: Path) -> dict[str, Any]:
    """Every corrupt variant of an agent, a checkpoint and a graph: each must give one ValueError naming the file."""
    from sb3_hacl import HACL, StateGraph
    from sb3_hacl.agent import HierarchicalAgent

    loaders: dict[str, Callable[[Path], Any]] = {
        "agent.zip": HierarchicalAgent.load,
        "checkpoint.zip": lambda path: HACL.load_checkpoint(path)[0].close(),
        "graph.npz": StateGraph.load,
    }
    tried, failures, optional = 0, [], []
    for name, load in loaders.items():
        source = folder / name
        with zipfile.ZipFile(source) as archive:
            members = {member: archive.read(member) for member in archive.namelist()}
        for label, data in corrupt_variants(source, members):
            target = folder / f"bad-{name}"
            target.write_bytes(data)
            tried += 1
            try:
                load(target)
            except ValueError as error:
                if str(target) not in str(error):
                    failures.append(f"{name} {label}: the error does not name the file: {error}")
            except Exception as error:
                failures.append(f"{name} {label}: {type(error).__name__}: {error}")
            else:  # an entry whose absence is allowed (older files lack it) may go; nothing else may
                (optional if " without '" in label else failures).append(f"{name} {label}: loaded")
    return {"tried": tried, "failures": failures, "optional": optional}


def full_disk(folder: Path) -> dict[str, Any]:
    """A checkpoint write that hits a full disk (ENOSPC at fsync and mid-write): the previous checkpoint survives."""
    import sb3_hacl.io_utils as io_utils
    from sb3_hacl import HACL
    from sb3_hacl.checkpoint import read_checkpoint

    path = folder / "checkpoint.zip"
    before = read_checkpoint(path)[0]["frames"]
    agent, _ = HACL.load_checkpoint(path)
    agent.learn(agent.frames + 1000)
    real_fsync, real_write = io_utils.os.fsync, zipfile.ZipFile.writestr
    survived = 0

    def no_space(*args: Any, **kwargs: Any) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    for patch in ("fsync", "write"):
        if patch == "fsync":
            io_utils.os.fsync = no_space  # type: ignore[assignment]
        else:
            zipfile.ZipFile.writestr = no_space  # type: ignore[method-assign,assignment]
        try:
            agent.save_checkpoint(path)
        except OSError:
            pass
        finally:
            io_utils.os.fsync, zipfile.ZipFile.writestr = real_fsync, real_write  # type: ignore[method-assign]
        left = [name for name in os.listdir(folder) if name.startswith(".tmp-")]
        survived += int(read_checkpoint(path)[0]["frames"] == before and not left)
    agent.close()
    return {"tried": 2, "survived": survived}


def _saved_files(folder: Path) -> None:
    from sb3_hacl import HACL
    from sb3_hacl.presets import get_preset

    config = get_preset("maze15").replace(seed_episodes=10, n_explore=1)
    agent = HACL("HACL/Maze15-v0", config=config, n_envs=2, seed=0, algo_kwargs={"n_steps": 32, "batch_size": 64})
    agent.learn(agent.seed_graph() + 500)
    agent.save(str(folder / "agent.zip"))
    agent.save_checkpoint(folder / "checkpoint.zip")
    agent.learner.graph.save(folder / "graph.npz")
    agent.close()


def run(kills: int, seed: int = 0, workdir: Path | None = None) -> dict[str, Any]:
    rng = random.Random(seed)
    root = Path(workdir or tempfile.mkdtemp(prefix="sb3-hacl-faults-"))
    records = [kill_and_resume(root / f"kill{i}", seed=i, rng=rng, long=i % 2 == 0) for i in range(kills)]
    writers = two_writers(root / "writers")
    files = root / "files"
    files.mkdir(exist_ok=True)
    _saved_files(files)
    corrupt = bad_files(files)
    disk = full_disk(files)
    shutil.rmtree(root, ignore_errors=True)
    lost = sum(not record["ok"] for record in records)
    return {
        "command": f"python scripts/fault_injection.py --kills {kills} --seed {seed}",
        "machine": f"{platform.platform()}, {os.cpu_count()} CPUs, Python {platform.python_version()}",
        "date": time.strftime("%Y-%m-%d"),
        "kills": kills,
        "kills_mid_write": sum(record["mid_write"] for record in records),
        "kills_before_first_checkpoint": sum(record["checkpoint_frames"] is None for record in records),
        "kills_after_the_run_finished": sum(record["finished_before_kill"] for record in records),
        "kills_survived": kills - lost,
        "runs_lost": lost,
        "two_writers": writers,
        "bad_files_tried": corrupt["tried"],
        "bad_files_failures": corrupt["failures"],
        "bad_files_optional_entries": corrupt["optional"],
        "full_disk_tried": disk["tried"],
        "full_disk_survived": disk["survived"],
        "records": records,
        "numpy": np.__version__,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--kills", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default=None, help="JSON to write (default: print only)")
    args = parser.parse_args()
    report = run(args.kills, args.seed)
    text = json.dumps(report, indent=1)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(text + "\n")
    print(
        f"{report['kills_survived']}/{report['kills']} kills survived ({report['kills_mid_write']} mid-write, "
        f"{report['kills_before_first_checkpoint']} before the first checkpoint), {report['runs_lost']} lost; "
        f"two writers: {'ok' if report['two_writers']['ok'] else 'FAILED'}; "
        f"{report['bad_files_tried']} bad files tried, {len(report['bad_files_failures'])} unclear; "
        f"full disk: {report['full_disk_survived']}/{report['full_disk_tried']} survived"
    )
    ok = not report["runs_lost"] and report["two_writers"]["ok"] and not report["bad_files_failures"]
    return 0 if ok and report["full_disk_survived"] == report["full_disk_tried"] else 1


if __name__ == "__main__":
    sys.exit(main())
