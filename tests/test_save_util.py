"""The pickle-free files: algorithms round-trip without unpickling, and a planted payload never runs without trust."""

import base64
import io
import json

import cloudpickle
import gymnasium as gym
import numpy as np
import pytest
import torch
from conftest import small_hacl, write_zip, zip_members
from stable_baselines3 import DQN, PPO, SAC, HerReplayBuffer
from stable_baselines3.common.vec_env import DummyVecEnv

import sb3_hacl.envs  # noqa: F401 - registers the HACL ids
from sb3_hacl import HACL
from sb3_hacl.agent import HierarchicalAgent
from sb3_hacl.exploration.her import GoalPositionEnv
from sb3_hacl.save_util import (
    algorithm_from_parts,
    algorithm_to_parts,
    load_replay_buffer_parts,
    replay_buffer_to_parts,
)


def _same_model(first, second):
    observation = first.observation_space.sample()
    assert np.array_equal(
        first.predict(observation, deterministic=True)[0], second.predict(observation, deterministic=True)[0]
    )
    a, b = first.get_parameters(), second.get_parameters()
    assert a.keys() == b.keys()
    for name in a:
        if "optimizer" in name:
            assert a[name]["param_groups"] == b[name]["param_groups"]
            assert a[name]["state"].keys() == b[name]["state"].keys()
        else:
            assert all(torch.equal(a[name][key], b[name][key]) for key in a[name])
    assert first.num_timesteps == second.num_timesteps
    assert first._n_updates == second._n_updates


@pytest.mark.parametrize(
    "make",
    [
        lambda: PPO(
            "MlpPolicy",
            "CartPole-v1",
            n_steps=32,
            batch_size=32,
            policy_kwargs={"net_arch": [8], "activation_fn": torch.nn.Tanh},
        ),
        lambda: DQN("MlpPolicy", "CartPole-v1", learning_starts=20, buffer_size=500, policy_kwargs={"net_arch": [8]}),
        lambda: SAC("MlpPolicy", "Pendulum-v1", learning_starts=20, buffer_size=500, policy_kwargs={"net_arch": [8]}),
    ],
    ids=["ppo", "dqn", "sac"],
)
def test_an_algorithm_round_trips_without_pickle(make):
    model = make()
    model.learn(100)
    parts = algorithm_to_parts(model)
    assert json.loads(parts["executor.json"])["unsaved"] == {}
    _same_model(model, algorithm_from_parts(parts, "x"))


def test_the_replay_buffer_round_trips_and_a_mismatched_one_is_refused():
    model = DQN("MlpPolicy", "CartPole-v1", learning_starts=20, buffer_size=500, policy_kwargs={"net_arch": [8]})
    model.learn(150)
    parts = replay_buffer_to_parts(model.replay_buffer)
    other = DQN("MlpPolicy", "CartPole-v1", buffer_size=500)
    load_replay_buffer_parts(other.replay_buffer, parts, "ck.zip")
    assert other.replay_buffer.pos == model.replay_buffer.pos > 100
    assert np.array_equal(other.replay_buffer.observations, model.replay_buffer.observations)
    smaller = DQN("MlpPolicy", "CartPole-v1", buffer_size=400)
    with pytest.raises(ValueError, match=r"ck\.zip: replay_buffer\.npz: array 'observations' is .* the executor's is"):
        load_replay_buffer_parts(smaller.replay_buffer, parts, "ck.zip")


def test_a_her_executor_loads_without_an_env_for_prediction_and_with_one_for_training():
    env = DummyVecEnv([lambda: GoalPositionEnv(gym.make("HACL/Maze15-v0"))])
    model = DQN("MultiInputPolicy", env, learning_starts=10_000, buffer_size=500, replay_buffer_class=HerReplayBuffer)
    model.learn(100)
    parts = algorithm_to_parts(model)
    predicting = algorithm_from_parts(parts, "x")
    assert predicting.replay_buffer is None
    _same_model(model, predicting)
    training = algorithm_from_parts(parts, "x", env=env)
    assert isinstance(training.replay_buffer, HerReplayBuffer)


