"""Every bad file gives one clear error naming the file and what is wrong, and leaves nothing behind."""

import errno
import io
import json
import os
import random

import gymnasium as gym
import numpy as np
import pytest
import torch
from conftest import small_hacl, write_zip, zip_members

import sb3_hacl.envs  # noqa: F401 - registers the HACL ids
from sb3_hacl import HACL, StateGraph
from sb3_hacl.agent import HierarchicalAgent
from sb3_hacl.checkpoint import read_checkpoint
from sb3_hacl.cli import main
from sb3_hacl.config import HACLConfig
from sb3_hacl.evaluation import evaluate_agent
from sb3_hacl.io_utils import atomic_write, remove_stale_temporaries
from sb3_hacl.wrappers import AgentPositionWrapper


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("files")
    agent = small_hacl(n_envs=2)
    agent.learn(agent.seed_graph() + 500)
    agent.save(str(folder / "agent.zip"))
    agent.save_checkpoint(folder / "checkpoint.zip")
    agent.close()
    return folder


def _json_edit(source, target, member, change):
    members = zip_members(source)
    meta = json.loads(members[member])
    change(meta)
    members[member] = json.dumps(meta).encode()
    return write_zip(target, members)


def test_a_truncated_tables_npz_inside_a_valid_zip_is_named(files, tmp_path):
    members = zip_members(files / "agent.zip")
    members["tables.npz"] = members["tables.npz"][: len(members["tables.npz"]) // 2]
    with pytest.raises(ValueError, match=r"bad\.zip: tables\.npz is not readable"):
        HierarchicalAgent.load(write_zip(tmp_path / "bad.zip", members))


@pytest.mark.parametrize("key", ["graph", "targets", "config", "conductor_updates", "seed_frames"])
def test_a_policy_missing_a_key_is_named(files, tmp_path, key):
    bad = _json_edit(files / "agent.zip", tmp_path / "bad.zip", "hacl.json", lambda meta: meta.pop(key))
    with pytest.raises(ValueError, match=rf"bad\.zip is not a complete sb3-hacl policy: it lacks '{key}'"):
        HierarchicalAgent.load(bad)


@pytest.mark.parametrize("key", ["rng", "frames", "init_args", "config"])
def test_a_checkpoint_missing_a_key_is_named(files, tmp_path, key):
    bad = _json_edit(files / "checkpoint.zip", tmp_path / "bad.zip", "checkpoint.json", lambda meta: meta.pop(key))
    with pytest.raises(
        ValueError, match=rf"bad\.zip is not a complete sb3-hacl checkpoint: checkpoint.json lacks \['{key}'\]"
    ):
        HACL.load_checkpoint(bad)


def test_targets_outside_the_graph_are_refused_at_load(files, tmp_path):
    def outside(meta):
        meta["targets"]["targets"] = [0, 9999]

    with pytest.raises(ValueError, match=r"bad\.zip: invalid learner state: saved targets \[0, 9999\] name macro-states"):
        HierarchicalAgent.load(_json_edit(files / "agent.zip", tmp_path / "bad.zip", "hacl.json", outside))


@pytest.mark.parametrize("member", ["executor.pt", "executor.npz", "executor.json"])
def test_a_garbage_executor_is_named(files, tmp_path, member):
    members = zip_members(files / "agent.zip")
    members[member] = b"garbage" * 10
    with pytest.raises(ValueError, match=r"bad\.zip: the executor is not readable"):
        HierarchicalAgent.load(write_zip(tmp_path / "bad.zip", members))


def test_weights_that_do_not_fit_the_executor_are_named(files, tmp_path):
    members = zip_members(files / "agent.zip")
    weights = torch.load(io.BytesIO(members["executor.pt"]), weights_only=True)
    first = next(iter(weights["state_dicts"]["policy"]))
    weights["state_dicts"]["policy"][first] = torch.zeros(3)
    stream = io.BytesIO()
    torch.save(weights, stream)
    members["executor.pt"] = stream.getvalue()
    with pytest.raises(ValueError, match=r"bad\.zip: the executor cannot be rebuilt"):
        HierarchicalAgent.load(write_zip(tmp_path / "bad.zip", members))


def test_a_checkpoint_of_another_task_is_named_in_one_line(files):
    with pytest.raises(ValueError) as error:
        HACL.load_checkpoint(files / "checkpoint.zip", env="HACL/Maze20-v0")
    message = str(error.value)
    assert "checkpoint.zip: the checkpoint's executor has observation space" in message
    assert "it is a checkpoint of another task" in message and len(message) < 400


def test_a_failed_resume_leaves_the_global_generators_and_closes_its_envs(files, tmp_path, monkeypatch):
    bad = _json_edit(files / "checkpoint.zip", tmp_path / "bad.zip", "checkpoint.json", lambda m: m.update(rng={"x": 1}))
    closed = []
    monkeypatch.setattr(HACL, "close", lambda self: closed.append(self.env.close()))
    random.seed(123)
    np.random.seed(123)
    torch.manual_seed(123)
    states = (random.getstate(), np.random.get_state()[1].copy(), torch.get_rng_state().clone())
    with pytest.raises(ValueError, match=r"bad\.zip: checkpoint.json's callback or rng state is invalid"):
        HACL.load_checkpoint(bad)
    assert random.getstate() == states[0]
    assert np.array_equal(np.random.get_state()[1], states[1])
    assert torch.equal(torch.get_rng_state(), states[2])
    assert len(closed) == 1


@pytest.mark.parametrize(
    "change, match",
    [
        ({"max_macros": np.array([1, 2])}, "max_macros must be one integer"),
        ({"delta": np.array("abc")}, "delta must be one real number"),
        ({"positions": np.array([[1 + 2j, 0]])}, "positions must be real numbers"),
        ({"clip_length": np.array(1.5)}, "clip_length must be one integer"),
    ],
)
def test_a_malformed_graph_file_is_refused_naming_the_field(tmp_path, change, match):
    graph = StateGraph(delta=1.0)
    graph.update(np.array([[0.0, 0.0], [3.0, 0.0]]))
    graph.save(tmp_path / "graph.npz")
    with np.load(tmp_path / "graph.npz") as data:
        state = {key: data[key] for key in data.files}
    np.savez(tmp_path / "bad.npz", **{**state, **change})
    with pytest.raises(ValueError, match=match):
        StateGraph.load(tmp_path / "bad.npz")


def test_evaluate_refuses_an_env_whose_spaces_are_not_the_agents(files, capsys):
    policy = HierarchicalAgent.load(files / "agent.zip")
    with pytest.raises(
        ValueError,
        match=r"HACL/Maze20-v0 has observation space Discrete\(400\), but this agent was trained on Discrete\(225\)",
    ):
        evaluate_agent(policy, "HACL/Maze20-v0", episodes=1)
    assert main(["evaluate", str(files / "agent.zip"), "--env", "HACL/Maze20-v0", "--episodes", "1"]) == 1
    assert "Discrete(400)" in capsys.readouterr().err


def test_a_position_function_that_changes_dimension_is_named():
    calls = []

    def drifting(env):
        calls.append(1)
        return np.zeros(2 if len(calls) < 3 else 3)

    env = AgentPositionWrapper(gym.make("HACL/Maze15-v0"), drifting)
    env.reset(seed=0)
    env.step(0)
    with pytest.raises(ValueError, match="returned a position of dimension 3 after ones of dimension 2"):
        env.step(0)


def test_a_checkpoint_folder_that_does_not_exist_fails_before_training():
    agent = small_hacl(n_envs=2)
    try:
        with pytest.raises(
            ValueError, match=r"checkpoint_path '/no/such/dir/ck\.zip': the folder /no/such/dir does not exist"
        ):
            agent.learn(10_000, checkpoint_path="/no/such/dir/ck.zip")
        assert agent.frames == 0
    finally:
        agent.close()


def test_a_budget_the_seeding_uses_up_warns():
    agent = small_hacl(n_envs=2)
    try:
        with pytest.warns(UserWarning, match="the graph seeding alone took .* so the executor was not trained"):
            agent.learn(100)
    finally:
        agent.close()


def test_a_fractional_decision_budget_is_refused_not_truncated():
    with pytest.raises(TypeError, match=r"decision_budget\['base'\] must be an integer"):
        HACLConfig(decision_budget={"base": 1.5})


@pytest.mark.parametrize("seed", [-1, 1.5, "0", 2**32])
def test_a_bad_seed_is_named(seed):
    with pytest.raises((TypeError, ValueError), match="seed must be an integer"):
        HACL("HACL/Maze15-v0", seed=seed)


# --- writes ------------------------------------------------------------------------------------------------
def test_a_killed_writers_temporary_file_is_removed_at_the_nextwrite_zip(tmp_path):
    dead = 2**22 + 12345  # above Linux's default pid_max: no such process
    stale = tmp_path / f".tmp-{dead}-abcd1234checkpoint.zip"
    stale.write_bytes(b"half a checkpoint")
    mine = tmp_path / f".tmp-{os.getpid()}-efgh5678checkpoint.zip"  # a live writer's: kept
    mine.write_bytes(b"being written")
    atomic_write(tmp_path / "checkpoint.zip", lambda stream: stream.write(b"whole"))
    assert not stale.exists() and mine.exists()
    assert (tmp_path / "checkpoint.zip").read_bytes() == b"whole"
    assert remove_stale_temporaries(str(tmp_path), "checkpoint.zip") == []


def test_atomic_writes_have_the_permissions_of_a_plain_open(tmp_path):
    atomic_write(tmp_path / "a", lambda stream: stream.write(b"x"))
    (tmp_path / "b").write_bytes(b"x")
    assert os.stat(tmp_path / "a").st_mode & 0o777 == os.stat(tmp_path / "b").st_mode & 0o777


@pytest.mark.parametrize("where", ["write", "fsync"])
def test_a_full_disk_keeps_the_previous_checkpoint(files, tmp_path, monkeypatch, where):
    import sb3_hacl.io_utils as io_utils

    path = tmp_path / "checkpoint.zip"
    path.write_bytes((files / "checkpoint.zip").read_bytes())
    agent = HACL.load_checkpoint(path)[0]

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    if where == "fsync":
        monkeypatch.setattr(io_utils.os, "fsync", full)
    else:
        real_fdopen = io_utils.os.fdopen

        class Full(io.RawIOBase):
            def __init__(self, handle, mode):
                self.inner = real_fdopen(handle, mode)

            def writable(self):
                return True

            def write(self, data):
                if self.inner.tell() + len(data) > 2000:
                    full()
                return self.inner.write(data)

            def fileno(self):
                return self.inner.fileno()

            def close(self):
                self.inner.close()
                super().close()

        monkeypatch.setattr(io_utils.os, "fdopen", lambda handle, mode: Full(handle, mode))
    try:
        with pytest.raises(OSError, match="No space left"):
            agent.save_checkpoint(path)
    finally:
        agent.close()
    assert read_checkpoint(path)[0]["frames"] == read_checkpoint(files / "checkpoint.zip")[0]["frames"]
    assert [name for name in os.listdir(tmp_path) if name.startswith(".tmp-")] == []


def test_memory_check_without_out_only_prints(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    committed = Path(__file__).resolve().parents[1] / "docs" / "results" / "memory.json"
    before = committed.read_bytes()
    script = Path(__file__).resolve().parents[1] / "scripts" / "memory_check.py"
    result = subprocess.run(
        [sys.executable, str(script), "--steps", "256", "--env", "HACL/Maze15-v0"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert result.returncode == 0, result.stderr[-2000:]
    assert json.loads(result.stdout)["command"]
    assert committed.read_bytes() == before and list(tmp_path.iterdir()) == []
