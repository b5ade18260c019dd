"""PointMaze (Gymnasium-Robotics): the adapter, the registered tasks, the success check, and Box actions through HACL."""

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("gymnasium_robotics")

import sb3_hacl  # noqa: F401  (registers HACL/PointMaze*)
from sb3_hacl import HACL, HierarchicalAgent, make_eval_env
from sb3_hacl.envs import adapter_for
from sb3_hacl.envs.pointmaze import (
    maze_map_from_layout,
    pointmaze_position,
    pointmaze_success,
    shortest_path_cells,
)
from sb3_hacl.hacl import algorithm_class

CORRIDOR = [[1, 1, 1, 1, 1], [1, "r", 0, "g", 1], [1, 1, 1, 1, 1]]


def _corridor(steps=200):
    import gymnasium_robotics

    gym.register_envs(gymnasium_robotics)
    return gym.make("PointMaze_UMaze-v3", maze_map=CORRIDOR, continuing_task=False, max_episode_steps=steps)


def test_the_registered_task_is_maze15_ending_at_its_goal():
    env = gym.make("HACL/PointMaze15-v0")
    obs, _ = env.reset(seed=0)
    assert adapter_for(env).name == "pointmaze" and env.spec.max_episode_steps == 3000
    assert env.unwrapped.continuing_task is False
    assert set(obs) == {"observation", "achieved_goal", "desired_goal"}
    np.testing.assert_allclose(pointmaze_position(env), obs["achieved_goal"])
    assert shortest_path_cells(env.unwrapped.maze, obs["achieved_goal"], obs["desired_goal"]) == 73  # Maze15's
    layout = maze_map_from_layout("maze15")
    assert sum(row.count("r") for row in layout) == 1 and sum(row.count("g") for row in layout) == 1


def test_the_stock_pointmaze_is_detected_too():
    import gymnasium_robotics

    gym.register_envs(gymnasium_robotics)
    env = gym.make("PointMaze_Medium-v3", continuing_task=False)
    env.reset(seed=0)
    assert adapter_for(env).name == "pointmaze"


def test_the_success_check_measures_success_and_path_length():
    right = np.array([1.0, 0.0], dtype=np.float32)
    result = pointmaze_success(lambda obs, state: (right, None), _corridor(), episodes=3)
    assert result.optimal and result.success_rate == 1.0
    assert result.shortest_path == 2.0 and 1.0 < result.path_length < 3.0  # start and goal carry noise
    assert result.closest_cells == 0  # it reached the goal's cell
    stuck = pointmaze_success(lambda obs, state: (-right, None), _corridor(steps=50), episodes=2)
    assert not stuck.optimal and stuck.success_rate == 0.0 and stuck.path_length is None
    assert stuck.closest_cells == 2  # pushed into the wall behind the start: never a cell nearer


CONTINUOUS = ["sac", "td3", "ddpg", "tqc", "crossq", "ppo", "a2c", "trpo"]


@pytest.mark.parametrize("algo", CONTINUOUS)
def test_every_box_action_algorithm_serves_as_the_executor(algo, tmp_path):
    """The CI matrix for Box actions: trains, saves, loads, and SB3's evaluate_policy plays it."""
    try:
        algorithm_class(algo)
    except ValueError as missing:
        pytest.skip(str(missing))
    from stable_baselines3.common.evaluation import evaluate_policy

    small = {"ppo": {"n_steps": 32, "batch_size": 64}, "a2c": {"n_steps": 8}, "trpo": {"n_steps": 32, "batch_size": 64}}
    kwargs = small.get(algo, {"learning_starts": 50, "buffer_size": 1000, "batch_size": 32})
    config = {"delta": 1.0, "seed_episodes": 1, "option_steps": 30, "n_explore": 1}
    agent = HACL(lambda: _corridor(100), algo=algo, config=config, n_envs=2, seed=0, algo_kwargs=kwargs)
    agent.learn(agent.seed_graph() + 300)
    assert agent.model.num_timesteps > 0
    agent.save(tmp_path / "agent.zip")
    agent.close()
    policy = HierarchicalAgent.load(tmp_path / "agent.zip")
    assert type(policy.executor).__name__.lower() == {"ppo": "ppo"}.get(algo, algo).replace("_", "")
    mean, _ = evaluate_policy(policy, make_eval_env(_corridor(100)), n_eval_episodes=1)
    assert 0.0 <= mean <= 1.0


def test_an_algorithm_that_cannot_serve_is_refused_with_the_reason():
    pytest.importorskip("sb3_contrib")
    with pytest.raises(ValueError, match="algo ARS cannot be HACL's executor: it plays its candidate policies"):
        HACL(lambda: _corridor(100), algo="ars", config={"n_explore": 1}, n_envs=2)


