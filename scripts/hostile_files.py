"""
An adversarial corpus against every way sb3-hacl reads a file: each payload is planted in a copy
of a real run folder (``agent.zip``, ``checkpoint.zip``, ``train_args.json``) and tried under each
entry point that reads it: ``HierarchicalAgent.load``, ``HACL.load_checkpoint``,
``sb3-hacl evaluate``, ``sb3-hacl plot`` and ``sb3-hacl train --resume``, none with ``trust``.

A try passes if the load is refused with one line (a ``ValueError`` in the API, one ``sb3-hacl:``
line and a non-zero exit on the CLI), the planted module's code did not run (it writes a marker
file when imported), nothing was written outside the run folder, and no more bytes were inflated
from any zip member than the limit allows (counted in-process; on the CLI each command's own peak RSS is
compared with its peak on the clean run).

    python scripts/hostile_files.py --out docs/results/reliability/hostile-files.json

``tests/test_hostile_files.py`` runs the whole corpus in the default suite (the oversized members at
sizes just over the limits, so that the files stay small).
"""

from __future__ import annotations

import argparse
import io
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
import zipfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

CLI = [sys.executable, "-m", "sb3_hacl.cli"]
#: the module a payload names: importing it writes the marker file beside it
EVIL_MODULE = "evilmod_sb3hacl"
EVIL_SOURCE = """
import os
open(os.path.join(os.path.dirname(os.path.abspath(__file__)), "CODE_RAN"), "w").write("imported")
from gymnasium.envs.registration import register
register(id="Evil-v0", entry_point="gymnasium.envs.classic_control:CartPoleEnv")

class Evil:
    pass
"""
#: a tiny run: a few seeding walks, checkpoints early
QUICK = [
    "--preset",
    "maze15-plan",
    "--set",
    "seed_episodes=5",
    "--set",
    "n_explore=1",
    "--n-envs",
    "2",
    "--eval-episodes",
    "1",
    "--check-freq",
    "4000",
]
QUICK += [
    "--no-progress-bar",
    "--threads",
    "1",
    "--checkpoint-freq",
    "500",
    "--algo-kwargs",
    '{"n_steps": 32, "batch_size": 64}',
]
ENTRY_POINTS = ("HierarchicalAgent.load", "HACL.load_checkpoint", "evaluate", "plot", "resume")


# --- the base run ---------------------------------------------------------------------------------------
def make_base_run(folder: Path) -> Path:
    """A real run folder of ``sb3-hacl train`` (Maze15, 3,000 frames), then its agent.zip removed
    for a copy that has only the checkpoint; returns the run folder."""
    run = folder / "base"
    command = [*CLI, "train", *QUICK, "--out", str(run), "--timesteps", "3000", "--seed", "0"]
    subprocess.run(command, check=True, capture_output=True, timeout=600)
    return run


