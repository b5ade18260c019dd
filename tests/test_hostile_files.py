"""
The adversarial corpus of scripts/hostile_files.py: every planted payload under the API entry
points, and one payload of each kind under each CLI command (the script runs them all). A load of
a planted file runs no code, writes nothing outside its run, inflates no more than the limit, and
is refused with one line naming the file (or, where the command never needs the planted member,
loads without reading it).
"""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
import hostile_files

from sb3_hacl.agent import HierarchicalAgent
from sb3_hacl.io_utils import DEFAULT_LIMITS, ReadLimits

#: small limits, so that the oversized members stay small files (the CLI runs under the defaults)
LIMITS = ReadLimits(json_bytes=2**20, member_bytes=4 * 2**20)
PAYLOADS = hostile_files.payloads(LIMITS.json_bytes, LIMITS.member_bytes)
API = [(p, e) for p in PAYLOADS for e in p.entries if e in ("HierarchicalAgent.load", "HACL.load_checkpoint")]


def _cli_sample():
    """The first payload of each kind under each CLI command, oversized ones aside (their defaults are large)."""
    seen, sample = set(), []
    for payload in PAYLOADS:
        for entry in payload.entries:
            if entry in ("evaluate", "plot", "resume") and payload.limit is None and (payload.kind, entry) not in seen:
                seen.add((payload.kind, entry))
                sample.append((payload, entry))
    return sample


CLI = _cli_sample()


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    return hostile_files.make_base_run(tmp_path_factory.mktemp("hostile"))


def _check(record):
    assert not record["code_ran"], record
    assert not record["wrote_outside"], record
    assert record.get("bytes_beyond_limit", 0) == 0, record
    assert record["ok"], record


@pytest.mark.parametrize("payload, entry", API, ids=[f"{e}:{p.name[:60]}" for p, e in API])
def test_a_planted_file_is_safe_under_the_api(base, tmp_path, payload, entry):
    _check(hostile_files.try_payload(payload, entry, base, tmp_path, LIMITS))


@pytest.mark.parametrize("payload, entry", CLI, ids=[f"{e}:{p.name[:60]}" for p, e in CLI])
def test_a_planted_file_is_safe_under_the_cli(base, tmp_path, payload, entry):
    _check(hostile_files.try_payload(payload, entry, base, tmp_path, DEFAULT_LIMITS))


def test_the_corpus_covers_every_kind_of_attack_under_every_entry_point():
    kinds = {p.kind for p in PAYLOADS}
    assert {
        "code through a class or attribute",
        "module named in a file",
        "oversized member",
        "oversized array",
        "symbolic link",
        "write outside the run",
        "nested checkpoint",
    } <= kinds
    entries = {e for p in PAYLOADS for e in p.entries}
    assert entries == set(hostile_files.ENTRY_POINTS)


def test_an_oversized_member_loads_once_the_caller_raises_the_limit(base, tmp_path):
    payload = next(p for p in PAYLOADS if p.name.startswith("hacl.json of"))
    run, outside = tmp_path / "run", tmp_path / "outside"
    import shutil

    shutil.copytree(base, run)
    outside.mkdir()
    payload.plant(run, outside)
    with pytest.raises(ValueError, match=r"agent\.zip: member hacl\.json is \d+ bytes, over the 1048576-byte limit"):
        HierarchicalAgent.load(run / "agent.zip", limits=LIMITS)
    policy = HierarchicalAgent.load(run / "agent.zip", limits=LIMITS._replace(json_bytes=4 * 2**20))
    assert policy.graph.n_macros > 0


def test_a_resume_writes_tensorboard_logs_outside_its_folder_only_when_told_again(base, tmp_path):
    import json
    import shutil
    import subprocess

    run, outside = tmp_path / "run", tmp_path / "outside"
    shutil.copytree(base, run)
    outside.mkdir()
    payload = next(p for p in PAYLOADS if "tensorboard_log outside" in p.name)
    payload.plant(run, outside)
    resume = [*hostile_files.CLI, "train", "--resume", str(run), "--timesteps", "4000"]
    refused = subprocess.run(resume, capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert refused.returncode == 1 and "pass tensorboard_log= (--tensorboard-log) again" in refused.stderr
    assert not (outside / "tb").exists()
    told = subprocess.run(
        [*resume, "--tensorboard-log", str(outside / "tb")], capture_output=True, text=True, cwd=tmp_path, timeout=600
    )
    assert told.returncode == 0, told.stderr[-2000:]
    assert any((outside / "tb").rglob("events.out.tfevents.*"))
    assert json.loads((run / "summary.json").read_text())["frames"] >= 4000