def test_an_attribute_without_a_pickle_free_form_must_come_back_in_custom_objects():
    model = PPO("MlpPolicy", "CartPole-v1", n_steps=32, batch_size=32, learning_rate=lambda progress: 1e-3 * progress)
    parts = algorithm_to_parts(model)
    unsaved = json.loads(parts["executor.json"])["unsaved"]
    assert set(unsaved) == {"learning_rate"}
    with pytest.raises(ValueError, match=r"x: the executor's learning_rate \(a builtins.function\) could not be saved"):
        algorithm_from_parts(parts, "x")
    loaded = algorithm_from_parts(parts, "x", custom_objects={"learning_rate": 1e-3})
    assert loaded.learning_rate == 1e-3


class UserActivation(torch.nn.ReLU):
    """A user's class: neither SB3's nor torch's."""


def test_a_class_outside_the_known_list_needs_custom_classes():
    model = PPO("MlpPolicy", "CartPole-v1", n_steps=32, batch_size=32, policy_kwargs={"activation_fn": UserActivation})
    assert "policy_kwargs" in json.loads(algorithm_to_parts(model)["executor.json"])["unsaved"]
    parts = algorithm_to_parts(model, custom_classes=[UserActivation])
    assert json.loads(parts["executor.json"])["unsaved"] == {}
    with pytest.raises(ValueError, match="class 'test_save_util:UserActivation' is not a known class"):
        algorithm_from_parts(parts, "x")
    loaded = algorithm_from_parts(parts, "x", custom_classes=[UserActivation])
    assert loaded.policy_kwargs["activation_fn"] is UserActivation
    _same_model(model, loaded)


# --- planted payloads --------------------------------------------------------------------------------------
class Payload:
    """Unpickling this creates ``path``: proof that the file's code ran."""

    def __init__(self, path):
        self.path = path

    def __reduce__(self):
        return (open, (self.path, "w"))


@pytest.fixture(scope="module")
def agent_file(tmp_path_factory):
    agent = small_hacl(n_envs=2)
    agent.learn(2_000)
    path = tmp_path_factory.mktemp("agent") / "agent.zip"
    agent.save(str(path))
    agent.close()
    return path


def _format_1_with_payload(agent_file, out, marker):
    """``agent_file`` rewritten as format 1: SB3's own executor zip, with a cloudpickled payload in its data."""
    policy = HierarchicalAgent.load(agent_file)
    sb3 = io.BytesIO()
    policy.executor.save(sb3)
    members = zip_members(io.BytesIO(sb3.getvalue()))
    data = json.loads(members["data"])
    if marker is not None:
        data["planted"] = {
            ":type:": "<class 'Payload'>",
            ":serialized:": base64.b64encode(cloudpickle.dumps(Payload(str(marker)))).decode(),
        }
    members["data"] = json.dumps(data).encode()
    executor = io.BytesIO()
    write_zip(executor, members)
    saved = zip_members(agent_file)
    meta = json.loads(saved["hacl.json"])
    meta["format_version"] = 1
    return write_zip(
        out, {"hacl.json": json.dumps(meta), "tables.npz": saved["tables.npz"], "executor.zip": executor.getvalue()}
    )


def test_a_payload_in_a_format_1_agent_does_not_run_on_a_default_load_and_runs_with_trust(agent_file, tmp_path, capsys):
    marker = tmp_path / "ran"
    planted = _format_1_with_payload(agent_file, tmp_path / "old.zip", marker)
    with pytest.raises(ValueError, match=r"old\.zip is an sb3-hacl policy of format 1: .* unpickles on load"):
        HierarchicalAgent.load(planted)
    with pytest.raises(ValueError, match="format 1"):
        HierarchicalAgent.load(planted, custom_objects={"planted": None})
    assert not marker.exists()
    from sb3_hacl.cli import main

    assert main(["evaluate", str(planted), "--episodes", "1"]) == 1
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "is an sb3-hacl policy of format 1" in error and "--trust" in error
    assert not marker.exists()
    HierarchicalAgent.load(planted, trust=True)  # as SB3 would load it: the payload runs
    assert marker.exists()


def test_an_sb3_zip_planted_in_a_format_2_file_is_refused(agent_file, tmp_path):
    marker = tmp_path / "ran"
    old = _format_1_with_payload(agent_file, tmp_path / "old.zip", marker)
    members = zip_members(old)
    meta = json.loads(members["hacl.json"])
    meta["format_version"] = 2
    members["hacl.json"] = json.dumps(meta).encode()
    write_zip(tmp_path / "mixed.zip", members)
    with pytest.raises(ValueError, match="holds its executor in SB3's own format, which unpickles"):
        HierarchicalAgent.load(tmp_path / "mixed.zip")
    assert not marker.exists()


