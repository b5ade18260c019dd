"""The long-horizon diagnosis reads a finished maze run against its layout."""

import numpy as np

from sb3_hacl.envs.maze_layout import generate_zigzag
from sb3_hacl.graph import StateGraph
from sb3_hacl_bench.horizon import diagnose, diagnosis_markdown, plot_diagnosis, task_layout


def _run(targets, tallies):
    curve = [
        {"frames": 12_000, "n_macros": 2, "n_targets": 1, "optimal": False},
        {"frames": 24_000, "n_macros": 3, "n_targets": 2, "optimal": False},
        {"frames": 36_000, "n_macros": 3, "n_targets": 2, "optimal": False},
    ]
    final = {"targets": targets, "tallies": tallies}
    return {
        "task": "tune-zigzag21",
        "method": "hacl-auto",
        "seed": 100,
        "frames": 36_000,
        "frames_to_solve": None,
        "curve": curve,
        "final": final,
        "config": {"option_steps": 40},
    }


def test_the_diagnosis_measures_coverage_reach_growth_and_each_targets_success(tmp_path):
    layout = generate_zigzag(7)  # rows 1, 3, 5 of 5 cells, joined at the ends: a 16-step corridor
    assert layout.shortest_path_length() == 16
    graph = StateGraph(1.0, max_macros=10)
    graph.update(np.array([[1.0, 1.0], [3.0, 1.0], [5.0, 2.0]]))  # (x, y): along row 1, then the joint down
    run = _run(targets=[1, 2], tallies={"1": [10, 9], "2": [10, 2]})
    found = diagnose(run, graph, layout, step_limit=100)
    assert found["free_cells"] == 17 and found["goal_distance"] == 16
    # within delta = 1 of a macro-state: (1,1), (2,1), (3,1), (4,1), (5,1), (5,2), (5,3) -> 7 cells, reaching step 6
    assert found["covered_cells"] == 7 and found["graph_reach"] == 6
    assert [(t["distance"], t["attempts"], t["reached"]) for t in found["targets"]] == [(2, 10, 9), (5, 10, 2)]
    assert found["target_reach"] == 5 and found["largest_target_gap"] == 3
    assert found["growth"]["n_macros"] == {"last_growth_frames": 24_000, "size": 3, "by_first_check": False}
    assert found["limit_over_path"] == 100 / 16
    text = diagnosis_markdown(found)
    assert "7 of 17 free cells" in text and "at 24,000 frames" in text and "5: 2/10" in text and "2: 9/10" not in text
    plot_diagnosis(run, graph, layout, str(tmp_path / "diag.png"))
    assert (tmp_path / "diag.png").read_bytes()[:4] == b"\x89PNG"


def test_a_growth_that_never_moved_says_it_had_stopped_by_the_first_check():
    layout = generate_zigzag(7)
    graph = StateGraph(1.0, max_macros=10)
    graph.update(np.array([[1.0, 1.0], [3.0, 1.0]]))
    run = _run(targets=[1], tallies={})
    run["curve"] = [dict(point, n_macros=2) for point in run["curve"]]
    found = diagnose(run, graph, layout, step_limit=100)
    assert found["growth"]["n_macros"]["by_first_check"]
    assert "by the first check (12,000 frames)" in diagnosis_markdown(found)


def test_a_tasks_layout_and_limit_come_from_the_benchmark():
    layout, limit = task_layout("tune-spiral21")
    assert layout.shortest_path_length() == 198 and limit == 1500
    layout, limit = task_layout("maze15")
    assert limit == 500 and layout.shape == (15, 15)


def test_the_long_horizon_verdict_can_fail_and_says_by_how_much(tmp_path):
    from sb3_hacl_bench.horizon_cell import long_section

    def cells(frames):
        return [{"seed": seed, "frames_to_solve": f, "budget": 2_000_000} for seed, f in enumerate(frames)]

    grouped = {
        ("long-maze30-s8000", "hacl-auto"): cells([400_000, 900_000, None]),
        ("long-maze30-s8000", "ppo-rnd"): cells([1_500_000, None, None]),
        ("long-maze30-s8001", "hacl-auto"): cells([300_000, 500_000, 700_000]),
        ("long-maze30-s8001", "ppo-rnd"): cells([None, None, None]),
        ("spiral25", "hacl-auto"): cells([800_000, None, None]),
        ("long-chain60", "hacl-auto"): cells([100_000, 200_000]),
    }
    lines, rows = long_section(grouped, str(tmp_path), "img")
    judged = rows[-1]
    maze30 = judged["mazes"]["maze30"]
    assert maze30["runs"] == 6 and abs(maze30["within"] - 5 / 6) < 1e-9 and maze30["within_met"]  # 5 of 6 within 1M
    assert maze30["best_baseline"] == "ppo-rnd" and maze30["best_median"] == float("inf") and maze30["factor_met"]
    assert judged["each"]["spiral25"] == {"solved": 1, "runs": 3, "met": False}
    text = "\n".join(lines)
    assert "spiral25: HACL solved 1 of 3 seeds (target 2): **not met**" in text
    assert "long-chain60/hacl-auto (2 seeds)" in text and "Not run yet" in text
    assert "long-maze30-s8000/ppo-count (0 seeds)" in text  # a baseline that has not run is said
    assert "no baseline has run" not in text  # maze30 has RND runs
    spiral = next(row for row in rows if row.get("task") == "spiral25")
    assert spiral["path"] == 286
    chain = next(row for row in rows if row.get("task") == "long-chain60")
    assert chain["path"] == 2 * 60 - 3  # s1 to s59, then back to s0
    assert (spiral["solved"], spiral["solved_within"]) == (1, 1)  # no frame limit of its own: an unsolved run is not within it
    assert (tmp_path / "bench_long.png").exists()
    # a baseline that solves: HACL must be 3x faster
    grouped[("long-maze30-s8001", "ppo-rnd")] = cells([600_000, 700_000, 800_000])
    _, rows = long_section(grouped, str(tmp_path), "img")
    assert rows[-1]["mazes"]["maze30"]["factor_met"] is False


def test_the_long_horizon_section_names_the_auto_cells_run_before_stall_fill(tmp_path):
    from sb3_hacl_bench.horizon_cell import long_section

    def cells(config):
        return [{"seed": s, "frames_to_solve": 300_000, "budget": 2_000_000, "config": config} for s in range(3)]

    grouped = {
        ("long-maze30-s8000", "hacl-auto"): cells({"stall_draw": 100, "stall_fill": False}),
        ("long-maze30-s8001", "hacl-auto"): cells({"stall_draw": 100, "stall_fill": True}),
        ("long-chain60", "hacl-auto"): cells({"stall_draw": 0, "stall_fill": False}),  # a line takes neither
    }
    text = "\n".join(long_section(grouped, str(tmp_path), "img")[0])
    stale = next(line for line in text.splitlines() if "before it took `stall_fill`" in line)
    assert "long-maze30-s8000" in stale and "long-maze30-s8001" not in stale and "long-chain60" not in stale
