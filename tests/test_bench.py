"""The benchmark grid on tiny budgets: resumable, crash-tolerant, on Ray (local and a started cluster) and without it."""

import json
import os
import signal
import socket
import subprocess
import sys
import time

import pytest

from sb3_hacl.cli import main
from sb3_hacl_bench import Cell, make_cells, pending_cells, run_grid, write_report
from sb3_hacl_bench import grid as grid_module
from sb3_hacl_bench.tasks import task_supports

TINY = {"hacl_budget": 9000, "flat_budget": 4000, "check_freq": 3000}


def tiny_cells(methods=("hacl", "hacl-nocl", "ppo"), tasks=("chain",), seeds=(0,), rule="first-optimal"):
    """Reproduction-grid cells (their plain method folders hold the first-optimal rule)."""
    budgets = TINY["hacl_budget"], TINY["flat_budget"]
    return make_cells(tasks, methods, seeds, *budgets, check_freq=TINY["check_freq"], rule=rule)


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
    tallies = hacl["final"]["tallies"]  # per target: HC-explore's attempts, and how many reached it
    assert tallies and all(attempts >= reached >= 0 for attempts, reached in tallies.values())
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


def test_a_local_ray_runs_its_workers_at_normal_priority(monkeypatch):
    # Ray's default niceness (15) starves the cells beside any other job on the machine
    ray = pytest.importorskip("ray")
    from sb3_hacl_bench.grid import RAY_NICENESS, start_ray

    def niceness():  # local, so that Ray ships it by value (workers cannot import this file)
        return os.nice(0)

    monkeypatch.delenv(RAY_NICENESS, raising=False)
    start_ray()
    try:
        assert ray.get(ray.remote(num_cpus=1)(niceness).remote()) == 0
        assert RAY_NICENESS not in os.environ  # not left behind for later Rays
    finally:
        ray.shutdown()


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
        command = [sys.executable, "-m", "sb3_hacl_bench", "run", "--out", str(out), "--tasks", "chain"]
        command += ["--methods", "ppo", "--flat-seeds", "0", "1", "--flat-budget", "3000", "--check-freq", "1500"]
        command += ["--rule", "first-optimal"]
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
    (out / "reproduction.md").write_text("## Findings\n\nHand-written, kept beside the raw results.\n")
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

    from sb3_hacl_bench.stats import interquartile_mean, iqm_interval

    values = np.array([1.0, 2.0, 3.0, 4.0, 100.0, np.inf, 5.0, 6.0])
    assert interquartile_mean(values) == pytest.approx(np.mean([3.0, 4.0, 5.0, 6.0]))
    low, high = iqm_interval(np.array([1.0, 2.0, 3.0, 4.0, 5.0]))
    assert low <= interquartile_mean(np.array([1.0, 2.0, 3.0, 4.0, 5.0])) <= high
    assert iqm_interval(np.array([np.inf, np.inf, np.inf]))[0] == np.inf


