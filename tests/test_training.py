import csv
import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from conftest import FAST, small_hacl, tiny_ppo
from stable_baselines3.common.evaluation import evaluate_policy

import sb3_hacl  # noqa: F401
from sb3_hacl.agent import HierarchicalAgent
from sb3_hacl.cli import main
from sb3_hacl.hacl import HACL
from sb3_hacl.presets import get_preset
from sb3_hacl.wrappers.evaluation import make_eval_env

TINY_PPO = tiny_ppo(3)
small_agent = small_hacl


@pytest.mark.parametrize("algo", ["ppo", "a2c", "dqn"])
def test_learn_runs_with_each_executor_and_counts_seeding_frames(algo, tmp_path):
    agent = small_agent(algo=algo)
    agent.learn(8000)
    assert agent.learner.seed_frames == 10 * 500
    assert agent.frames >= 8000 and agent.model.num_timesteps == agent.frames - 5000
    assert agent.learner.ready and agent.learner.graph.n_macros > 0
    assert agent.learner.conductors["explore"].updates + agent.learner.conductors["exploit"].updates > 0
    path = tmp_path / "agent.zip"
    agent.save(path)
    loaded = HierarchicalAgent.load(path)
    assert loaded.metadata["env_id"] == "HACL/Maze15-v0"
    agent.close()


def test_save_load_gives_identical_deterministic_actions(tmp_path):
    agent = small_agent()
    agent.learn(7000)
    policy = agent.policy()
    path = tmp_path / "agent.zip"
    policy.save(path)
    loaded = HierarchicalAgent.load(path)
    assert loaded.learner.graph == policy.learner.graph
    assert loaded.learner.targets.targets == policy.learner.targets.targets
    for role in ("explore", "exploit"):
        assert np.array_equal(loaded.learner.conductors[role].logits, policy.learner.conductors[role].logits)
    rollouts = []
    for candidate in (policy, loaded):
        env = make_eval_env(gym.make("HACL/Maze15-v0"))
        obs, _ = env.reset(seed=3)
        state, actions = None, []
        for _ in range(200):
            action, state = candidate.predict(obs, state, deterministic=True)
            actions.append(int(action))
            obs, _, terminated, truncated, _ = env.step(int(action))
            if terminated or truncated:
                break
        rollouts.append(actions)
    assert rollouts[0] == rollouts[1]
    agent.close()


def test_evaluate_policy_from_sb3_runs_on_the_loaded_agent(tmp_path, by_hand):
    agent = small_agent(env="HACL/StochasticChain-v0")
    agent.learn(6000)
    agent.save(tmp_path / "chain.zip")
    policy = HierarchicalAgent.load(tmp_path / "chain.zip")
    env = make_eval_env(gym.make("HACL/StochasticChain-v0"))
    env.reset(seed=3)
    returns, lengths = evaluate_policy(policy, env, n_eval_episodes=5, deterministic=True, return_episode_rewards=True)
    # SB3's loop (vectorised, auto-reset, state and episode starts) gives what stepping by hand gives
    assert (returns, lengths) == by_hand(policy, make_eval_env(gym.make("HACL/StochasticChain-v0")), 5, seed=3)
    agent.close()


def test_subproc_envs_agree_on_macro_indices_and_targets():
    agent = small_agent(vec_env="subproc", n_envs=6)
    agent.learn(6000)
    owner = agent.learner
    summaries = agent.env.env_method("hacl_summary")
    for summary in summaries:  # replicas lag by at most one sync, and a graph only ever appends
        n = summary["n_macros"]
        assert 0 < n <= owner.graph.n_macros
        assert np.array_equal(summary["positions"], owner.graph.positions[:n])
        assert summary["targets"] == owner.targets.targets[: len(summary["targets"])]
    assert [s["role"] for s in summaries] == ["explore"] + ["exploit"] * 5
    agent.callback._sync(force=True)
    for summary in agent.env.env_method("hacl_summary"):
        assert np.array_equal(summary["positions"], owner.graph.positions)
        assert summary["targets"] == owner.targets.targets
    agent.close()


def test_dummy_envs_share_the_callbacks_learner():
    agent = small_agent(n_envs=6)
    agent.learn(5500)
    learners = agent.env.get_attr("learner")
    assert all(learner is agent.learner for learner in learners)
    agent.close()


def test_callback_refuses_plain_envs():
    from stable_baselines3 import PPO

    from sb3_hacl.callbacks import HACLCallback

    model = PPO("MlpPolicy", "CartPole-v1", n_steps=32)
    with pytest.raises(ValueError, match="HACLOptionWrapper"):
        model.learn(64, callback=HACLCallback())