def test_the_cli_trains_sac_on_pointmaze15_and_evaluate_reports_a_success_rate(tmp_path, capsys):
    from sb3_hacl.cli import main

    out = tmp_path / "pointmaze"
    command = ["train", "--env", "HACL/PointMaze15-v0", "--preset", "pointmaze", "--algo", "sac"]
    command += ["--env-kwargs", '{"max_episode_steps": 100}']
    command += ["--algo-kwargs", '{"learning_starts": 100}', "--set", "seed_episodes=1", "--set", "n_explore=1"]
    command += ["--n-envs", "2", "--timesteps", "1500", "--eval-episodes", "1", "--no-progress-bar", "--out", str(out)]
    assert main(command) == 0
    capsys.readouterr()
    assert main(["evaluate", str(out / "agent.zip"), "--episodes", "2"]) == 0
    assert "HACL/PointMaze15-v0: 2 episodes, success rate 0.00" in capsys.readouterr().out  # 1500 frames: no success yet
    assert HierarchicalAgent.load(out / "agent.zip").config.option_steps == 100  # the pointmaze preset


def test_the_bench_runs_only_continuous_methods_on_pointmaze():
    from sb3_hacl_bench.tasks import CONTINUOUS_METHODS, task_supports

    for method in CONTINUOUS_METHODS:
        assert task_supports("pointmaze15", method) is None
    assert "continuous actions" in task_supports("pointmaze15", "ppo-count")
    assert "pointmaze" in task_supports("maze15", "sac-her")


def test_the_bench_sac_her_waits_for_every_env_to_finish_an_episode():
    from sb3_hacl_bench.methods import make_baseline_run

    run = make_baseline_run("sac-her", "HACL/PointMaze15-v0", n_envs=2, seed=0, params={})
    try:
        # HER samples only finished episodes; the step limit is 3000, so 2 envs need 6000 steps
        assert run.model.learning_starts == 2 * 3000 + 2
        assert type(run.model.replay_buffer).__name__ == "HerReplayBuffer"
    finally:
        run.close()


def test_the_bench_tqc_methods_build_tqc_with_her_as_sac_her_and_as_hacl_executor(tmp_path):
    from sb3_contrib import TQC

    from sb3_hacl_bench.cells import Cell, make_run
    from sb3_hacl_bench.methods import make_baseline_run

    run = make_baseline_run("tqc-her", "HACL/PointMazeMedium-v0", n_envs=2, seed=0, params={})
    try:
        assert isinstance(run.model, TQC) and type(run.model.replay_buffer).__name__ == "HerReplayBuffer"
        assert run.model.learning_starts == 2 * 600 + 2  # every env ends an episode first, as sac-her's
    finally:
        run.close()
    env = gym.make("HACL/PointMazeMedium-v0")
    hacl = make_run(Cell("pointmaze-medium", "hacl-tqc", 0, 1000), str(tmp_path), env)
    try:
        assert isinstance(hacl.agent.model, TQC)
    finally:
        hacl.close()
        env.close()


def test_a_flat_continuous_policy_acts_with_arrays_and_its_check_records_success():
    from sb3_hacl.envs.pointmaze import SuccessResult
    from sb3_hacl_bench.methods import as_env_action, check_point, make_flat_run

    box = gym.spaces.Box(-1.0, 1.0, shape=(2,))
    assert as_env_action(np.array([[0.5, -0.5]]), box).shape == (2,)
    assert as_env_action(np.array([3]), gym.spaces.Discrete(4)) == 3
    run = make_flat_run("sac", "HACL/PointMaze15-v0", n_envs=1, seed=0)
    try:
        env = gym.make("HACL/PointMaze15-v0")
        obs, _ = env.reset(seed=0)
        action, _ = run.step_fn()(obs, None)
        assert isinstance(action, np.ndarray) and action.shape == (2,) and env.action_space.contains(action.astype(np.float32))
    finally:
        run.close()
    point = check_point(SuccessResult(False, 5, 0.4, 80.0, 73.0, 3), env)
    assert point == {"optimal": False, "success_rate": 0.4, "path_length": 80.0, "shortest_path": 73.0, "closest_cells": 3}


def test_the_stock_medium_maze_is_registered_with_a_fixed_start_and_goal():
    from sb3_hacl.envs.pointmaze import maze_map_from_layout, pointmaze_position, shortest_path_cells

    env = gym.make("HACL/PointMazeMedium-v0")
    assert env.spec.max_episode_steps == 600 and env.unwrapped.continuing_task is False
    goals = set()
    for seed in range(3):
        env.reset(seed=seed)
        unwrapped = env.unwrapped
        assert shortest_path_cells(unwrapped.maze, pointmaze_position(env), unwrapped.goal) == 10
        goals.add(tuple(int(v) for v in unwrapped.maze.cell_xy_to_rowcol(unwrapped.goal)))
    assert goals == {(6, 6)}
    medium = maze_map_from_layout("medium")
    assert medium[1][1] == "r" and medium[6][6] == "g" and len(medium) == 8