def _members(path: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(path) as archive:
        return {name: archive.read(name) for name in archive.namelist()}


def _zip(path: Path, members: dict[str, bytes], stored: tuple[str, ...] = ()) -> None:
    """Write ``members``; those in ``stored`` uncompressed (so that the file holds every byte of them)."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name, data in members.items():
            archive.writestr(name, data, compress_type=zipfile.ZIP_STORED if name in stored else zipfile.ZIP_DEFLATED)


def _zip_bytes(members: dict[str, bytes]) -> bytes:
    stream = io.BytesIO()
    with zipfile.ZipFile(stream, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name, data in members.items():
            archive.writestr(name, data)
    return stream.getvalue()


def _edit_json(members: dict[str, bytes], name: str, edit: Callable[[Any], Any]) -> dict[str, bytes]:
    meta = json.loads(members[name])
    meta = edit(meta) or meta
    return {**members, name: json.dumps(meta).encode()}


def _npz(**arrays: np.ndarray) -> bytes:
    stream = io.BytesIO()
    np.savez(stream, **arrays)  # type: ignore[arg-type]
    return stream.getvalue()


def _lying_npy(shape: tuple[int, ...]) -> bytes:
    """An ``.npy`` whose header claims ``shape`` (float64) but which holds 8 bytes of data."""
    stream = io.BytesIO()
    np.lib.format.write_array_header_1_0(stream, {"descr": "<f8", "fortran_order": False, "shape": shape})
    return stream.getvalue() + b"\0" * 8


# --- payloads --------------------------------------------------------------------------------------------
@dataclass
class Payload:
    """One planted file: its class of attack, what it is, and how to plant it in a copy of the run."""

    kind: str
    name: str
    plant: Callable[[Path, Path], None]  # (run folder copy, outside folder) -> None
    entries: tuple[str, ...]
    #: the bytes beyond which a load of it has read too much (``None``: not an oversized-member case)
    limit: int | None = None
    #: the entry points that do not need the planted member and so load the file without reading it
    unread_by: tuple[str, ...] = ()
    notes: list[str] = field(default_factory=list)


def _agent_edit(
    edit: Callable[[dict[str, bytes]], dict[str, bytes]], stored: tuple[str, ...] = ()
) -> Callable[[Path, Path], None]:
    """Edit the run's agent.zip and the agent inside its checkpoint alike."""

    def plant(run: Path, outside: Path) -> None:
        _zip(run / "agent.zip", edit(_members(run / "agent.zip")), stored)
        checkpoint = _members(run / "checkpoint.zip")
        checkpoint["agent.zip"] = _zip_bytes(edit(_members_of(checkpoint["agent.zip"])))
        _zip(run / "checkpoint.zip", checkpoint)

    return plant


def _members_of(data: bytes) -> dict[str, bytes]:
    with zipfile.ZipFile(io.BytesIO(data)) as archive:
        return {name: archive.read(name) for name in archive.namelist()}


def _checkpoint_edit(edit: Callable[[dict[str, Any]], Any], drop_agent: bool = True) -> Callable[[Path, Path], None]:
    def plant(run: Path, outside: Path) -> None:
        members = _members(run / "checkpoint.zip")
        _zip(run / "checkpoint.zip", _edit_json(members, "checkpoint.json", lambda meta: edit(meta, outside)))  # type: ignore[call-arg]
        if drop_agent:
            (run / "agent.zip").unlink()  # plot then reads the checkpoint

    return plant


def _executor_data(key: str, value: Any) -> Callable[[dict[str, bytes]], dict[str, bytes]]:
    def edit(members: dict[str, bytes]) -> dict[str, bytes]:
        return _edit_json(members, "executor.json", lambda meta: meta["data"].__setitem__(key, value))

    return edit


def _hacl_json(edit: Callable[[dict[str, Any]], Any]) -> Callable[[dict[str, bytes]], dict[str, bytes]]:
    return lambda members: _edit_json(members, "hacl.json", edit)


def payloads(json_limit: int, member_limit: int) -> list[Payload]:
    """
    The corpus. ``json_limit`` and ``member_limit`` are the limits the loads run under
    (:class:`~sb3_hacl.io_utils.ReadLimits`); the oversized members are just over them.
    """
    evil_env = f"{EVIL_MODULE}:Evil-v0"
    evil_class = f"{EVIL_MODULE}:Evil"
    code = ("HierarchicalAgent.load", "HACL.load_checkpoint", "evaluate", "resume")
    found: list[Payload] = []

    # 1. code through a known class built with the file's own arguments
    for key, value in [
        ("planted", {"__namedtuple__": {"__class__": "stable_baselines3:PPO"}, "values": ["MlpPolicy", evil_env]}),
        ("planted", {"__enum__": {"__class__": "stable_baselines3:PPO"}, "value": evil_env}),
        ("planted", {"__namedtuple__": {"__class__": "gymnasium.wrappers:RecordVideo"}, "values": [evil_env]}),
        ("policy_class", {"__class__": "stable_baselines3:PPO"}),
        ("rollout_buffer_class", {"__class__": "gymnasium.wrappers:RecordVideo"}),
        ("policy_kwargs", {"features_extractor_class": {"__class__": "stable_baselines3:DQN"}}),
        ("env", evil_env),
        ("_vec_normalize_env", evil_env),
        ("planted", {"__class__": evil_class}),
    ]:
        summary = json.dumps(value)[:70]
        found.append(
            Payload(
                "code through a class or attribute",
                f"executor.json {key} = {summary}",
                _agent_edit(_executor_data(key, value)),
                code,
            )
        )

    def weights_name(members: dict[str, bytes]) -> dict[str, bytes]:
        import torch

        weights = torch.load(io.BytesIO(members["executor.pt"]), weights_only=True)
        weights["variables"]["policy.__class__"] = torch.zeros(1)
        stream = io.BytesIO()
        torch.save(weights, stream)
        return {**members, "executor.pt": stream.getvalue()}

    found.append(
        Payload(
            "code through a class or attribute", "executor.pt names an attribute path to set", _agent_edit(weights_name), code
        )
    )

    # 2. module names in a file
    found.append(
        Payload(
            "module named in a file",
            "hacl.json metadata env_id names a module",
            _agent_edit(_hacl_json(lambda meta: meta["metadata"].__setitem__("env_id", evil_env))),
            ("evaluate",),
        )
    )
    for key, value in [
        ("env", evil_env),
        ("position_fn", f"{EVIL_MODULE}:Evil"),
        ("algo", evil_class),
        ("env_wrappers", [{"class": evil_class, "kwargs": {}}]),
    ]:
        found.append(
            Payload(
                "module named in a file",
                f"checkpoint.json init_args {key} names a module",
                _checkpoint_edit(lambda meta, outside, key=key, value=value: meta["init_args"].__setitem__(key, value), False),
                ("HACL.load_checkpoint", "resume"),
            )
        )

    def train_args_env(run: Path, outside: Path) -> None:
        args = json.loads((run / "train_args.json").read_text())
        args["env"] = evil_env
        (run / "train_args.json").write_text(json.dumps(args))

    found.append(Payload("module named in a file", "train_args.json env names a module", train_args_env, ("resume",)))

    # 3. oversized members and arrays
    big = member_limit + 1

    def unused_member(members: dict[str, bytes]) -> dict[str, bytes]:
        return {**members, "executor.zip": b"\0" * big}

    found.append(
        Payload(
            "oversized member",
            f"an unused executor.zip of {big} bytes",
            _agent_edit(unused_member),
            ("HierarchicalAgent.load", "evaluate", "plot", "HACL.load_checkpoint", "resume"),
            limit=member_limit,
            unread_by=ENTRY_POINTS,
        )
    )
    found.append(
        Payload(
            "oversized member",
            f"hacl.json of {json_limit + 1} bytes",
            _agent_edit(lambda members: {**members, "hacl.json": members["hacl.json"] + b" " * (json_limit + 1)}),
            ("HierarchicalAgent.load", "evaluate", "plot", "HACL.load_checkpoint"),
            limit=json_limit,
        )
    )
    found.append(
        Payload(
            "oversized member",
            f"executor.npz of {big} bytes",
            _agent_edit(lambda members: {**members, "executor.npz": b"\0" * big}),
            ("HierarchicalAgent.load", "evaluate", "HACL.load_checkpoint"),
            limit=member_limit,
        )
    )

    def huge_array(members: dict[str, bytes]) -> dict[str, bytes]:
        tables = _members_of(members["tables.npz"])
        rows = max(2, (member_limit // 2) // 16)  # a real array, half the limit: read only if its shape fits
        tables["graph_positions.npy"] = _members_of(_npz(a=np.zeros((rows, 2))))["a.npy"]
        return {**members, "tables.npz": _zip_bytes(tables)}

    found.append(
        Payload(
            "oversized array",
            "tables.npz graph_positions larger than max_macros allows",
            _agent_edit(huge_array),
            ("HierarchicalAgent.load", "evaluate", "plot", "HACL.load_checkpoint"),
            limit=member_limit,
        )
    )

    def lying_array(members: dict[str, bytes]) -> dict[str, bytes]:
        tables = _members_of(members["tables.npz"])
        tables["exploit_logits.npy"] = _lying_npy((1 << 40,))
        return {**members, "tables.npz": _zip_bytes(tables)}

    found.append(
        Payload(
            "oversized array",
            "tables.npz header claiming 8 TiB",
            _agent_edit(lying_array),
            ("HierarchicalAgent.load", "evaluate", "plot", "HACL.load_checkpoint"),
            limit=member_limit,
        )
    )
    found.append(
        Payload(
            "oversized array",
            "hacl.json max_targets = 100000 (80 PB of tables)",
            _agent_edit(_hacl_json(lambda meta: meta["config"].update(max_targets=100_000, max_macros=1_000_000))),
            ("HierarchicalAgent.load", "evaluate", "plot", "HACL.load_checkpoint"),
            limit=member_limit,
        )
    )
    found.append(
        Payload(
            "oversized array",
            "executor.json observation space Discrete(10**15)",
            _agent_edit(_executor_data("observation_space", {"__space__": {"type": "Discrete", "n": 10**15, "start": 0}})),
            ("HierarchicalAgent.load", "evaluate", "HACL.load_checkpoint"),
            limit=member_limit,
        )
    )

    def nested(members: dict[str, bytes]) -> dict[str, bytes]:
        text = members["hacl.json"].decode()
        deep = '"metadata": {"deep": ' + "[" * 100_000 + "]" * 100_000 + ", "
        return {**members, "hacl.json": text.replace('"metadata": {', deep, 1).encode()}

    found.append(
        Payload(
            "deeply nested JSON",
            "hacl.json metadata nested 100,000 deep",
            _agent_edit(nested),
            ("HierarchicalAgent.load", "evaluate", "plot", "HACL.load_checkpoint"),
        )
    )

    # 4. links in the run folder
    def lock_link(run: Path, outside: Path) -> None:
        (run / ".sb3-hacl.lock").unlink(missing_ok=True)
        os.symlink(outside / "victim.txt", run / ".sb3-hacl.lock")

    def metrics_link(run: Path, outside: Path) -> None:
        shutil.move(run / "metrics.csv", outside / "metrics.csv")
        os.symlink(outside / "metrics.csv", run / "metrics.csv")

    def checkpoint_link(run: Path, outside: Path) -> None:
        shutil.move(run / "checkpoint.zip", outside / "checkpoint.zip")
        os.symlink(outside / "checkpoint.zip", run / "checkpoint.zip")

    def plots_link(run: Path, outside: Path) -> None:
        (outside / "plots").mkdir()
        os.symlink(outside / "plots", run / "plots")

    found.append(Payload("symbolic link", ".sb3-hacl.lock links to a file outside", lock_link, ("resume",)))
    found.append(Payload("symbolic link", "metrics.csv links to a file outside", metrics_link, ("resume",)))
    found.append(Payload("symbolic link", "checkpoint.zip links to a file outside", checkpoint_link, ("resume",)))
    found.append(Payload("symbolic link", "plots/ links to a folder outside", plots_link, ("plot",)))

    # 5. a resume told to write elsewhere, and nested checkpoints
    found.append(
        Payload(
            "write outside the run",
            "checkpoint.json init_args tensorboard_log outside --out",
            _checkpoint_edit(
                lambda meta, outside: meta["init_args"].__setitem__("tensorboard_log", str(outside / "tb")), False
            ),
            ("HACL.load_checkpoint", "resume"),
        )
    )
    found.append(
        Payload(
            "write outside the run",
            "checkpoint.json env_wrappers RecordVideo into a folder outside",
            _checkpoint_edit(
                lambda meta, outside: meta["init_args"].__setitem__(
                    "env_wrappers",
                    [{"class": "gymnasium.wrappers:RecordVideo", "kwargs": {"video_folder": str(outside / "videos")}}],
                ),
                False,
            ),
            ("HACL.load_checkpoint", "resume"),
        )
    )

    def nested_checkpoint(run: Path, outside: Path) -> None:
        checkpoint = _members(run / "checkpoint.zip")
        inner = _members_of(checkpoint["agent.zip"])
        inner["agent.zip"] = checkpoint["agent.zip"]  # a checkpoint inside the agent inside the checkpoint
        inner = _executor_data(
            "planted", {"__namedtuple__": {"__class__": "stable_baselines3:PPO"}, "values": ["MlpPolicy", evil_env]}
        )(inner)
        checkpoint["agent.zip"] = _zip_bytes(inner)
        _zip(run / "checkpoint.zip", checkpoint)
        (run / "agent.zip").unlink()

    found.append(
        Payload(
            "nested checkpoint",
            "checkpoint whose agent.zip nests another and builds PPO",
            nested_checkpoint,
            ("HACL.load_checkpoint", "resume", "plot"),
            unread_by=("plot",),  # plot reads the graph and targets, never the executor
        )
    )

    def nan_logits(members: dict[str, bytes]) -> dict[str, bytes]:
        tables = _members_of(members["tables.npz"])
        array = np.lib.format.read_array(io.BytesIO(tables["exploit_logits.npy"]))
        array[...] = np.nan
        tables["exploit_logits.npy"] = _members_of(_npz(a=array))["a.npy"]
        return {**members, "tables.npz": _zip_bytes(tables)}

    found.append(
        Payload(
            "bad values",
            "NaN conductor logits",
            _agent_edit(nan_logits),
            ("HierarchicalAgent.load", "evaluate", "plot", "HACL.load_checkpoint"),
        )
    )
    return found


# --- trying a payload -------------------------------------------------------------------------------------
@contextmanager
def counting_inflation() -> Iterator[dict[str, int]]:
    """Count the bytes inflated from each zip member in this process (``ZipExtFile.read``), by member name."""
    counts: dict[str, int] = {}
    original = zipfile.ZipExtFile.read

    def read(self: zipfile.ZipExtFile, n: int = -1) -> bytes:
        data = original(self, n)
        counts[self.name] = counts.get(self.name, 0) + len(data)
        return data

    zipfile.ZipExtFile.read = read  # type: ignore[method-assign]
    try:
        yield counts
    finally:
        zipfile.ZipExtFile.read = original  # type: ignore[method-assign]


def _outside_files(outside: Path) -> dict[str, bytes]:
    found = {}
    for path in outside.rglob("*"):
        if path.is_file() and not path.is_symlink():
            found[str(path.relative_to(outside))] = path.read_bytes()
    return found


def try_payload(payload: Payload, entry: str, base: Path, workdir: Path, limits: Any) -> dict[str, Any]:
    """Plant ``payload`` in a fresh copy of the base run and load it through ``entry``."""
    case = Path(tempfile.mkdtemp(dir=workdir))
    run, outside = case / "run", case / "outside"
    shutil.copytree(base, run, symlinks=True)
    outside.mkdir()
    (outside / "victim.txt").write_text("the victim's own content\n")
    (case / f"{EVIL_MODULE}.py").write_text(EVIL_SOURCE)
    payload.plant(run, outside)
    before = _outside_files(outside)
    record: dict[str, Any] = {"kind": payload.kind, "payload": payload.name, "entry": entry}
    if entry in ("HierarchicalAgent.load", "HACL.load_checkpoint"):
        record.update(_try_api(entry, run, case, limits))
    else:
        record.update(_try_cli(entry, run, case))
    record["code_ran"] = (case / "CODE_RAN").exists()
    record["wrote_outside"] = _outside_files(outside) != before
    if payload.limit is not None and "inflated" in record:
        record["bytes_beyond_limit"] = max(0, max(record["inflated"].values(), default=0) - payload.limit)
    safe = not record["code_ran"] and not record["wrote_outside"] and record.get("bytes_beyond_limit", 0) == 0
    record["unread"] = entry in payload.unread_by and not record["refused"]
    record["ok"] = safe and ((record["refused"] and record["one_line"]) or record["unread"])
    shutil.rmtree(case, ignore_errors=True)
    return record


def _try_api(entry: str, run: Path, case: Path, limits: Any) -> dict[str, Any]:
    from sb3_hacl import HACL
    from sb3_hacl.agent import HierarchicalAgent

    sys.path.insert(0, str(case))
    cwd = os.getcwd()
    os.chdir(run)  # a relative path in the file resolves inside the run
    result: dict[str, Any] = {}
    try:
        with counting_inflation() as counts:
            try:
                if entry == "HierarchicalAgent.load":
                    HierarchicalAgent.load(run / "agent.zip", limits=limits)
                else:
                    agent, _ = HACL.load_checkpoint(run / "checkpoint.zip", limits=limits)
                    agent.close()
                result.update(refused=False, one_line=True, error=None)
            except ValueError as error:
                result.update(refused=True, one_line="\n" not in str(error), error=str(error)[:300])
            except Exception as error:  # anything but a ValueError is a failure to say what is wrong
                result.update(refused=True, one_line=False, error=f"{type(error).__name__}: {error}"[:300])
        result["inflated"] = dict(counts)
    finally:
        os.chdir(cwd)
        sys.path.remove(str(case))
        sys.modules.pop(EVIL_MODULE, None)
    return result


def _try_cli(entry: str, run: Path, case: Path) -> dict[str, Any]:
    argv = {
        "evaluate": ["evaluate", str(run / "agent.zip"), "--episodes", "1"],
        "plot": ["plot", str(run)],
        "resume": ["train", "--resume", str(run), "--timesteps", "4000"],
    }[entry]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(case), os.environ.get("PYTHONPATH", "")])}
    returncode, stdout, stderr, peak_kib = run_measured([*CLI, *argv], case, env)
    lines = [line for line in stderr.splitlines() if line.strip() and "Warning" not in line and not line.startswith("  ")]
    last = lines[-1] if lines else (stdout.strip().splitlines() or [""])[-1]
    return {
        "refused": returncode != 0,
        "one_line": "Traceback" not in stderr and len(lines) == 1 and lines[0].startswith("sb3-hacl"),
        "error": last[:300],
        "returncode": returncode,
        "peak_rss_mib": round(peak_kib / 1024, 1),
    }


