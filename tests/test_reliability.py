"""Reliability: clear errors, checkpoints that survive SIGKILL, determinism, bad files, bounded state."""

import json
import signal
import subprocess
import sys
import time
import zipfile

import gymnasium as gym
import numpy as np
import pytest
import torch
from conftest import small_hacl
from stable_baselines3.common.callbacks import BaseCallback

import sb3_hacl  # noqa: F401
from sb3_hacl import HACL
from sb3_hacl.agent import HierarchicalAgent
from sb3_hacl.checkpoint import read_checkpoint, save_checkpoint
from sb3_hacl.presets import get_preset
from sb3_hacl.wrappers import make_hacl_env

CLI = [sys.executable, "-c", "import sys; from sb3_hacl.cli import main; sys.exit(main())"]


def small_run(seed=0, **config_changes):
    return small_hacl(seed=seed, **config_changes)


class RecordActions(BaseCallback):
    def __init__(self, n_steps):
        super().__init__()
        self.n_steps, self.actions = n_steps, []

    def _on_step(self):
        if len(self.actions) < self.n_steps:
            self.actions.append(np.array(self.locals["actions"]).copy())
        return True


def learner_state(agent):
    learner = agent.learner
    return {
        "positions": learner.graph.positions.tolist(),
        "edges": learner.graph.state_dict()["edges"].tolist(),
        "history": [(r.stage, r.reason, r.targets, r.added) for r in learner.targets.history],
        "frames": agent.frames,
        "fingerprint": learner.fingerprint(),  # conductor tables too
    }


# --- determinism ------------------------------------------------------------------------------------
def test_same_seed_gives_the_same_graph_targets_and_actions():
    runs = []
    for _ in range(2):
        agent = small_run(seed=4)
        recorder = RecordActions(200)
        agent.learn(agent.seed_graph() + 6000, callback=recorder)
        runs.append((learner_state(agent), np.stack(recorder.actions)))
        agent.close()
    assert runs[0][0] == runs[1][0]
    assert np.array_equal(runs[0][1], runs[1][1]) and runs[0][1].shape == (200, 3)
    other = small_run(seed=5)
    recorder = RecordActions(200)
    other.learn(other.seed_graph() + 6000, callback=recorder)
    assert not np.array_equal(np.stack(recorder.actions), runs[0][1])  # the seed matters
    other.close()


# --- checkpoints ------------------------------------------------------------------------------------
def test_resuming_twice_from_one_checkpoint_gives_the_same_run(tmp_path):
    path = tmp_path / "checkpoint.zip"
    agent = small_run()
    agent.learn(agent.seed_graph() + 9000, checkpoint_path=str(path), checkpoint_freq=3000)
    saved = learner_state(agent)
    agent.close()
    results = []
    for _ in range(2):
        resumed = HACL.resume(str(path))
        assert learner_state(resumed) == saved  # graph, target history and frames exactly as saved
        resumed.learn(resumed.frames + 3000)
        params = [p.detach().clone() for p in resumed.model.policy.parameters()]
        results.append((learner_state(resumed), params))
        resumed.close()
    assert results[0][0] == results[1][0]
    assert all(torch.equal(a, b) for a, b in zip(results[0][1], results[1][1], strict=True))


def test_checkpoint_keeps_the_optimizer_and_the_replay_buffer(tmp_path):
    config = get_preset("maze15").replace(seed_episodes=10, n_explore=1)
    dqn = {"learning_starts": 200, "buffer_size": 5000}
    agent = HACL("HACL/Maze15-v0", algo="dqn", config=config, n_envs=2, seed=0, algo_kwargs=dqn)
    agent.learn(agent.seed_graph() + 1500)
    save_checkpoint(agent, tmp_path / "c.zip", include_replay_buffer=True)
    resumed = HACL.resume(str(tmp_path / "c.zip"))
    assert resumed.model.replay_buffer.size() == agent.model.replay_buffer.size() > 0
    assert np.array_equal(resumed.model.replay_buffer.observations, agent.model.replay_buffer.observations)
    saved_opt, loaded_opt = agent.model.policy.optimizer.state_dict(), resumed.model.policy.optimizer.state_dict()
    assert saved_opt["state"] and all(
        torch.equal(saved_opt["state"][k]["exp_avg"], loaded_opt["state"][k]["exp_avg"]) for k in saved_opt["state"]
    )
    agent.close()
    resumed.close()


def _checkpoint_frames(path):
    try:
        return read_checkpoint(path)[0]["frames"]
    except (FileNotFoundError, ValueError):
        return None