def test_upgrade_rewrites_a_trusted_format_1_agent_that_then_loads_without_trust(agent_file, tmp_path):
    old = _format_1_with_payload(agent_file, tmp_path / "old.zip", None)
    from sb3_hacl.cli import main

    assert main(["upgrade", "--trust", str(old)]) == 0
    upgraded = HierarchicalAgent.load(old)
    original = HierarchicalAgent.load(agent_file)
    positions = original.graph.positions
    observations = {"observation": np.arange(len(positions)) % 225, "agent_position": positions}
    assert np.array_equal(upgraded.predict(observations)[0], original.predict(observations)[0])


def test_a_checkpoint_naming_a_module_is_refused_without_trust(tmp_path):
    agent = small_hacl(n_envs=2, algo="dqn")
    agent.learn(1_000)
    path = tmp_path / "ck.zip"
    agent.save_checkpoint(path, include_replay_buffer=True)
    agent.close()
    members = zip_members(path)
    assert "replay_buffer.npz" in members and "replay_buffer.pkl" not in members
    marker = tmp_path / "imported"
    module = tmp_path / "planted_module.py"
    module.write_text(f"open({str(marker)!r}, 'w')\ndef position(env):\n    return env\n")
    meta = json.loads(members["checkpoint.json"])
    meta["init_args"]["position_fn"] = "planted_module:position"
    members["checkpoint.json"] = json.dumps(meta).encode()
    write_zip(tmp_path / "planted.zip", members)
    import sys

    sys.path.insert(0, str(tmp_path))
    try:
        with pytest.raises(ValueError, match="its position_fn 'planted_module:position' names a module to import"):
            HACL.load_checkpoint(tmp_path / "planted.zip")
        assert not marker.exists()
    finally:
        sys.path.remove(str(tmp_path))


def test_a_pickled_replay_buffer_of_format_1_is_refused_without_trust(tmp_path):
    agent = small_hacl(n_envs=2, algo="dqn")
    agent.learn(1_000)
    path = tmp_path / "ck.zip"
    agent.save_checkpoint(path)
    agent.close()
    marker = tmp_path / "ran"
    members = zip_members(path)
    members["replay_buffer.pkl"] = cloudpickle.dumps(Payload(str(marker)))
    write_zip(tmp_path / "planted.zip", members)
    with pytest.raises(ValueError, match="its replay buffer is pickled"):
        HACL.load_checkpoint(tmp_path / "planted.zip")
    assert not marker.exists()


def test_a_format_1_checkpoint_is_refused_without_trust(tmp_path):
    agent = small_hacl(n_envs=2)
    agent.learn(1_000)
    agent.save_checkpoint(tmp_path / "ck.zip")
    agent.close()
    members = zip_members(tmp_path / "ck.zip")
    meta = json.loads(members["checkpoint.json"])
    meta["format_version"] = 1
    members["checkpoint.json"] = json.dumps(meta).encode()
    write_zip(tmp_path / "old.zip", members)
    with pytest.raises(ValueError, match=r"old\.zip is an sb3-hacl checkpoint of format 1: .* pickled"):
        HACL.load_checkpoint(tmp_path / "old.zip")


def test_one_space_codec_round_trips_every_kind_a_file_holds():
    from gymnasium import spaces

    from sb3_hacl.agent_file import _space_to_json
    from sb3_hacl.save_util import space_from_json, space_to_json

    kinds = [
        spaces.Box(-1.0, 2.0, (3,), dtype=np.float32),
        spaces.Discrete(5, start=-2),
        spaces.MultiDiscrete([3, 4], start=[1, -1]),
        spaces.MultiBinary([2, 3]),
        spaces.Dict({"a": spaces.Discrete(2), "b": spaces.Tuple([spaces.MultiBinary(4), spaces.Box(0, 1, (2,))])}),
    ]
    for space in kinds:
        assert space_from_json(space_to_json(space)) == space
        assert space_from_json(_space_to_json(space)) == space  # the policy file's, the same codec
    with pytest.raises(TypeError, match="the space Text"):
        space_to_json(spaces.Text(5))
    assert _space_to_json(spaces.Text(5)) is None  # the policy file leaves such a task space out