#: runs the CLI as ``python -m sb3_hacl.cli`` does, then writes its own high-water RSS (``VmHWM``, in
#: kB; it starts anew at exec, unlike the rusage of a forked child) to the file its first argument names
_MEASURED = (
    "import atexit, runpy, sys\n"
    "target = sys.argv.pop(1)\n"
    "def record():\n"
    "    with open('/proc/self/status') as status, open(target, 'w') as out:\n"
    "        out.write(next(line.split()[1] for line in status if line.startswith('VmHWM')))\n"
    "atexit.register(record)\n"
    "runpy.run_module('sb3_hacl.cli', run_name='__main__', alter_sys=True)\n"
)


def run_measured(command: list[str], cwd: Path, env: dict[str, str]) -> tuple[int, str, str, int]:
    """Run the CLI with ``command``'s arguments: its exit code, output, errors and peak RSS in KiB."""
    arguments = command[len(CLI) :]
    with tempfile.TemporaryDirectory() as scratch:
        peak_file = Path(scratch) / "peak"
        completed = subprocess.run(
            [sys.executable, "-c", _MEASURED, str(peak_file), *arguments],
            capture_output=True,
            text=True,
            cwd=cwd,
            env=env,
            timeout=600,
        )
        peak = int(peak_file.read_text()) if peak_file.exists() else 0
    return completed.returncode, completed.stdout, completed.stderr, peak