@pytest.mark.parametrize(
    "kwargs, match",
    [({"task": "maze99"}, "task"), ({"method": "dreamer"}, "method"), ({"budget": 0}, "budget")],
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
    base += ["--rule", "first-optimal"]
    assert main([*base, "--budget", "5000", "--out", str(tmp_path)]) == 0
    assert "chain/ppo/seed0 (budget 5,000)" in capsys.readouterr().out
    assert main([*base, "--budget", "5000", "--flat-budget", "7000", "--out", str(tmp_path)]) == 0
    printed = capsys.readouterr().out
    assert "chain/ppo/seed0 (budget 7,000)" in printed and "chain/hacl/seed0 (budget 5,000)" in printed


def test_grid_command_runs_in_process_when_ray_is_not_installed(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError, as without the bench extra
    command = ["bench", "run", "--out", str(tmp_path), "--tasks", "chain", "--methods", "ppo", "--flat-seeds", "0"]
    command += ["--rule", "first-optimal"]
    command += ["--flat-budget", str(TINY["flat_budget"]), "--check-freq", str(TINY["check_freq"])]
    assert main(command) == 0
    cell = json.loads((tmp_path / "chain" / "ppo" / "seed0.json").read_text())
    assert cell["frames"] >= TINY["flat_budget"] and cell["curve"]
    capsys.readouterr()
    assert main([*command, "--address", "127.0.0.1:1"]) == 1
    assert "address needs Ray" in capsys.readouterr().err
    with pytest.raises(ValueError, match="Ray"):
        main(["--debug", *command, "--address", "127.0.0.1:1"])


class _Clock:
    """What a callback reads of its model: the executor steps so far."""

    num_timesteps = 0


def _drive(flags, stays_solved=True, every=100_000, confirm_frames=200_000):
    from sb3_hacl_bench.cells import SolveChecks

    answers = iter(flags)
    checks = SolveChecks(lambda: {"optimal": next(answers)}, lambda: clock.num_timesteps, every, stays_solved, confirm_frames)
    clock = _Clock()
    checks.model = clock
    going = True
    for index in range(len(flags)):
        clock.num_timesteps = (index + 1) * every
        going = checks.on_step()
        if not going:
            break
    return checks, going


def test_a_solve_counts_only_if_it_is_still_optimal_after_the_confirmation_gap():
    # optimal at 300k; the confirmation is the first check at >= 300k + max(200k, 150k) = 500k
    checks, going = _drive([False, False, True, False, True])
    assert (checks.solved_at, checks.confirmed_at, checks.first_optimal, going) == (300_000, 500_000, 300_000, False)
    # lost by the confirmation: no solve; the next optimal check (600k) is the new candidate, due at 900k
    checks, going = _drive([False, False, True, True, False, True, True, True, True])
    assert checks.lost == [300_000] and checks.solved_at == 600_000 and checks.confirmed_at == 900_000
    # the gap is half the frames so far when that is more than 200k: 1M -> confirm at 1.5M
    checks, _ = _drive([False] * 9 + [True] * 6)
    assert checks.solved_at == 1_000_000 and checks.confirmed_at == 1_500_000
    # still waiting when the checks run out
    checks, going = _drive([False, True, True])
    assert checks.pending and checks.solved_at is None and going


def test_the_first_optimal_rule_of_the_reproduction_grid_stops_at_once():
    checks, going = _drive([False, True, False], stays_solved=False)
    assert (checks.solved_at, going) == (200_000, False)


@pytest.mark.parametrize(
    "task, method", [("maze15", "ppo-count"), ("maze15", "ppo-rnd"), ("maze15", "dqn-her"), ("chain", "rppo-count")]
)
def test_every_baseline_runs_as_a_cell_and_counts_its_frames(tmp_path, task, method):
    from sb3_hacl_bench.cells import run_cell

    cell = Cell(task, method, 0, 6000, check_freq=3000, params=(("beta", 0.2),) if "count" in method else ())
    result = run_cell(cell, str(tmp_path))
    assert result["frames"] >= 6000 and len(result["curve"]) >= 1
    assert result["rule"] == "stays-solved" and result["params"] == dict(cell.params)
    assert os.path.exists(tmp_path / task / cell.folder / "seed0.json")
    if method == "ppo-rnd":  # the warm-up's random steps are frames
        assert result["frames"] >= 6000 + 1024 * 6 - 768
    if method == "rppo-count":
        assert result["curve"][0]["check"].startswith("sampled")


def test_baseline_cells_refuse_unknown_settings_and_tasks_they_do_not_fit(tmp_path):
    from sb3_hacl_bench.cells import run_cell

    with pytest.raises(ValueError, match="maze tasks only"):
        Cell("chain", "dqn-her", 0, 10)
    with pytest.raises(ValueError, match="chain tasks only"):
        Cell("maze15", "rppo-count", 0, 10)
    with pytest.raises(ValueError, match="no paper preset"):
        Cell("maze30", "hacl-paper", 0, 10)
    with pytest.raises(ValueError, match="params"):
        Cell("chain", "hacl", 0, 10, params=(("beta", 1),))
    with pytest.raises(ValueError, match="no parameter"):
        run_cell(Cell("maze15", "ppo-count", 0, 10, params=(("gamma", 1),)), str(tmp_path))
    assert [c.name for c in make_cells(["chain", "maze15"], ["dqn-her"], [0], 10, 10)] == ["maze15/dqn-her/seed0"]


def test_the_param_flag_parses_values_and_names_the_folder(tmp_path, capsys):
    command = ["bench", "run", "--dry-run", "--tasks", "maze15", "--methods", "ppo-count", "--seeds", "3"]
    assert main([*command, "--param", "beta=0.03", "--out", str(tmp_path)]) == 0
    assert "maze15/ppo-count@beta=0.03/seed3" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main([*command, "--param", "beta", "--out", str(tmp_path)])


def test_a_committed_cell_reruns_to_its_committed_numbers(tmp_path):
    """The reproduction grid's chain/hacl/seed1, rerun by today's code under its own rule: same curve, same solve."""
    from sb3_hacl_bench.cells import run_cell

    path = os.path.join(os.path.dirname(__file__), "..", "docs/results/bench/chain/hacl/seed1.json")
    with open(path) as stream:
        committed = json.load(stream)
    cell = Cell("chain", "hacl", 1, committed["budget"], committed["check_freq"], rule="first-optimal")
    result = run_cell(cell, str(tmp_path))
    assert (result["frames_to_solve"], result["frames"]) == (committed["frames_to_solve"], committed["frames"])
    assert result["curve"] == committed["curve"]
    # the committed file predates the tallies a result now keeps; everything it has must agree
    assert {key: result["final"][key] for key in committed["final"]} == committed["final"] and "tallies" in result["final"]


def test_the_robustness_layouts_are_fixed_generated_mazes_no_preset_saw(tmp_path):
    from sb3_hacl.envs.maze_layout import SHIPPED, find_shipped_seed, generate_maze
    from sb3_hacl_bench.cells import run_cell
    from sb3_hacl_bench.tasks import ROBUSTNESS_SEEDS, TASKS

    shipped_seeds = {find_shipped_seed(name)[0] for name in SHIPPED}
    for size, seeds in ROBUSTNESS_SEEDS.items():
        assert len(seeds) == 10 and min(seeds) >= 1000 and not shipped_seeds & set(seeds)
        for seed in seeds:
            task = TASKS[f"maze{size}-g{seed}"]
            assert task.robustness and task.env_kwargs["layout"] == generate_maze(size, seed).to_ascii()
    result = run_cell(Cell("maze15-g1000", "hacl-plan", 0, 3000, check_freq=1500), str(tmp_path))
    assert result["config"]["planning"] and result["frames"] >= 3000


def test_hacl_explore_is_the_planner_with_the_explorers_count_bonus(tmp_path):
    from sb3_hacl_bench.cells import run_cell

    result = run_cell(Cell("maze15", "hacl-explore", 0, 3000, check_freq=1500), str(tmp_path))
    assert result["config"]["planning"] and result["config"]["explore_bonus"] == 0.1
    assert task_supports("chain", "hacl-explore") is not None  # the planner needs a reward that depends on where


def test_report_puts_stays_solved_cells_in_the_comparison_and_first_optimal_ones_in_the_reproduction(tmp_path):
    out = tmp_path / "bench"
    run_grid(tiny_cells(methods=("hacl",)), str(out), use_ray=False)
    compared = make_cells(["maze15", "maze15-g1000"], ["hacl-plan", "ppo-count"], [0], 6000, 6000, check_freq=3000)
    run_grid(compared, str(out), use_ray=False)
    markdown, img = tmp_path / "benchmarks.md", tmp_path / "img"
    page = write_report(str(out), str(markdown), str(img))
    comparison, reproduction = page.split("## The paper's Table 1, reproduced")
    assert "| maze15 | HACL with the graph planner | " in comparison and "| maze15 | PPO + count bonus | " in comparison
    assert "Robustness" in comparison and "| 15x15 | PPO + count bonus | " in comparison
    assert "| chain | HACL (our preset) | " in reproduction and "HACL (our preset)" not in comparison
    assert (img / "bench_profiles.png").exists()
    sections = {row["section"] for row in json.loads((out / "summary.json").read_text())}
    assert sections == {"comparison", "robustness", "scale", "reproduction"}


def test_folders_keep_the_reproduction_grid_apart_from_the_comparison():
    assert Cell("chain", "hacl", 0, 10, rule="first-optimal").folder == "hacl"  # the committed grid's place
    assert Cell("chain", "hacl", 0, 10).folder == "hacl~stays-solved"
    assert Cell("maze15", "ppo-count", 0, 10).folder == "ppo-count"
    assert (
        Cell("maze15", "ppo-count", 0, 10, rule="first-optimal", params=(("beta", 1),)).folder
        == "ppo-count@beta=1~first-optimal"
    )


def test_the_solve_checks_survive_a_checkpoint_and_read_the_old_cli_format():
    checks, _ = _drive([False, True, True])  # a solve at 200k waits for its confirmation at 400k
    from sb3_hacl.evaluation import SolveChecks

    restored = SolveChecks(lambda: None, lambda: 0, 100_000)
    restored.load_state_dict(json.loads(json.dumps(checks.state_dict())))
    assert restored.state_dict() == checks.state_dict() and restored.pending
    old = SolveChecks(lambda: None, lambda: 0, 100_000)
    old.load_state_dict({"solved_at": 84_000, "checks": [[72_000, False], [84_000, True]]})
    assert old.solved_at == 84_000 and old.checks == [(72_000, False), (84_000, True)]


def test_without_stop_on_solve_the_checks_go_on_after_the_solve():
    from sb3_hacl.evaluation import SolveChecks

    answers = iter([True, True, True, False])
    checks = SolveChecks(lambda: {"optimal": next(answers)}, lambda: clock.num_timesteps, 100_000, stop_on_solve=False)
    clock = _Clock()
    checks.model = clock
    for step in range(1, 5):
        clock.num_timesteps = step * 100_000
        assert checks.on_step()
    assert checks.solved_at == 100_000 and checks.confirmed_at == 300_000 and len(checks.curve) == 4


def test_a_running_cell_logs_each_check_and_drops_the_log_with_its_result(tmp_path, monkeypatch):
    from sb3_hacl_bench import cells as cells_module

    cell = tiny_cells(methods=("ppo",))[0]
    real_write = cells_module.atomic_write_text

    def crash(path, text):
        raise OSError("simulated crash at the end")

    monkeypatch.setattr(cells_module, "atomic_write_text", crash)
    with pytest.raises(OSError, match="simulated"):
        cells_module.run_cell(cell, str(tmp_path))
    progress = cells_module.progress_path(cell, str(tmp_path))
    with open(progress) as stream:
        lines = [json.loads(line) for line in stream]
    assert len(lines) >= 1 and all({"frames", "wall_seconds", "optimal"} <= set(line) for line in lines)
    monkeypatch.setattr(cells_module, "atomic_write_text", real_write)
    result = cells_module.run_cell(cell, str(tmp_path))
    assert not os.path.exists(progress) and [p["frames"] for p in result["curve"]] == [line["frames"] for line in lines]


def test_frame_cells_tell_no_interval_from_never_solved():
    """A cell of one run has no IQM interval ("-"); an unsolved bound is "never"."""
    from sb3_hacl_bench.stats import frames_text as _k

    assert _k(float("nan")) == "-" and _k(float("inf")) == "never" and _k(84_000.0) == "84k"


def test_the_statistics_come_from_rliable_and_agree_with_a_direct_count():
    import numpy as np
    from rliable import metrics

    from sb3_hacl_bench.comparison import run_profile
    from sb3_hacl_bench.stats import interquartile_mean, iqm_interval

    frames = np.array([60_000.0, 68_500.0, np.inf, 40_000.0, 50_000.0, 70_000.0, 80_000.0, 65_000.0])
    finite = frames[np.isfinite(frames)]
    assert interquartile_mean(finite) == pytest.approx(float(metrics.aggregate_iqm(finite)))
    assert iqm_interval(frames) == iqm_interval(frames)  # seeded: the same interval every time
    low, high = iqm_interval(finite)
    assert low <= interquartile_mean(finite) <= high
    grid = np.array([10_000.0, 50_000.0, 60_000.0, 65_000.0, 1e6])
    profile, band = run_profile(frames, grid)
    assert profile.tolist() == [(frames <= x).mean() for x in grid]  # solved at or before each count
    assert band.shape == (2, len(grid)) and np.all(band[0] <= profile + 1e-12) and np.all(profile <= band[1] + 1e-12)


def test_the_checks_fire_on_a_fixed_grid_where_sb3s_every_n_timesteps_drifts():
    """Six envs and a period of 500: the checks stay at the first step past 500, 1000, 1500..."""
    from stable_baselines3.common.callbacks import EveryNTimesteps

    from sb3_hacl.callbacks import EveryNTimestepsOnGrid

    fired: dict[str, list[int]] = {"grid": [], "sb3": []}

    class _Record(EveryNTimestepsOnGrid):
        def _on_event(self):
            fired["grid"].append(self.num_timesteps)
            return True

    class _RecordSB3(EveryNTimesteps):
        def _on_event(self):
            fired["sb3"].append(self.num_timesteps)
            return True

    clock = _Clock()
    grid, sb3 = _Record(500), _RecordSB3(500, None)
    grid.model = sb3.model = clock
    for step in range(1, 501):
        clock.num_timesteps = 6 * step
        grid.on_step()
        sb3.on_step()
    assert fired["grid"][:4] == [504, 1002, 1500, 2004] and len(fired["grid"]) == 3000 // 500
    assert fired["sb3"][:3] == [504, 1008, 1512] and len(fired["sb3"]) < len(fired["grid"])
    assert grid.next_trigger == 3500
    with pytest.raises(ValueError, match="n_steps"):
        EveryNTimestepsOnGrid(0)


def test_the_throughput_section_lists_every_run_the_file_measured(tmp_path):
    from sb3_hacl_bench.report import throughput_section

    measured = {
        "env": "HACL/Maze15-v0",
        "n_envs": 6,
        "repeats": 2,
        "command": "python scripts/throughput.py",
        "date": "d",
        "machine": "m",
        "ratio_per_repeat": {"auto": [0.8, 0.9], "maze15-plan": [0.81, 0.84]},
        "ratio_mean": {"auto": 0.85, "maze15-plan": 0.825},
        "wrapper_cost": {"wrapped_us_per_step": 19.6, "raw_us_per_step": 2.9},
    }
    path = tmp_path / "throughput.json"
    path.write_text(json.dumps(measured))
    text = "\n".join(throughput_section([str(path), str(tmp_path / "missing.json")]))
    assert "auto 0.80, 0.90 (mean 0.85)" in text and "maze15-plan 0.81, 0.84 (mean 0.82)" in text
    assert "2 alternating repeats" in text and throughput_section([str(tmp_path / "missing.json")]) == []
