"""`sb3-hacl train`'s output folder: one run per folder, and a resume that checks what it resumes."""

import csv
import json
import os
import shutil
import subprocess
import sys
import time

import pytest

from sb3_hacl.agent import HierarchicalAgent
from sb3_hacl.cli import main
from sb3_hacl.cli.run_folder import LOCK_FILE, FolderLocked, RunFolder, cut_metrics

#: a train command that takes a few seconds: 10 seeding walks, 3 envs, tiny final evaluation
QUICK = [
    "train",
    "--set",
    "seed_episodes=10",
    "--set",
    "n_explore=1",
    "--n-envs",
    "3",
    "--eval-episodes",
    "1",
    "--no-progress-bar",
    "--checkpoint-freq",
    "3000",
]


def _train(out, *extra, timesteps=8000):
    return main([*QUICK, "--out", str(out), "--timesteps", str(timesteps), *extra])


def _steps(path):
    with open(path, newline="") as stream:
        return [float(row["time/total_timesteps"]) for row in csv.DictReader(stream)]


def test_the_folder_lock_is_exclusive_and_released_on_exit(tmp_path):
    with RunFolder(str(tmp_path)), pytest.raises(FolderLocked, match="is being written by another sb3-hacl run"):
        RunFolder(str(tmp_path)).__enter__()
    with RunFolder(str(tmp_path)):  # released
        pass


def test_two_concurrent_runs_on_one_out_cannot_both_write_it(tmp_path, capsys):
    out = tmp_path / "run"
    command = [sys.executable, "-m", "sb3_hacl.cli", *QUICK, "--out", str(out), "--timesteps", "30000"]
    first = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 120
        while not (out / "train_args.json").exists():  # the first run holds the folder
            assert first.poll() is None and time.time() < deadline, first.communicate()
            time.sleep(0.2)
        with pytest.raises(SystemExit, match="is being written by another sb3-hacl run"):
            _train(out)
        with pytest.raises(SystemExit, match="is being written by another sb3-hacl run"):
            _train(out, "--overwrite")
        _, stderr = first.communicate(timeout=300)
    finally:
        first.kill()
    assert first.returncode == 0, stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames"] >= 30000
    rows = list(csv.reader((out / "metrics.csv").open()))
    assert len({len(row) for row in rows}) == 1 and "\0" not in (out / "metrics.csv").read_text()


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "done"
    assert _train(out) == 0
    return out


def test_a_folder_holding_a_run_is_refused_without_resume_or_overwrite(finished_run, tmp_path):
    out = tmp_path / "copy"
    shutil.copytree(finished_run, out)
    before = (out / "agent.zip").read_bytes()
    with pytest.raises(SystemExit, match=r"holds another run .* pass --resume .* or --overwrite"):
        _train(out)
    assert (out / "agent.zip").read_bytes() == before
    with pytest.raises(SystemExit, match="--resume and --overwrite exclude each other"):
        main(["train", "--resume", str(out), "--overwrite"])


def test_overwrite_replaces_the_previous_run(finished_run, tmp_path):
    out = tmp_path / "copy"
    shutil.copytree(finished_run, out)
    (out / "metrics-part1.csv").write_text("stale\n")
    old_id = json.loads((out / "train_args.json").read_text())["run_id"]
    assert _train(out, "--overwrite", "--seed", "1") == 0
    args = json.loads((out / "train_args.json").read_text())
    assert args["run_id"] != old_id and args["seed"] == 1
    assert not (out / "metrics-part1.csv").exists()


def test_files_of_two_runs_are_not_resumed(finished_run, tmp_path):
    other = tmp_path / "other"
    assert _train(other, "--env", "HACL/Maze20-v0", "--timesteps", "12000") == 0
    mixed = tmp_path / "mixed"
    shutil.copytree(other, mixed)
    shutil.copy(finished_run / "checkpoint.zip", mixed / "checkpoint.zip")  # what two runs on one --out left
    with pytest.raises(SystemExit, match=r"train_args\.json belongs to run .*, checkpoint\.zip to run .*different runs"):
        main(["train", "--resume", str(mixed), "--timesteps", "20000"])


