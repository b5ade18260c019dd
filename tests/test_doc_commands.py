"""
Every shell command in README.md and docs/*.md, run as a user runs it: each fenced ``bash`` block
as a script, in a fresh shell (a subprocess), in a scratch folder per document (its blocks in
order), with the installed ``sb3-hacl`` on PATH. ``SB3_HACL_SMOKE`` keeps each ``train`` to a few
hundred executor steps (:mod:`sb3_hacl.cli.smoke`). A command that cannot run here is listed in
:data:`NOT_RUN` with the reason and the test that covers it instead; a documented command that
is neither run nor listed fails the test, and so does a listed one that the docs no longer have.
"""

from __future__ import annotations

import os
import pathlib
import re
import shutil
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
DOCUMENTS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
#: command prefix -> why it is not run here (and what checks it instead)
NOT_RUN = {
    "bash scripts/demo.sh": "makes its own virtual environment and installs the package (what .ci/run does)",
    "bash scripts/test.sh": "the test suite itself (.ci/run runs it)",
    "bash scripts/docs.sh": "scripts/test.sh builds the same site with sphinx -W",
    "bash scripts/sweep_baselines.sh": "the baselines' tuning sweeps: hours",
    "bash scripts/bench_compare.sh": "the benchmark comparison: days of cells",
    "bash scripts/bench_grid.sh": "the reproduction grid: days of cells",
    "pip install": "installs packages (.ci/run installs from scratch)",
    "python -m rl_zoo3.train": "trains for the YAML's n_timesteps, which no smoke budget shortens; tests/test_zoo.py runs "
    "rl-zoo3's train() on every config",
    "sb3-hacl evaluate logs/ppo/": "needs the rl-zoo3 run above",
    "sb3-hacl bench run": "benchmark cells run to their solve or budget; tests/test_bench.py runs cells and grids",
    "sb3-hacl bench report docs/results/bench": "rewrites benchmarks.md from the committed cells (2 minutes); "
    "tests/test_bench.py checks the report",
    "python scripts/tune_cell.py": "a tuning run of 500,000 frames",
    "python scripts/go_anywhere.py": "plays three agents to every cell of the maze (minutes)",
    "python examples/warehouse/run_example.py": "tests/test_examples.py runs it with --frames 6000",
}
#: executor steps a documented ``train`` takes here
SMOKE_STEPS = 300


def documented_blocks() -> list[tuple[str, list[str]]]:
    """``(document, commands)`` per fenced bash block; a command's continuation lines are joined."""
    blocks = []
    for path in DOCUMENTS:
        for body in re.findall(r"```(?:bash|sh|shell)\n(.*?)```", path.read_text(), re.S):
            lines = [line.strip() for line in body.replace("\\\n", " ").splitlines()]
            commands = [line for line in lines if line and not line.startswith("#")]
            if commands:
                blocks.append((str(path.relative_to(ROOT)), commands))
    return blocks


def _skipped(command: str) -> bool:
    return any(command.startswith(prefix) for prefix in NOT_RUN)


def test_every_listed_command_is_still_documented():
    commands = [command for _, block in documented_blocks() for command in block]
    stale = [prefix for prefix in NOT_RUN if not any(command.startswith(prefix) for command in commands)]
    assert not stale, f"NOT_RUN lists commands the docs no longer have: {stale}"


def _scratch(folder: pathlib.Path) -> pathlib.Path:
    """A user's working copy: the example and the zoo configs, and ``.venv`` as the README makes it."""
    folder.mkdir(parents=True)
    shutil.copytree(ROOT / "examples", folder / "examples")
    shutil.copytree(ROOT / "zoo_configs", folder / "zoo_configs")
    (folder / ".venv").symlink_to(sys.prefix, target_is_directory=True)
    return folder


def _environment() -> dict[str, str]:
    bin_dir = os.path.dirname(sys.executable)
    return {
        **os.environ,
        "PATH": f"{bin_dir}{os.pathsep}{os.environ.get('PATH', '')}",
        "SB3_HACL_SMOKE": str(SMOKE_STEPS),
        "OMP_NUM_THREADS": "1",
        "MPLBACKEND": "Agg",
    }


def _documents() -> list[str]:
    return sorted({document for document, _ in documented_blocks()})


@pytest.mark.parametrize("document", _documents())
def test_every_documented_command_runs_as_written(document, tmp_path):
    """A document's blocks in order in a folder of its own (a reader starts there), a train before its evaluate."""
    folder = _scratch(tmp_path / "reader")
    run = [command for doc, commands in documented_blocks() if doc == document for command in commands]
    run = [command for command in run if not _skipped(command)]
    if not run:
        pytest.skip(f"{document}: every command is listed in NOT_RUN")
    script = "set -e\n" + "\n".join(run) + "\n"
    done = subprocess.run(["bash", "-c", script], cwd=folder, env=_environment(), capture_output=True, text=True, timeout=900)
    output = done.stdout + done.stderr
    failed = done.returncode != 0 or "Traceback" in output
    assert not failed, f"{document} (exit {done.returncode}):\n{script}{output[-2500:]}"


def test_a_smoke_run_cuts_the_evaluation_episodes_and_says_so(monkeypatch, capsys):
    import gymnasium as gym

    from sb3_hacl.cli.smoke import smoke_task

    make = lambda: gym.make("HACL/Maze15-v0")  # noqa: E731
    monkeypatch.delenv("SB3_HACL_SMOKE", raising=False)
    assert smoke_task(make) is make
    monkeypatch.setenv("SB3_HACL_SMOKE", "7")
    env = smoke_task(make)()
    assert "episodes cut at 7 steps" in capsys.readouterr().out
    env.reset(seed=0)
    steps, done = 0, False
    while not done:
        _, _, terminated, truncated, _ = env.step(0)
        steps, done = steps + 1, terminated or truncated
    assert steps == 7