def test_the_report_tabulates_success_rates_and_paths_of_the_pointmaze_cells():
    from sb3_hacl_bench.comparison import pointmaze_rows, pointmaze_table

    def cell(seed, solved, rates):
        curve = [
            {
                "frames": 25_000 * (i + 1),
                "optimal": rate == 1.0,
                "success_rate": rate,
                "path_length": 90.0 if rate else None,
                "shortest_path": 73.0,
                "closest_cells": 0 if rate else 40,
            }
            for i, rate in enumerate(rates)
        ]
        return {"seed": seed, "frames_to_solve": solved, "curve": curve, "budget": 500_000, "wall_seconds": 10.0}

    grouped = {
        ("pointmaze15", "hacl-sac"): [cell(0, 50_000, [0.4, 1.0, 1.0]), cell(1, None, [0.0, 0.2, 0.0])],
        ("pointmaze15", "sac-her"): [cell(0, None, [0.0, 0.0])],
    }
    rows = pointmaze_rows(grouped)
    assert [(row["method"], row["solved"], row["runs"]) for row in rows] == [("hacl-sac", 1, 2), ("sac-her", 0, 1)]
    assert rows[0]["best_success"] == [1.0, 0.2] and rows[0]["success_at_end"] == [1.0, 0.0]
    assert rows[0]["path_at_end"] == [90.0, None] and rows[0]["shortest_path"] == 73.0
    table = pointmaze_table(rows)
    assert rows[0]["closest_at_end"] == [0, 40]
    assert rows[0]["held_after_first"] == [[1, 1], None]  # 5/5 at the one check after the first, and never
    assert (
        "| pointmaze15 | HACL + SAC | 1/2 |" in table
        and "| 1.0, 0.2 | 1.0, 0.0 | 1/1, - | 90, - (73) | 0, 40 | 0.5M |" in table
    )


def test_hacl_with_sac_relabels_its_subgoals_through_her_and_the_saved_agent_plays(tmp_path):
    from stable_baselines3 import HerReplayBuffer
    from stable_baselines3.common.evaluation import evaluate_policy

    from sb3_hacl.presets import get_preset

    config = get_preset("pointmaze-her").replace(seed_episodes=1)
    assert config.goal_encoding == "absolute"
    her = {"n_sampled_goal": 4, "goal_selection_strategy": "future"}
    algo_kwargs = {"replay_buffer_class": HerReplayBuffer, "replay_buffer_kwargs": her, "learning_starts": 300}
    agent = HACL("HACL/PointMazeMedium-v0", algo="sac", config=config, n_envs=2, seed=0, algo_kwargs=algo_kwargs)
    assert agent.config.observation_layout == "dict"
    assert agent.env.observation_space["observation"].shape == (8,)  # the goal env's Dict, flattened
    agent.learn(agent.seed_graph() + 1500)
    assert isinstance(agent.model.replay_buffer, HerReplayBuffer) and agent.model.replay_buffer.size() > 0
    agent.policy().save(tmp_path / "agent.zip")
    loaded = HierarchicalAgent.load(tmp_path / "agent.zip")
    env = make_eval_env(gym.make("HACL/PointMazeMedium-v0"))
    mean_return, _ = evaluate_policy(loaded, env, n_eval_episodes=1)
    assert mean_return in (0.0, 1.0)
    obs, _ = env.reset(seed=0)
    assert np.allclose(loaded.predict(obs, deterministic=True)[0], agent.policy().predict(obs, deterministic=True)[0])
    agent.close()


def test_building_a_baseline_leaves_the_executor_defaults_as_their_file_says():
    import copy

    from sb3_hacl.hacl import EXECUTOR_DEFAULTS, executor_defaults
    from sb3_hacl.presets import load_executor_defaults
    from sb3_hacl_bench.methods import make_flat_run

    before = copy.deepcopy(EXECUTOR_DEFAULTS)
    run = make_flat_run("sac", "HACL/PointMazeMedium-v0", n_envs=1, seed=0)  # SAC writes use_sde into policy_kwargs
    assert "use_sde" in run.model.policy_kwargs
    assert EXECUTOR_DEFAULTS == before == load_executor_defaults()[0]
    assert executor_defaults("sac") is not EXECUTOR_DEFAULTS["sac"] and executor_defaults("qrdqn") == {}