@pytest.mark.parametrize("flags", [["--env", "HACL/Maze20-v0"], ["--seed", "9"], ["--algo", "dqn", "--n-envs", "2"]])
def test_resume_refuses_the_flags_it_would_ignore(finished_run, flags):
    with pytest.raises(SystemExit, match="cannot change on resume") as error:
        main(["train", "--resume", str(finished_run), "--timesteps", "20000", *flags])
    for flag in flags[::2]:
        assert flag in str(error.value)


def test_resume_refuses_a_budget_already_spent(finished_run):
    done = json.loads((finished_run / "summary.json").read_text())["frames"]
    with pytest.raises(SystemExit, match=f"the run has done {done} frames, and --timesteps 1000 is not more"):
        main(["train", "--resume", str(finished_run), "--timesteps", "1000"])
    with pytest.raises(SystemExit, match="the run is finished"):  # its own budget, reached, and summarised
        main(["train", "--resume", str(finished_run)])


def test_a_run_killed_after_its_last_checkpoint_is_finished_by_resume(finished_run, tmp_path):
    out = tmp_path / "unfinished"
    shutil.copytree(finished_run, out)
    (out / "summary.json").unlink()  # killed during the final evaluation
    (out / "agent.zip").unlink()
    assert main(["train", "--resume", str(out), "--no-progress-bar"]) == 0
    assert (
        json.loads((out / "summary.json").read_text())["frames"]
        == json.loads((finished_run / "summary.json").read_text())["frames"]
    )
    assert HierarchicalAgent.load(out / "agent.zip").learner.ready


def test_metrics_after_a_resume_do_not_overlap(finished_run, tmp_path):
    out = tmp_path / "resumed"
    shutil.copytree(finished_run, out)
    checkpoint_steps = max(_steps(out / "metrics.csv"))
    with (out / "metrics.csv").open("a") as stream:  # rows a killed run logged after its last checkpoint
        header = (out / "metrics.csv").read_text().splitlines()[0].split(",")
        row = ["" for _ in header]
        row[header.index("time/total_timesteps")] = str(int(checkpoint_steps) + 5000)
        stream.write(",".join(row) + "\n")
    assert main(["train", "--resume", str(out), "--timesteps", "14000", "--no-progress-bar"]) == 0
    earlier, later = _steps(out / "metrics-part1.csv"), _steps(out / "metrics.csv")
    assert max(earlier) <= checkpoint_steps < min(later)


def test_cut_metrics_keeps_the_rows_up_to_the_checkpoint(tmp_path):
    (tmp_path / "metrics.csv").write_text("time/total_timesteps,x\n100,1\n200,2\n300,3\n3")  # the last row torn
    assert cut_metrics(str(tmp_path), 200) == "metrics-part1.csv"
    assert (tmp_path / "metrics-part1.csv").read_text() == "time/total_timesteps,x\n100,1\n200,2\n"
    assert not (tmp_path / "metrics.csv").exists()
    assert oct(os.stat(tmp_path / "metrics-part1.csv").st_mode & 0o777) == oct(0o666 & ~_umask())


def test_a_budget_the_seeding_uses_up_is_refused_before_anything_is_saved(tmp_path):
    out = tmp_path / "short"
    with pytest.raises(SystemExit, match="--timesteps 1000 is used up by the graph seeding alone"):
        _train(out, timesteps=1000)
    assert not (out / "agent.zip").exists() and not (out / "checkpoint.zip").exists()


@pytest.mark.parametrize("seed", ["-1", "1.5", "4294967296"])
def test_a_bad_seed_is_refused_before_the_folder_is_made(tmp_path, seed, capsys):
    with pytest.raises(SystemExit):
        main(["train", "--seed", seed, "--out", str(tmp_path / "never")])
    assert "--seed" in capsys.readouterr().err
    assert not (tmp_path / "never").exists()


def test_the_lock_file_names_its_holder(tmp_path):
    with RunFolder(str(tmp_path)):
        assert (tmp_path / LOCK_FILE).read_text() == f"pid {os.getpid()}"


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask
