"""The benchmark grid on tiny budgets: resumable, crash-tolerant, on Ray (local and a started cluster) and without it."""

import json
import os
import signal
import socket
import subprocess
import sys
import time

import pytest

from sb3_hacl.bench import Cell, make_cells, pending_cells, run_grid
from sb3_hacl.bench import grid as grid_module
from sb3_hacl.cli import main

TINY = {"hacl_budget": 9000, "flat_budget": 4000, "check_freq": 3000}


def tiny_cells(methods=("hacl", "hacl-nocl", "ppo"), tasks=("chain",), seeds=(0,)):
    return make_cells(tasks, methods, seeds, TINY["hacl_budget"], TINY["flat_budget"], check_freq=TINY["check_freq"])


def test_grid_runs_in_process_resumes_and_reruns_missing_or_broken_cells(tmp_path):
    cells = tiny_cells()
    results = run_grid(cells, str(tmp_path), use_ray=False)
    assert sorted(r["method"] for r in results) == ["hacl", "hacl-nocl", "ppo"]  # NoCL after HACL*, in one call
    for result in results:
        assert result["frames"] >= result["budget"] or result["frames_to_solve"] is not None
        assert result["curve"] and all({"frames", "optimal"} <= set(point) for point in result["curve"])
        assert result["versions"]["stable_baselines3"]
    nocl = json.loads((tmp_path / "chain" / "hacl-nocl" / "seed0.json").read_text())
    hacl = json.loads((tmp_path / "chain" / "hacl" / "seed0.json").read_text())
    assert nocl["config"]["fixed_targets"] == hacl["final"]["targets"]  # HACL*'s targets, fixed
    assert pending_cells(cells, str(tmp_path)) == [] and run_grid(cells, str(tmp_path), use_ray=False) == []
    (tmp_path / "chain" / "ppo" / "seed0.json").unlink()  # a crashed cell leaves no result
    (tmp_path / "chain" / "hacl-nocl" / "seed0.json").write_text("{ truncated")
    rerun = run_grid(cells, str(tmp_path), use_ray=False)
    assert sorted(r["method"] for r in rerun) == ["hacl-nocl", "ppo"]


def test_a_crashing_cell_does_not_stop_the_grid_and_reruns_next_time(tmp_path, monkeypatch):
    cells = tiny_cells(methods=("ppo",), seeds=(0,), tasks=("chain", "maze15"))
    real = grid_module.run_cell

    def flaky(cell, out):
        if cell.task == "chain":
            raise RuntimeError("simulated crash")
        return real(cell, out)

    monkeypatch.setattr(grid_module, "run_cell", flaky)
    results = run_grid(cells, str(tmp_path), use_ray=False)
    assert {"cell": "chain/ppo/seed0", "error": "RuntimeError: simulated crash"} in results
    assert [c.name for c in pending_cells(cells, str(tmp_path))] == ["chain/ppo/seed0"]
    monkeypatch.setattr(grid_module, "run_cell", real)
    assert [r["task"] for r in run_grid(cells, str(tmp_path), use_ray=False)] == ["chain"]


def test_grid_runs_as_ray_tasks_on_a_local_ray(tmp_path):
    pytest.importorskip("ray")
    cells = tiny_cells(methods=("ppo", "a2c"))
    results = run_grid(cells, str(tmp_path), use_ray=True, max_parallel=2)
    assert sorted(r["method"] for r in results) == ["a2c", "ppo"]
    assert pending_cells(cells, str(tmp_path)) == []


def _free_port():
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def test_grid_command_joins_a_cluster_started_with_ray_start(tmp_path):
    pytest.importorskip("ray")
    ray_cli = os.path.join(os.path.dirname(sys.executable), "ray")
    port = _free_port()
    # --block: the cluster lives as long as this process, so stopping it stops only this cluster
    # (`ray stop` would stop every Ray on the machine)
    head = [ray_cli, "start", "--head", "--block", "--port", str(port), "--num-cpus", "2"]
    cluster = subprocess.Popen(
        [*head, "--include-dashboard", "false", "--disable-usage-stats"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        deadline = time.time() + 120
        while not _listening(port):
            assert cluster.poll() is None and time.time() < deadline, "ray start --head did not come up"
            time.sleep(0.5)
        out = tmp_path / "bench"
        command = [sys.executable, "-m", "sb3_hacl.bench", "run", "--out", str(out), "--tasks", "chain"]
        command += ["--methods", "ppo", "--flat-seeds", "0", "1", "--flat-budget", "3000", "--check-freq", "1500"]
        result = subprocess.run([*command, "--address", f"127.0.0.1:{port}"], capture_output=True, text=True, timeout=300)
        assert result.returncode == 0, result.stderr[-3000:]
        assert "Connected to Ray cluster" in result.stderr + result.stdout
        assert sorted(os.listdir(out / "chain" / "ppo")) == ["seed0.json", "seed1.json"]
    finally:
        os.killpg(cluster.pid, signal.SIGTERM)
        cluster.wait(timeout=120)


def _listening(port):
    with socket.socket() as sock:
        return sock.connect_ex(("127.0.0.1", port)) == 0


def test_report_writes_the_table_plots_and_summary(tmp_path):
    out = tmp_path / "bench"
    run_grid(tiny_cells(methods=("hacl", "ppo")), str(out), use_ray=False)
    (out / "analysis.md").write_text("## Findings\n\nHand-written, kept beside the raw results.\n")
    markdown, img = tmp_path / "benchmarks.md", tmp_path / "img"
    assert main(["bench", "report", str(out), "--markdown", str(markdown), "--img", str(img), "--run-command", "X"]) == 0
    page = markdown.read_text()
    assert "| chain | HACL (our preset) | " in page and "| chain | PPO | " in page
    assert "7M" in page and "inf" in page  # the paper's Table 1 figures beside ours
    assert (img / "bench_chain.png").exists() and "bench_chain.png" in page
    assert "Hand-written, kept beside the raw results." in page
    summary = json.loads((out / "summary.json").read_text())
    assert {row["method"] for row in summary} == {"hacl", "ppo"}


def test_iqm_and_its_interval():
    import numpy as np

    from sb3_hacl.bench.report import interquartile_mean, iqm_interval

    values = np.array([1.0, 2.0, 3.0, 4.0, 100.0, np.inf, 5.0, 6.0])
    assert interquartile_mean(values) == pytest.approx(np.mean([3.0, 4.0, 5.0, 6.0]))
    low, high = iqm_interval(np.array([1.0, 2.0, 3.0, 4.0, 5.0]))
    assert low <= interquartile_mean(np.array([1.0, 2.0, 3.0, 4.0, 5.0])) <= high
    assert iqm_interval(np.array([np.inf, np.inf, np.inf]))[0] == np.inf


@pytest.mark.parametrize(
    "kwargs, match",
    [({"task": "maze99"}, "task"), ({"method": "sac"}, "method"), ({"budget": 0}, "budget")],
)
def test_bad_cells_are_refused_by_name(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Cell(**{"task": "chain", "method": "hacl", "seed": 0, "budget": 10, **kwargs})


def test_address_without_ray_is_refused(tmp_path):
    with pytest.raises(ValueError, match="Ray"):
        run_grid(tiny_cells(methods=("ppo",)), str(tmp_path), use_ray=False, address="127.0.0.1:1")


def test_flat_baselines_get_the_hacl_budget_unless_told(tmp_path, capsys):
    from sb3_hacl.cli import main

    base = ["bench", "run", "--dry-run", "--tasks", "chain", "--methods", "ppo", "hacl", "--seeds", "0", "--flat-seeds", "0"]
    assert main([*base, "--budget", "5000", "--out", str(tmp_path)]) == 0
    assert "chain/ppo/seed0 (budget 5,000)" in capsys.readouterr().out
    assert main([*base, "--budget", "5000", "--flat-budget", "7000", "--out", str(tmp_path)]) == 0
    printed = capsys.readouterr().out
    assert "chain/ppo/seed0 (budget 7,000)" in printed and "chain/hacl/seed0 (budget 5,000)" in printed


def test_grid_command_runs_in_process_when_ray_is_not_installed(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError, as without the bench extra
    command = ["bench", "run", "--out", str(tmp_path), "--tasks", "chain", "--methods", "ppo", "--flat-seeds", "0"]
    command += ["--flat-budget", str(TINY["flat_budget"]), "--check-freq", str(TINY["check_freq"])]
    assert main(command) == 0
    cell = json.loads((tmp_path / "chain" / "ppo" / "seed0.json").read_text())
    assert cell["frames"] >= TINY["flat_budget"] and cell["curve"]
    with pytest.raises(ValueError, match="Ray"):
        main([*command, "--address", "127.0.0.1:1"])