def test_each_owner_saves_and_restores_its_own_state(tmp_path):
    """The learner's statistics travel in the policy file, the callback's in the checkpoint; both come back whole."""
    agent = small_run()
    agent.learn(agent.seed_graph() + 1800)  # past the 500-step limit in each of the 3 envs
    statistics = agent.learner.state_dict()["statistics"]
    assert statistics["option_stats"]  # options ended, so there is something to lose
    agent.save(str(tmp_path / "agent.zip"))
    assert HierarchicalAgent.load(str(tmp_path / "agent.zip")).learner.state_dict()["statistics"] == statistics
    callback_state = agent.callback.state_dict()
    assert callback_state["returns"]  # real episodes ended
    callback_state["metrics"] = [{"farthest": 3.0}]  # as a task family's wrapper would report
    agent.callback.load_state_dict(callback_state)
    agent.save_checkpoint(tmp_path / "c.zip")
    resumed, extra = HACL.load_checkpoint(tmp_path / "c.zip")
    assert extra == {} and resumed.callback.state_dict() == callback_state
    assert resumed.learner.state_dict()["statistics"] == statistics
    assert resumed.learner.option_statistics() == agent.learner.option_statistics()
    agent.close()
    resumed.close()


def test_saved_class_names_resolve_only_to_known_classes_without_trust():
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    from sb3_hacl.save_util import resolve_class

    assert resolve_class("stable_baselines3.ppo.ppo:PPO", "executor class") is PPO
    with pytest.raises(ValueError, match="executor class 'os:system' is not a known class"):
        resolve_class("os:system", "executor class")
    # a prefix of a trusted package is not enough: only the classes of the known list resolve
    with pytest.raises(ValueError, match="not a known"):
        resolve_class("stable_baselines3.common.env_util:make_vec_env", "executor class")
    with pytest.raises(ValueError, match="is not a class"):
        resolve_class("os:system", "executor class", trust=True)
    assert resolve_class("stable_baselines3.common.vec_env.dummy_vec_env:DummyVecEnv", "x", trust=True) is DummyVecEnv
    with pytest.raises(ValueError, match="'stable_baselines3:NoSuchAlgo' cannot be imported"):
        resolve_class("stable_baselines3:NoSuchAlgo", "executor class", trust=True)


