"""The Montezuma CPU benchmark's runs and report (tiny budgets)."""

import json
import os

import numpy as np
import pytest

pytest.importorskip("ale_py")
pytest.importorskip("cv2")

from sb3_hacl.envs.montezuma import KEYPOINTS, MONTEZUMA_ROOMS
from sb3_hacl.presets import get_preset
from sb3_hacl_bench import montezuma as bench
from sb3_hacl_bench.montezuma.run import _room_xy


def test_runs_write_their_curves_and_the_report_reads_them(tmp_path):
    out = str(tmp_path / "runs")
    random_run = bench.run_montezuma("random", 0, 3000, out, record_every=1000)
    assert [point["frames"] for point in random_run["curve"]] == [1000, 2000, 3000, 3000]
    assert random_run["games"] > 0  # random games are short: Joe falls to his death within a few hundred steps
    ppo_run = bench.run_montezuma("ppo", 1, 768, out, n_envs=2, record_every=128, threads=1)
    assert ppo_run["frames"] == 768 and ppo_run["emulator_frames"] == 3072
    # the policy's entropy from its first update on (one per 2 x 128 steps), below uniform's ln 18
    assert ["entropy" in point for point in ppo_run["curve"]] == [False, False, True, True, True, True, True]
    assert all(0.0 < point["entropy"] <= np.log(18) + 1e-6 for point in ppo_run["curve"][2:])
    assert "entropy" not in random_run["curve"][-1]
    assert ppo_run["executor_kwargs"]["learning_rate"] == 2.5e-4
    for run in (random_run, ppo_run):
        assert set(run["first_reached"]) == set(KEYPOINTS)
        for point in run["curve"]:
            assert all(0.0 <= point[name] <= 1.0 for name in KEYPOINTS)
    stored = json.loads((tmp_path / "runs" / "ppo" / "seed1.json").read_text())
    assert stored["format"] == bench.RUN_FORMAT and stored["seed"] == 1
    assert "--method ppo --seed 1 --frames 768 --n-envs 2" in stored["command"]
    runs = bench.load_runs(out)
    assert [(run["method"], run["seed"]) for run in runs] == [("ppo", 1), ("random", 0)]
    assert bench.main(["report", out, "--img", str(tmp_path / "img")]) == 0
    assert (tmp_path / "img" / "montezuma_keypoints.png").stat().st_size > 10_000
    report = (tmp_path / "runs" / "report.md").read_text()
    assert "| PPO, seed 1 | 768 (3,072) |" in report and "random play, seed 0" in report
    # docs/benchmarks.md takes the table and any hand-written findings beside it
    from sb3_hacl_bench.report import montezuma_section

    (tmp_path / "runs" / "analysis.md").write_text("Findings.")
    section = montezuma_section(out)
    assert section[0].startswith("## Montezuma") and report.strip() in section and "Findings." in section
    assert montezuma_section(str(tmp_path / "empty")) == []


def test_hacl_run_counts_its_graph_seeding(tmp_path):
    result = bench.run_montezuma("hacl", 0, 1000, str(tmp_path), n_envs=2, record_every=1000)
    assert result["seed_frames"] > 1000 and result["frames"] == result["seed_frames"]  # seeding alone spends it
    assert result["n_macros"] > 1 and result["curve"][-1]["n_macros"] == result["n_macros"]
    last = result["curve"][-1]
    assert last["stage"] == result["stage"] and isinstance(last["tallies"], dict)  # per-target attempts, reached
    # what the study names targets by: every macro-state's (room, x, y) (no key bit by default), and the stages
    assert len(result["macro_positions"]) == result["n_macros"]
    assert all(len(place) == 3 and place[0] in MONTEZUMA_ROOMS for place in result["macro_positions"])
    assert len(result["targets"]) == result["n_targets"] and result["history"][0]["reason"] == "initial"
    assert set(result["history"][0]["added"]) <= set(result["targets"])


def test_bad_arguments_name_the_parameter(tmp_path):
    with pytest.raises(ValueError, match="method"):
        bench.run_montezuma("dqn", 0, 100, str(tmp_path))
    for name in ("frames", "n_envs", "record_every"):
        arguments = {"frames": 100, "n_envs": 2, "record_every": 10, name: 0}
        with pytest.raises(ValueError, match=name):
            bench.run_montezuma("random", 0, out=str(tmp_path), **arguments)
    with pytest.raises(SystemExit, match="no Montezuma runs"):
        bench.main(["report", str(tmp_path / "empty")])


