"""The Montezuma CPU benchmark's runs and report (tiny budgets)."""

import json

import pytest

pytest.importorskip("ale_py")
pytest.importorskip("cv2")

from sb3_hacl.bench import montezuma as bench
from sb3_hacl.envs.montezuma import KEYPOINTS


def test_runs_write_their_curves_and_the_report_reads_them(tmp_path):
    out = str(tmp_path / "runs")
    random_run = bench.run_montezuma("random", 0, 3000, out, record_every=1000)
    assert [point["frames"] for point in random_run["curve"]] == [1000, 2000, 3000, 3000]
    assert random_run["games"] > 0  # random games are short: Joe falls to his death within a few hundred steps
    ppo_run = bench.run_montezuma("ppo", 1, 256, out, n_envs=2, record_every=128, threads=1)
    assert ppo_run["frames"] == 256 and ppo_run["emulator_frames"] == 1024
    assert ppo_run["executor_kwargs"]["learning_rate"] == 2.5e-4
    for run in (random_run, ppo_run):
        assert set(run["first_reached"]) == set(KEYPOINTS)
        for point in run["curve"]:
            assert all(0.0 <= point[name] <= 1.0 for name in KEYPOINTS)
    stored = json.loads((tmp_path / "runs" / "ppo" / "seed1.json").read_text())
    assert stored["format"] == bench.RUN_FORMAT and stored["seed"] == 1
    assert "--method ppo --seed 1 --frames 256 --n-envs 2" in stored["command"]
    runs = bench.load_runs(out)
    assert [(run["method"], run["seed"]) for run in runs] == [("ppo", 1), ("random", 0)]
    assert bench.main(["report", out, "--img", str(tmp_path / "img")]) == 0
    assert (tmp_path / "img" / "montezuma_keypoints.png").stat().st_size > 10_000
    report = (tmp_path / "runs" / "report.md").read_text()
    assert "| PPO, seed 1 | 256 (1,024) |" in report and "random play, seed 0" in report
    # docs/benchmarks.md takes the table and any hand-written findings beside it
    from sb3_hacl.bench.report import montezuma_section

    (tmp_path / "runs" / "analysis.md").write_text("Findings.")
    section = montezuma_section(out)
    assert section[0].startswith("## Montezuma") and report.strip() in section and "Findings." in section
    assert montezuma_section(str(tmp_path / "empty")) == []


def test_hacl_run_counts_its_graph_seeding(tmp_path):
    result = bench.run_montezuma("hacl", 0, 1000, str(tmp_path), n_envs=2, record_every=1000)
    assert result["seed_frames"] > 1000 and result["frames"] == result["seed_frames"]  # seeding alone spends it
    assert result["n_macros"] > 1 and result["curve"][-1]["n_macros"] == result["n_macros"]


def test_bad_arguments_name_the_parameter(tmp_path):
    with pytest.raises(ValueError, match="method"):
        bench.run_montezuma("dqn", 0, 100, str(tmp_path))
    for name in ("frames", "n_envs", "record_every"):
        arguments = {"frames": 100, "n_envs": 2, "record_every": 10, name: 0}
        with pytest.raises(ValueError, match=name):
            bench.run_montezuma("random", 0, out=str(tmp_path), **arguments)
    with pytest.raises(SystemExit, match="no Montezuma runs"):
        bench.main(["report", str(tmp_path / "empty")])