def test_sigkill_mid_run_then_resume_starts_from_the_last_checkpoint(tmp_path):
    out = tmp_path / "run"
    command = [*CLI, "train", "--env", "HACL/Maze15-v0", "--seed", "0", "--timesteps", "400000", "--threads", "1"]
    command += ["--set", "seed_episodes=20", "--checkpoint-freq", "3000", "--no-progress-bar", "--out", str(out)]
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    checkpoint = out / "checkpoint.zip"
    deadline = time.time() + 240
    try:
        while (_checkpoint_frames(checkpoint) or 0) < 25_000:
            assert process.poll() is None, process.stderr.read().decode()[-2000:]
            assert time.time() < deadline, "no checkpoint past 25,000 frames in time"
            time.sleep(0.2)
    finally:
        process.send_signal(signal.SIGKILL)
        process.wait()
    assert process.returncode == -signal.SIGKILL
    meta, policy, _ = read_checkpoint(checkpoint)  # the file a kill at any moment leaves is whole
    assert meta["frames"] < 400_000
    expected = (
        f"resumed from {checkpoint} at {meta['frames']} frames: {policy.learner.graph.n_macros} macro-states, "
        f"targets {policy.learner.targets.targets}, stage {policy.learner.targets.stage}, "
        f"state {policy.learner.fingerprint()}"  # graph, targets and conductor tables, exactly
    )
    target = meta["frames"] + 5000
    resumed = subprocess.run(
        [*CLI, "train", "--resume", str(out), "--timesteps", str(target), "--no-progress-bar"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert expected in resumed.stdout
    summary = json.loads((out / "summary.json").read_text())
    assert target <= summary["frames"] < target + 128 * 6  # PPO stops at the end of a rollout (6 envs x 128)
    assert (out / "metrics-part1.csv").exists() and (out / "metrics.csv").exists()
    assert HierarchicalAgent.load(out / "agent.zip").learner.ready


def test_resume_without_a_checkpoint_says_so(tmp_path):
    result = subprocess.run([*CLI, "train", "--resume", str(tmp_path)], capture_output=True, text=True)
    assert result.returncode != 0 and "checkpoint.zip" in result.stderr


# --- bad files --------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def saved_files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("files")
    agent = small_run()
    agent.learn(agent.seed_graph() + 500)
    agent.save(folder / "agent.zip")
    save_checkpoint(agent, folder / "checkpoint.zip")
    agent.close()
    return folder


def _rewrite(source, target, name, change):
    with zipfile.ZipFile(source) as archive:
        contents = {item: archive.read(item) for item in archive.namelist()}
    contents[name] = change(contents[name])
    with zipfile.ZipFile(target, "w") as archive:
        for item, data in contents.items():
            archive.writestr(item, data)


@pytest.mark.parametrize(
    "kind, meta_name, match",
    [("agent.zip", "hacl.json", "policy"), ("checkpoint.zip", "checkpoint.json", "checkpoint")],
)
def test_bad_files_give_clear_errors(saved_files, tmp_path, kind, meta_name, match):
    load = HierarchicalAgent.load if kind == "agent.zip" else read_checkpoint
    source = saved_files / kind
    data = source.read_bytes()
    truncated = tmp_path / "truncated.zip"
    truncated.write_bytes(data[: len(data) // 2])
    corrupt = tmp_path / "corrupt.zip"
    corrupt.write_bytes(data[:100] + bytes(len(data) - 200) + data[-100:])
    foreign = tmp_path / "foreign.zip"
    with zipfile.ZipFile(foreign, "w") as archive:
        archive.writestr("something.txt", "not ours")
    not_zip = tmp_path / "notes.txt"
    not_zip.write_text("hello")
    for path in (truncated, corrupt, foreign, not_zip):
        with pytest.raises(ValueError, match=f"not a readable sb3-hacl {match}"):
            load(path)
    wrong_version = tmp_path / "version.zip"
    _rewrite(source, wrong_version, meta_name, lambda raw: json.dumps({**json.loads(raw), "format_version": 99}).encode())
    with pytest.raises(ValueError, match="format version 99"):
        load(wrong_version)
    wrong_format = tmp_path / "format.zip"
    _rewrite(source, wrong_format, meta_name, lambda raw: json.dumps({**json.loads(raw), "format": "other"}).encode())
    with pytest.raises(ValueError, match="'other'"):
        load(wrong_format)
    with pytest.raises(FileNotFoundError):
        load(tmp_path / "missing.zip")


# --- clear errors -----------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: HACL("HACL/Maze15-v0", n_envs=0), "n_envs"),
        (lambda: HACL("HACL/Maze15-v0", vec_env="threads"), "vec_env"),
        (lambda: HACL("HACL/Maze15-v0", algo="sac"), "algo"),
        (lambda: HACL("HACL/Maze15-v0", config={"delta": -1.0}), "delta"),
        (lambda: HACL("HACL/Maze15-v0", config={"max_macros": 4, "max_targets": 8}), "max_targets"),
        (lambda: HACL("HACL/Maze15-v0", config="maze99"), "maze99"),
        (lambda: HACL("HACL/Maze15-v0", config={"detla": 1.0}), "detla"),
        (lambda: get_preset("maze15").replace(option_steps=0), "option_steps"),
        (lambda: get_preset("maze15").replace(alpha=1.5), "alpha"),
        (lambda: make_hacl_env(gym.make("CartPole-v1"), "maze15"), "position"),
        (lambda: make_hacl_env(gym.make("HACL/Maze15-v0"), "maze15", role="boss"), "role"),
    ],
)
def test_bad_input_fails_at_construction_naming_the_parameter(make, match):
    with pytest.raises((ValueError, TypeError), match=match):
        make()


def test_an_executor_without_the_layout_s_policy_is_refused():
    from stable_baselines3 import DQN

    class NoDictDQN(DQN):
        policy_aliases = {"MlpPolicy": DQN.policy_aliases["MlpPolicy"]}

    config = get_preset("maze15").replace(observation_layout="dict", seed_episodes=5)
    with pytest.raises(ValueError, match="MultiInputPolicy"):
        HACL("HACL/Maze15-v0", algo=NoDictDQN, config=config)


class NaNReward(gym.Wrapper):
    def step(self, action):
        obs, _, terminated, truncated, info = self.env.step(action)
        return obs, float("nan"), terminated, truncated, info


def test_non_finite_rewards_and_positions_are_rejected():
    env = make_hacl_env(NaNReward(gym.make("HACL/Maze15-v0")), get_preset("maze15").replace(seed_episodes=5))
    env.seed_graph(seed=0)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="non-finite reward"):
        env.step(0)
    with pytest.raises(ValueError, match="not a finite"):  # at construction: the wrapper probes the position
        make_hacl_env(gym.make("HACL/Maze15-v0"), "maze15", position_fn=lambda e: np.array([np.nan, 0.0]))
    flaky = {"calls": 0}

    def nan_later(env):
        flaky["calls"] += 1
        return np.array([np.nan if flaky["calls"] > 3 else 1.0, 1.0])

    env = make_hacl_env(gym.make("HACL/Maze15-v0"), get_preset("maze15").replace(seed_episodes=0), position_fn=nan_later)
    with pytest.raises(ValueError, match="not a finite"):  # and at every step
        env.reset(seed=0)
        for _ in range(5):
            env.step(0)