def test_the_count_baseline_counts_hacls_cells_with_the_key(tmp_path):
    from sb3_hacl.envs import make_task_env
    from sb3_hacl.envs.montezuma import KEY_COORDINATE, montezuma_position, montezuma_position_with_key

    env = make_task_env(bench.ENV_ID)
    env.reset(seed=0)
    plain = montezuma_position_with_key(env)
    assert plain[2] == 0.0 and list(plain[:2]) == list(montezuma_position(env))
    ale = env.unwrapped.ale
    ale.setRAM(65, int(ale.getRAM()[65]) | 2)  # the key in the inventory
    assert montezuma_position_with_key(env)[2] == KEY_COORDINATE
    env.close()
    result = bench.run_montezuma("ppo-count", 0, 256, str(tmp_path), n_envs=2, record_every=128, threads=1)
    assert result["params"] == {"beta": 0.01, "cell_size": 20.0} and result["n_cells"] >= 1
    with pytest.raises(ValueError, match=r"ppo-count has no parameter\(s\) \['coef'\]"):
        bench.run_montezuma("ppo-count", 0, 256, str(tmp_path), params={"coef": 1.0})


def test_a_killed_run_continues_from_its_last_checkpoint(tmp_path):
    """A real kill (SIGKILL) after the first checkpoint, the same command again, then one valid JSON."""
    import os
    import signal
    import subprocess
    import sys
    import time

    out = str(tmp_path / "runs")
    command = [sys.executable, "-m", "sb3_hacl_bench.montezuma", "run", "--method", "ppo-rnd", "--seed", "0"]
    command += ["--frames", "1536", "--n-envs", "2", "--record-every", "256", "--threads", "1", "--out", out]
    command += ["--checkpoint-every", "512", "--param", "warmup_steps=16"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    process = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    latest = os.path.join(bench.checkpoint_dir(out, "ppo-rnd", 0), "latest.json")
    deadline = time.time() + 240
    while not os.path.exists(latest) and process.poll() is None and time.time() < deadline:
        time.sleep(0.05)
    assert process.poll() is None, "the run ended before its first checkpoint: " + process.stderr.read().decode()[-2000:]
    process.send_signal(signal.SIGKILL)
    process.wait()
    assert not os.path.exists(bench.run_path(out, "ppo-rnd", 0))
    saved = bench.load_checkpoint(out, "ppo-rnd", 0)
    assert saved is not None and 0 < saved["frames"] < 1536
    assert os.path.isfile(os.path.join(bench.checkpoint_dir(out, "ppo-rnd", 0), saved["piece"], "rnd.pt"))
    # other settings than the checkpoint's are refused by name, and the checkpoint is kept
    other = [*command[:-1], "warmup_steps=32", "--n-envs", "3"]
    refused = subprocess.run(other, env=env, capture_output=True, text=True, timeout=300)
    assert refused.returncode == 2 and "error: the checkpoint" in refused.stderr and "Traceback" not in refused.stderr
    assert "written with other settings" in refused.stderr
    assert "n_envs: 2 there, 3 here" in refused.stderr and "param warmup_steps: 16 there, 32 here" in refused.stderr
    assert bench.load_checkpoint(out, "ppo-rnd", 0) == saved
    finished = subprocess.run(command, env=env, capture_output=True, text=True, timeout=300)
    assert finished.returncode == 0, finished.stderr[-2000:]
    assert f"at {saved['frames']} agent steps" in finished.stderr  # the continue says where it starts
    with open(bench.run_path(out, "ppo-rnd", 0)) as stream:
        result = json.load(stream)
    assert result["format"] == bench.RUN_FORMAT and result["frames"] >= 1536
    # the second piece began where the checkpoint ended, and the curve kept its earlier points
    assert result["pieces"][-1]["from"] == saved["frames"] and len(result["pieces"]) >= 2
    frames = [point["frames"] for point in result["curve"]]
    assert frames == sorted(frames) and frames[: len(saved["curve"]["curve"])] == [
        p["frames"] for p in saved["curve"]["curve"]
    ]
    assert result["params"]["warmup_steps"] == 16 and "--checkpoint-every 512" in result["command"]
    assert not os.path.exists(bench.checkpoint_dir(out, "ppo-rnd", 0))  # removed once the JSON is written


def test_a_hacl_run_resumes_its_whole_run(tmp_path):
    out = str(tmp_path)
    run = bench.MontezumaRun("hacl", 0, 2, bench.method_params("hacl"))
    run.learn(1500, bench.KeyPointCurve(lambda: run.frames, 500, run.learner))
    curve = bench.KeyPointCurve(lambda: run.frames, 500)
    bench.save_checkpoint(out, "hacl", 0, run, curve, {"wall_seconds": 1.0, "pieces": []})
    n_macros, frames = run.learner.graph.n_macros, run.frames
    run.close()
    saved = bench.load_checkpoint(out, "hacl", 0)
    folder = os.path.join(bench.checkpoint_dir(out, "hacl", 0), saved["piece"])
    restored = bench.MontezumaRun.restore(folder, "hacl", 0, 2, bench.method_params("hacl"))
    assert restored.frames == frames == saved["frames"] and restored.learner.graph.n_macros == n_macros
    restored.close()


def test_the_spread_over_seeds_is_taken_on_a_common_grid():
    runs = [
        {"curve": [{"frames": 0, "key": 0.0}, {"frames": 100, "key": 1.0}]},
        {"curve": [{"frames": 0, "key": 0.0}, {"frames": 50, "key": 0.0}, {"frames": 200, "key": 0.0}]},
        {"curve": [{"frames": 0, "key": 0.5}, {"frames": 100, "key": 0.5}]},
    ]
    grid, median, low, high = bench.method_spread(runs, "key", points=3)
    assert list(grid) == [0.0, 50.0, 100.0]  # up to the shortest run's end
    assert list(low) == [0.0, 0.0, 0.0] and list(high) == [0.5, 0.5, 1.0] and list(median) == [0.0, 0.5, 0.5]
    assert bench.method_spread(runs, "door") is None


def _finished_run(method, seed, params, key_rate):
    """A finished run's JSON with the fields the report reads (two curve points)."""
    point = dict.fromkeys(KEYPOINTS, 0.0) | {"score": 0.0, "n_macros": 3}
    curve = [point | {"frames": 0}, point | {"frames": 100, "key": key_rate}]
    return {
        "format": bench.RUN_FORMAT,
        "method": method,
        "seed": seed,
        "params": params,
        "curve": curve,
        "first_reached": dict.fromkeys(KEYPOINTS),
        "frames": 100,
        "emulator_frames": 400,
        "games": 1,
        "best_score": 0.0,
        "most_rooms_in_a_game": 1,
        "agent_steps_per_second": 1.0,
        "command": f"run --method {method} --seed {seed}",
        "machine": "test",
        "date": "2026-12-19",
    }


def test_the_report_gives_a_methods_other_settings_rows_and_lines_of_their_own(tmp_path):
    """Runs with settings off a method's defaults are a variant of their own, across folders."""
    runs = {
        tmp_path / "main" / "hacl" / "seed0.json": _finished_run("hacl", 0, None, 0.1),
        tmp_path / "main" / "hacl" / "seed1.json": _finished_run("hacl", 1, {"key_macro_states": False}, 0.2),
        tmp_path / "key" / "hacl" / "seed0.json": _finished_run("hacl", 0, {"key_macro_states": True}, 0.9),
        tmp_path / "key" / "ppo-count" / "seed0.json": _finished_run("ppo-count", 0, {"beta": 0.03}, 0.5),
    }
    for path, run in runs.items():
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(run))
    loaded = bench.load_runs(str(tmp_path / "main"), str(tmp_path / "key"))
    assert [bench.variant_label(bench.run_variant(run)) for run in loaded] == [
        "HACL+PPO",  # no params recorded, and the defaults written out: one variant
        "HACL+PPO",
        "HACL+PPO, key_macro_states=true",
        "PPO + count bonus (HACL's cells), beta=0.03",
    ]
    md = tmp_path / "sweep.md"
    arguments = [str(tmp_path / "main"), str(tmp_path / "key"), "--img", str(tmp_path / "img"), "--png", "sweep.png"]
    assert bench.main(["report", *arguments, "--md", str(md)]) == 0
    table = md.read_text()
    assert (
        "| HACL+PPO, key_macro_states=true, seed 0 | 100 (400) |" in table and "](img/sweep.png)" in table
    )  # md and img side by side
    assert "| HACL+PPO, seed 1 |" in table and (tmp_path / "img" / "sweep.png").stat().st_size > 10_000
    with pytest.raises(SystemExit, match="--png"):
        bench.main(["report", *arguments[:-1], "sub/sweep.png"])


