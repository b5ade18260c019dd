"""The fault-injection checks of scripts/fault_injection.py, with fewer kills (the script runs 20)."""

import random
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
import fault_injection


@pytest.mark.parametrize("seed, long", [(0, True), (1, False)])
def test_a_run_killed_at_a_random_moment_resumes_to_a_valid_result(tmp_path, seed, long):
    record = fault_injection.kill_and_resume(tmp_path / "run", seed=seed, rng=random.Random(seed), long=long)
    assert record["ok"], record


def test_two_writers_started_together_on_one_folder(tmp_path):
    result = fault_injection.two_writers(tmp_path / "run")
    assert result["ok"], result


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    folder = tmp_path_factory.mktemp("files")
    fault_injection._saved_files(folder)
    return folder


def test_every_corrupt_variant_of_each_file_gives_one_clear_error(saved):
    result = fault_injection.bad_files(saved)
    assert result["tried"] > 80 and result["failures"] == []
    # what may be missing is what older files lack: the version stamp and entries added since
    assert all("without '" in entry for entry in result["optional"])


def test_a_full_disk_during_a_checkpoint_write_keeps_the_previous_one(saved):
    assert fault_injection.full_disk(saved) == {"tried": 2, "survived": 2}