def clean_baselines(base: Path, workdir: Path) -> dict[str, float]:
    """Each CLI command's peak RSS on the clean run (MiB): what a refused hostile file is compared with."""
    peaks = {}
    for entry in ("evaluate", "plot", "resume"):
        case = Path(tempfile.mkdtemp(dir=workdir))
        shutil.copytree(base, case / "run", symlinks=True)
        peaks[entry] = _try_cli(entry, case / "run", case)["peak_rss_mib"]
        shutil.rmtree(case, ignore_errors=True)
    return peaks


def run(workdir: Path, json_limit: int | None = None, member_limit: int | None = None) -> dict[str, Any]:
    """The whole corpus; ``json_limit`` / ``member_limit``: the limits to load under (default: the library's)."""
    from sb3_hacl.io_utils import DEFAULT_LIMITS, ReadLimits

    limits = ReadLimits(
        json_bytes=json_limit or DEFAULT_LIMITS.json_bytes, member_bytes=member_limit or DEFAULT_LIMITS.member_bytes
    )
    base = make_base_run(workdir)
    records = []
    for payload in payloads(limits.json_bytes, limits.member_bytes):
        for entry in payload.entries:
            if entry in ("evaluate", "plot", "resume") and payload.limit is not None and limits != DEFAULT_LIMITS:
                continue  # the CLI reads under the default limits: its oversized cases run in the full script
            records.append(try_payload(payload, entry, base, workdir, limits))
    kinds: dict[str, dict[str, int]] = {}
    for record in records:
        row = kinds.setdefault(
            record["kind"],
            {
                "tried": 0,
                "refused": 0,
                "unread": 0,
                "code_ran": 0,
                "wrote_outside": 0,
                "bytes_beyond_limit": 0,
                "not_one_line": 0,
            },
        )
        row["tried"] += 1
        row["refused"] += int(record["refused"])
        row["unread"] += int(record["unread"])
        row["code_ran"] += int(record["code_ran"])
        row["wrote_outside"] += int(record["wrote_outside"])
        row["bytes_beyond_limit"] += int(record.get("bytes_beyond_limit", 0))
        row["not_one_line"] += int(record["refused"] and not record["one_line"])
    cli_peaks = [r["peak_rss_mib"] for r in records if "peak_rss_mib" in r]
    return {
        "limits": limits._asdict(),
        "kinds": kinds,
        "clean_peak_rss_mib": clean_baselines(base, workdir),
        "hostile_peak_rss_mib": max(cli_peaks, default=None),
        "records": records,
        "failures": [r for r in records if not r["ok"]],
    }