def test_hacl_can_hold_the_key_in_its_macro_states(tmp_path):
    """``key_macro_states``: 3-d positions (the key at 2 x delta), kept by a checkpoint's resume."""
    from sb3_hacl.envs import make_task_env
    from sb3_hacl.envs.montezuma import KEY_MACRO_COORDINATE, montezuma_global_position, montezuma_macro_position_with_key
    from sb3_hacl.hacl import HACL

    assert bench.method_params("hacl") == {
        "key_macro_states": False,
        "n_explore": 1,
        "decision_budget": 2500,
        "explore_bonus": 0.0,
        "explore_bonus_cell": 20.0,
    }
    env = make_task_env(bench.ENV_ID)
    env.reset(seed=0)
    ale = env.unwrapped.ale
    assert montezuma_macro_position_with_key(env)[2] == 0.0
    ale.setRAM(65, int(ale.getRAM()[65]) | 2)  # the key in the inventory
    assert montezuma_macro_position_with_key(env)[2] == KEY_MACRO_COORDINATE == 2 * get_preset("montezuma").delta
    env.close()
    place = montezuma_global_position(1, 76, 148)
    assert _room_xy(np.append(place, KEY_MACRO_COORDINATE)) == [1.0, 76.0, 148.0, 1.0]
    assert _room_xy(np.append(place, 0.0)) == [1.0, 76.0, 148.0, 0.0] and _room_xy(place) == [1.0, 76.0, 148.0]
    run = bench.MontezumaRun("hacl", 0, 2, bench.method_params("hacl", {"key_macro_states": True}))
    assert run.agent.env.get_attr("position_dim") == [3, 3]
    assert run.agent.env.observation_space["desired_goal"].shape == (3,)
    assert run.agent.init_args["position_fn"] == bench.KEYED_POSITION  # a name: what a checkpoint keeps
    run.close()
    # the same position function through a checkpoint (two seeding lives, so that there is a graph)
    config = get_preset("montezuma").replace(seed_episodes=2)
    agent = HACL(bench.ENV_ID, config=config, n_envs=2, vec_env="dummy", position_fn=bench.KEYED_POSITION)
    agent.seed_graph()
    assert agent.learner.graph.positions.shape[1] == 3
    agent.save_checkpoint(str(tmp_path / "hacl.zip"))
    agent.close()
    with pytest.raises(ValueError, match="names a module to import"):  # a file's module path needs trust
        HACL.resume(str(tmp_path / "hacl.zip"))
    resumed = bench.MontezumaRun.restore(str(tmp_path), "hacl", 0, 2, bench.method_params("hacl", {"key_macro_states": True}))
    assert resumed.agent.env.get_attr("position_dim") == [3, 3] and resumed.learner.graph.positions.shape[1] == 3
    resumed.close()