def test_bad_facade_arguments():
    with pytest.raises(ValueError, match="algo"):
        HACL("HACL/Maze15-v0", algo="sac")
    with pytest.raises(ValueError, match="n_explore"):
        HACL("HACL/Maze15-v0", config="maze15-plan", n_envs=1)
    with pytest.raises(ValueError, match="vec_env"):
        HACL("HACL/Maze15-v0", vec_env="ray")


def test_cli_train_and_evaluate(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(
        [
            "train",
            "--env",
            "HACL/StochasticChain-v0",
            "--timesteps",
            "6000",
            "--n-envs",
            "4",
            "--no-progress-bar",
            "--set",
            "seed_episodes=20",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    for name in ("agent.zip", "graph.png", "metrics.csv", "summary.json"):
        assert (out / name).exists()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames"] >= 6000 and summary["config"]["seed_episodes"] == 20
    header = (out / "metrics.csv").read_text().splitlines()[0]
    assert "hacl/n_macros" in header and "hacl/target_success_rate" in header
    capsys.readouterr()
    assert main(["evaluate", str(out / "agent.zip"), "--episodes", "4"]) == 0
    printed = capsys.readouterr().out
    assert "HACL/StochasticChain-v0: 4 episodes" in printed and "optimal policy" in printed


SOLVED_MAZE15 = (
    Path(__file__).resolve().parent.parent / "docs" / "results" / "hierarchy" / "HACL_Maze15-v0-ppo-seed1" / "agent.zip"
)


@pytest.mark.skipif(not SOLVED_MAZE15.exists(), reason="the committed Maze15 agent is not present")
def test_sb3_evaluate_policy_and_the_cli_agree_on_a_solved_maze15_agent(capsys):
    policy = HierarchicalAgent.load(SOLVED_MAZE15)
    env = make_eval_env(gym.make("HACL/Maze15-v0"))
    returns, lengths = evaluate_policy(policy, env, n_eval_episodes=3, deterministic=True, return_episode_rewards=True)
    assert returns == [1.0, 1.0, 1.0] and lengths == [73, 73, 73]  # the shortest path, every time
    assert main(["evaluate", str(SOLVED_MAZE15), "--episodes", "3"]) == 0
    printed = capsys.readouterr().out
    assert "success rate 1.00, return 1.000 +- 0.000, length 73.0, optimal policy: True" in printed


def test_flat_observation_layout_trains_saves_and_reloads(tmp_path, by_hand):
    config = get_preset("maze15").replace(n_explore=1, observation_layout="flat", **FAST)
    agent = HACL("HACL/Maze15-v0", config=config, n_envs=3, seed=0, algo_kwargs=TINY_PPO)
    space = agent.env.observation_space
    assert isinstance(space, gym.spaces.Box) and space.shape == (225 + 2 + 2,)  # one-hot cell, desired, achieved
    assert type(agent.model.policy).__name__ == "ActorCriticPolicy"
    agent.learn(6000)
    agent.save(tmp_path / "flat.zip")
    loaded = HierarchicalAgent.load(tmp_path / "flat.zip")
    env = make_eval_env(gym.make("HACL/Maze15-v0"))
    returns, lengths = evaluate_policy(loaded, env, n_eval_episodes=2, return_episode_rewards=True)
    assert (returns, lengths) == by_hand(agent.policy(), make_eval_env(gym.make("HACL/Maze15-v0")), 2, seed=0)
    obs, _ = env.reset(seed=0)
    assert loaded.predict(obs)[0] == agent.policy().predict(obs)[0]
    agent.close()


def test_her_replay_buffer_trains_on_the_onehot_goal_env():
    from stable_baselines3 import HerReplayBuffer

    config = get_preset("maze15").replace(goal_encoding="onehot", n_explore=1, **FAST)
    her = {"n_sampled_goal": 4, "goal_selection_strategy": "future"}
    agent = HACL(
        "HACL/Maze15-v0",
        algo="dqn",
        config=config,
        n_envs=2,
        seed=0,
        algo_kwargs={
            "replay_buffer_class": HerReplayBuffer,
            "replay_buffer_kwargs": her,
            "learning_starts": 500,
            "buffer_size": 5000,
        },
    )
    agent.learn(8000)
    assert isinstance(agent.model.replay_buffer, HerReplayBuffer)
    assert agent.model.replay_buffer.size() > 0 and agent.learner.ready
    agent.close()


@pytest.mark.parametrize("env_id", ["HACL/Maze15-v0", "HACL/StochasticChain-v0"])
def test_auto_flat_layout_trains_exactly_as_the_dict_layout(env_id):
    import torch

    trained = {}
    for layout in ("dict", "auto"):
        config = get_preset("maze15" if "Maze" in env_id else "chain").replace(n_explore=1, observation_layout=layout, **FAST)
        agent = HACL(env_id, config=config, n_envs=3, seed=0, algo_kwargs=TINY_PPO)
        agent.learn(agent.seed_graph() + 3000)
        policy_class = type(agent.model.policy).__name__
        trained[layout] = (
            policy_class,
            [p.detach().clone() for p in agent.model.policy.parameters()],
            list(agent.learner.targets.targets),
            agent.learner.graph.n_macros,
        )
        agent.close()
    assert trained["dict"][0] == "MultiInputActorCriticPolicy" and trained["auto"][0] == "ActorCriticPolicy"
    assert trained["dict"][2:] == trained["auto"][2:]
    assert all(torch.equal(a, b) for a, b in zip(trained["dict"][1], trained["auto"][1], strict=True))


def test_her_refuses_the_flat_layout_and_auto_picks_the_dict():
    from stable_baselines3 import HerReplayBuffer

    her = {"replay_buffer_class": HerReplayBuffer, "learning_starts": 100, "buffer_size": 1000}
    config = get_preset("maze15").replace(goal_encoding="onehot", n_explore=1, **FAST)
    with pytest.raises(ValueError, match="observation_layout"):
        HACL("HACL/Maze15-v0", algo="dqn", config=config.replace(observation_layout="flat"), n_envs=2, algo_kwargs=her)
    agent = HACL("HACL/Maze15-v0", algo="dqn", config=config, n_envs=2, algo_kwargs=her)
    assert agent.config.observation_layout == "dict" and isinstance(agent.env.observation_space, gym.spaces.Dict)
    agent.close()


@pytest.mark.parametrize("layout", ["auto", "dict"])
def test_solved_callback_checks_the_policy_in_either_layout(layout):
    from sb3_hacl.evaluation import SolvedCallback

    config = get_preset("chain").replace(n_explore=1, observation_layout=layout, **FAST)
    agent = HACL("HACL/StochasticChain-v0", config=config, n_envs=2, seed=0, algo_kwargs=tiny_ppo(2))
    solved = SolvedCallback(agent.callback, gym.make("HACL/StochasticChain-v0"), check_freq=400, stop_on_solve=False)
    agent.learn(agent.seed_graph() + 1200, callback=solved)
    assert len(solved.checks) == 3  # at 400, 800 and 1200 executor steps (2 envs)
    assert all(isinstance(optimal, bool) for _, optimal in solved.checks)
    agent.close()


@pytest.mark.skipif(not SOLVED_MAZE15.exists(), reason="the committed Maze15 agent is not present")
def test_evaluate_goal_reports_reaching_a_position_and_refuses_a_wrong_one(capsys):
    from sb3_hacl.evaluation import evaluate_goal

    policy = HierarchicalAgent.load(SOLVED_MAZE15)
    at_start = evaluate_goal(policy, "HACL/Maze15-v0", [1.0, 1.0], episodes=2)
    assert at_start["success_rate"] == 1.0 and at_start["mean_steps"] == 0.0  # the start: there at once
    nowhere = evaluate_goal(policy, "HACL/Maze15-v0", [0.0, 0.0], episodes=1)  # a wall cell: never reached
    assert nowhere["success_rate"] == 0.0 and nowhere["macro_distance"] > 0
    with pytest.raises(ValueError, match="goal must be a finite position of dimension 2"):
        evaluate_goal(policy, "HACL/Maze15-v0", [1.0, 1.0, 1.0], episodes=1)
    capsys.readouterr()
    assert main(["evaluate", str(SOLVED_MAZE15), "--goal", "1,1", "--episodes", "2"]) == 0
    printed = capsys.readouterr().out
    assert "goal (1.0, 1.0)" in printed and "reached in 1.00 of them, in 0.0 steps" in printed
    with pytest.raises(SystemExit):
        main(["evaluate", str(SOLVED_MAZE15), "--goal", "1,x"])


@pytest.mark.parametrize("stall_draw", [None, "0"])
def test_the_log_says_whether_the_explorers_draw_any_target_only_where_stall_draw_is_on(tmp_path, stall_draw):
    out = tmp_path / "run"
    extra = [] if stall_draw is None else ["--set", f"stall_draw={stall_draw}"]
    argv = ["train", "--env", "HACL/Maze15-v0", "--timesteps", "3000", "--n-envs", "2", "--no-progress-bar"]
    assert main([*argv, *extra, "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    rows = list(csv.DictReader((out / "metrics.csv").open()))
    assert rows
    if stall_draw is None:  # auto takes it on a maze
        assert summary["config"]["stall_draw"] == 100
        assert {row["hacl/stalled"] for row in rows} <= {"0.0", "1.0", ""}
    else:
        assert summary["config"]["stall_draw"] == 0 and "hacl/stalled" not in rows[0]
