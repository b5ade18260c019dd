"""
A sample of scripts/cli_cases.py's bad inputs, run as a user runs them (a subprocess): each must
end in one ``sb3-hacl`` line and a non-zero exit, never a traceback or a silent success. The
sample covers every command and each defect that used to end otherwise; the script runs them all.
"""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
import cli_cases
import hostile_files

SAMPLE = {
    ("train", "--set huge capacity"),
    ("train", "--env-kwargs max_episode_steps -1"),
    ("train", "--out holds a run without a checkpoint"),
    ("resume", "train_args.json without env"),
    ("resume", "train_args.json set edited"),
    ("resume", "metrics.csv step column renamed"),
    ("resume", "checkpoint torch rng garbled"),
    ("evaluate", "--seed -1"),
    ("evaluate", "an array header claiming 16 TiB"),
    ("evaluate", "max_targets 100000 in the file"),
    ("delta", "--env unknown id"),
    ("upgrade", "without --trust"),
    ("plot", "a folder without a run"),
    ("bench", "run --tasks unknown"),
}
CASES = [case for case in cli_cases.cases() if (case.command, case.name) in SAMPLE]


def test_the_sample_names_only_existing_cases():
    assert len(CASES) == len(SAMPLE)
    assert len(cli_cases.cases()) >= 84


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    return hostile_files.make_base_run(tmp_path_factory.mktemp("cli"))


@pytest.mark.parametrize("case", CASES, ids=[f"{c.command}:{c.name}" for c in CASES])
def test_bad_input_ends_in_one_line(base, tmp_path, case):
    record = cli_cases.run_case(case, base, tmp_path)
    assert record["ending"] == "one line", record