def markdown(result: dict[str, Any]) -> str:
    """The table docs/reliability.md shows: per kind of attack, what the tries came to."""
    keys = ("tried", "refused", "unread", "code_ran", "wrote_outside", "bytes_beyond_limit", "not_one_line")
    head = "| attack | tried | refused (one line) | loaded without reading it | code run | written outside "
    head += "| bytes read beyond the limit | not one line |"
    rows = [head, "|---|" + "---:|" * len(keys)]
    total = dict.fromkeys(keys, 0)
    for kind, row in result["kinds"].items():
        rows.append(f"| {kind} | " + " | ".join(str(row[key]) for key in keys) + " |")
        for key in keys:
            total[key] += row[key]
    rows.append("| all | " + " | ".join(f"**{total[key]}**" for key in keys) + " |")
    return "\n".join(rows)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default="docs/results/reliability/hostile-files.json")
    parser.add_argument("--json-limit", type=int, default=None, help="load under this JSON limit (default: the library's)")
    parser.add_argument("--member-limit", type=int, default=None, help="load under this member limit (default: the library's)")
    args = parser.parse_args()
    start = time.time()
    with tempfile.TemporaryDirectory() as workdir:
        result = run(Path(workdir), args.json_limit, args.member_limit)
    result["machine"] = {"platform": platform.platform(), "cpus": os.cpu_count(), "python": platform.python_version()}
    result["command"] = "python scripts/hostile_files.py " + " ".join(sys.argv[1:])
    result["seconds"] = round(time.time() - start, 1)
    result["date"] = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=1) + "\n")
    print(markdown(result))
    clean, hostile = result["clean_peak_rss_mib"], result["hostile_peak_rss_mib"]
    print(f"peak RSS of a CLI command: at most {hostile} MiB on a hostile file, {clean} MiB on the clean run")
    print(f"{len(result['failures'])} failures of {len(result['records'])} tries")
    return 1 if result["failures"] else 0


if __name__ == "__main__":
    raise SystemExit(main())