def test_hacl_takes_its_curriculum_pace_from_params_and_refuses_bad_values():
    """``n_explore`` and ``decision_budget`` replace the preset's, and a bad value is refused by name."""
    run = bench.MontezumaRun("hacl", 0, 4, bench.method_params("hacl", {"n_explore": 3, "decision_budget": None}))
    assert run.agent.config.n_explore == 3 and run.agent.config.decision_budget is None
    assert run.agent.config.replace(n_explore=1, decision_budget=2500) == get_preset("montezuma")
    run.close()
    with pytest.raises(ValueError, match="n_explore"):
        bench.MontezumaRun("hacl", 0, 4, bench.method_params("hacl", {"n_explore": 5}))
    with pytest.raises(ValueError, match="decision_budget"):
        bench.MontezumaRun("hacl", 0, 2, bench.method_params("hacl", {"decision_budget": 0}))


def test_hacl_takes_the_explorers_count_bonus_from_params():
    """``explore_bonus`` turns on the explorers' count bonus over HACL's cells, ``explore_bonus_cell`` wide."""
    from sb3_hacl.exploration import VecCountBonus

    assert bench.method_params("hacl")["explore_bonus"] == 0.0  # off by default: the preset's
    run = bench.MontezumaRun("hacl", 0, 2, bench.method_params("hacl", {"explore_bonus": 0.025}))
    assert run.agent.config.explore_bonus == 0.025 and run.agent.config.explore_bonus_cell == 20.0
    assert isinstance(run.agent.env, VecCountBonus) and run.agent.env.cell_size == 20.0
    run.close()
    with pytest.raises(ValueError, match="explore_bonus_cell"):
        bench.MontezumaRun("hacl", 0, 2, bench.method_params("hacl", {"explore_bonus_cell": 0}))  # even with it off


def test_a_checkpoint_without_a_setting_added_since_had_its_default():
    saved = {"settings": {"n_envs": 2, "record_every": 8, "params": {"n_explore": 1}}}
    settings = {"n_envs": 2, "record_every": 8, "params": {"n_explore": 1, "explore_bonus": 0.0}}
    bench.check_checkpoint_settings("ckpt", saved, settings, {"n_explore": 1, "explore_bonus": 0.0})
    with pytest.raises(bench.CheckpointSettingsError, match=r"param explore_bonus: 0.0 there, 0.1 here"):
        changed = {**settings, "params": {"n_explore": 1, "explore_bonus": 0.1}}
        bench.check_checkpoint_settings("ckpt", saved, changed, {"n_explore": 1, "explore_bonus": 0.0})
    with pytest.raises(bench.CheckpointSettingsError, match="param explore_bonus: None there"):
        bench.check_checkpoint_settings("ckpt", saved, settings)  # without the defaults it is a difference
