"""The rl-zoo3 configs: every entry trains a few hundred steps through rl-zoo3's own entry point."""

import os
import subprocess
import sys

import gymnasium as gym
import pytest
import yaml
from stable_baselines3.common.monitor import Monitor

import sb3_hacl  # noqa: F401
from sb3_hacl.agent import HierarchicalAgent
from sb3_hacl.config import HACLConfig
from sb3_hacl.presets import get_preset
from sb3_hacl.zoo import HACLZooWrapper

rl_zoo3_train = pytest.importorskip("rl_zoo3.train")

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CONFIGS = os.path.join(ROOT, "zoo_configs")
ALGOS = ("ppo", "a2c", "dqn", "qrdqn")
ENTRIES = (
    "HACL/StochasticChain-v0",
    "HACL/Maze15-v0",
    "HACL/Maze20-v0",
    "MiniGrid-FourRooms-v0",
    "HACL/MiniGrid-MultiRoom-N6-S5-v0",
    "HACL/MiniGrid-MultiRoom-N4-S5-v1",
    "ALE/MontezumaRevenge-v5",
)
# small rollouts and buffers, so that a few hundred steps reach training updates
SMALL = {
    "ppo": ["n_steps:16", "batch_size:32"],
    "a2c": ["n_steps:5"],
    "dqn": ["learning_starts:100", "buffer_size:2000"],
    "qrdqn": ["learning_starts:100", "buffer_size:2000"],
}


def load_config(algo):
    with open(os.path.join(CONFIGS, f"{algo}.yml")) as stream:
        return yaml.safe_load(stream)


def hacl_wrapper_kwargs(entry):
    for wrapper in entry["env_wrapper"]:
        if isinstance(wrapper, dict) and "sb3_hacl.zoo.HACLZooWrapper" in wrapper:
            return wrapper["sb3_hacl.zoo.HACLZooWrapper"]
    raise AssertionError("the entry has no HACLZooWrapper")


def write_fast_copy(algo, tmp_path, env_id, **wrapper_changes):
    """The config with fewer seeding episodes (the random walks dominate a run this short)."""
    config = load_config(algo)
    hacl_wrapper_kwargs(config[env_id]).update({"seed_episodes": 2, **wrapper_changes})
    path = tmp_path / f"{algo}.yml"
    path.write_text(yaml.safe_dump(config))
    return path


def zoo_train(monkeypatch, args):
    monkeypatch.setattr(sys, "argv", ["rl_zoo3.train", *args])
    rl_zoo3_train.train()


def run_folder(log_folder, algo, env_id):
    folder = log_folder / algo
    (run,) = [name for name in os.listdir(folder) if name.startswith(env_id.replace("/", "-"))]
    return folder / run


@pytest.mark.parametrize("algo", ALGOS)
def test_every_config_file_has_every_task(algo):
    config = load_config(algo)
    assert set(ENTRIES) <= set(config)
    for env_id in ENTRIES:
        entry = config[env_id]
        kwargs = hacl_wrapper_kwargs(entry)
        assert any(
            isinstance(callback, dict) and "sb3_hacl.callbacks.HACLCallback" in callback for callback in entry["callback"]
        )
        assert isinstance(entry["n_timesteps"], float)  # !!float: a bare 1e6 would be a string
        assert isinstance(entry.get("learning_rate", 0.0), float)
        # the HACL kwargs are plain YAML values that build a valid config
        fields = {k: v for k, v in kwargs.items() if k not in ("config", "position_fn", "seed")}
        base = get_preset(kwargs["config"]) if "config" in kwargs else HACLConfig()
        base.replace(**fields)


@pytest.mark.parametrize("algo", ALGOS)
@pytest.mark.parametrize("env_id", ENTRIES)
def test_config_entry_trains_through_rl_zoo3(algo, env_id, tmp_path, monkeypatch, capsys):
    conf = write_fast_copy(algo, tmp_path, env_id)
    params = list(SMALL[algo])
    if "Montezuma" in env_id:
        params.append("n_envs:2")
    args = ["--algo", algo, "--env", env_id, "--gym-packages", "sb3_hacl", "minigrid", "-conf", str(conf)]
    args += ["-n", "300", "--eval-freq", "-1", "--log-interval", "1", "--log-folder", str(tmp_path / "logs"), "--seed", "0"]
    args += ["-params", *params]
    zoo_train(monkeypatch, args)
    printed = capsys.readouterr().out
    assert "hacl/" in printed and "n_macros" in printed  # the hacl/ metrics reach rl-zoo3's logger
    folder = run_folder(tmp_path / "logs", algo, env_id)
    agent = HierarchicalAgent.load(folder / "hacl_agent.zip")  # save_path: auto
    assert agent.learner.ready and agent.metadata["env_id"] == env_id
    if "Montezuma" in env_id:  # the painted 80x80 view, rebuilt by the saved agent
        assert agent.metadata["executor_view"] == "montezuma"
        assert agent.executor.observation_space["observation"].shape in ((80, 80, 1), (1, 80, 80))


def test_rl_zoo3_evaluation_follows_the_live_learner(tmp_path, monkeypatch):
    import numpy as np

    conf = write_fast_copy("ppo", tmp_path, "HACL/Maze15-v0")
    args = ["--algo", "ppo", "--env", "HACL/Maze15-v0", "--gym-packages", "sb3_hacl", "-conf", str(conf), "-n", "1200"]
    args += ["--eval-freq", "600", "--eval-episodes", "2", "--log-folder", str(tmp_path / "logs"), "--seed", "0"]
    args += ["-params", "n_envs:2", "n_steps:16", "batch_size:32"]
    zoo_train(monkeypatch, args)
    evaluations = np.load(run_folder(tmp_path / "logs", "ppo", "HACL/Maze15-v0") / "evaluations.npz")
    # per evaluation: two real task episodes (not options), each 500 steps unless the goal is reached
    assert evaluations["results"].shape == (2, 2) and evaluations["successes"].shape == (2, 2)
    assert np.all((evaluations["ep_lengths"] == 500) | evaluations["successes"].astype(bool))


def test_misspelt_hacl_kwarg_fails_naming_it(tmp_path, monkeypatch):
    with pytest.raises(TypeError, match="detla"):
        HACLZooWrapper(gym.make("HACL/Maze15-v0"), config="maze15", detla=2.0)
    conf = write_fast_copy("ppo", tmp_path, "HACL/Maze15-v0", detla=2.0)
    args = ["--algo", "ppo", "--env", "HACL/Maze15-v0", "--gym-packages", "sb3_hacl", "-conf", str(conf), "-n", "100"]
    with pytest.raises(TypeError, match="detla"):
        zoo_train(monkeypatch, [*args, "--log-folder", str(tmp_path / "logs")])


def test_rl_zoo3_optuna_search_runs_on_a_hacl_config(tmp_path):
    conf = write_fast_copy("ppo", tmp_path, "HACL/Maze15-v0")
    # --seed fixes the random sampler's draws: these two trials sample n_steps = 32 (a random seed can
    # draw 4096 steps x 20 epochs per trial, and the test's work would depend on the draw); about 15 s
    command = [sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env", "HACL/Maze15-v0", "--seed", "2"]
    command += ["--gym-packages", "sb3_hacl", "-conf", str(conf), "-n", "600", "-optimize", "--n-trials", "2"]
    command += ["--n-jobs", "1", "--sampler", "random", "--pruner", "none", "--n-evaluations", "1"]
    command += ["--eval-episodes", "1", "--log-folder", str(tmp_path / "logs"), "-params", "n_envs:2"]
    result = subprocess.run(command, capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]
    assert result.stderr.count("finished with value") == 2  # optuna logs to stderr


def _zoo_env(**overrides):
    return HACLZooWrapper(Monitor(gym.make("HACL/Maze15-v0")), config="maze15", seed_episodes=2, n_explore=0, **overrides)


def _zoo_run(evaluation_overrides=None):
    """A tiny PPO run as rl-zoo3 builds it: the HACL callback beside an EvalCallback on a wrapper of its own."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import EvalCallback
    from stable_baselines3.common.vec_env import DummyVecEnv

    from sb3_hacl.callbacks import HACLCallback

    evaluation = DummyVecEnv([lambda: _zoo_env(**(evaluation_overrides or {}))])
    hacl = HACLCallback(seed=0)
    model = PPO("MlpPolicy", DummyVecEnv([_zoo_env]), n_steps=64, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(64, callback=[hacl, EvalCallback(evaluation, eval_freq=10**9, verbose=0)])
    return hacl, evaluation.envs[0]


def test_the_callback_hands_its_learner_to_its_own_evaluation_env_only():
    first, first_eval = _zoo_run()
    assert first_eval.learner is first.learner and first_eval.evaluation_mode
    second, second_eval = _zoo_run()  # a second run in the same process (an optuna trial) shares nothing
    assert second_eval.learner is second.learner and second.learner is not first.learner
    assert first_eval.learner is first.learner
    first_eval.reset(seed=0)
    successes, ends = [], 0
    for _ in range(600):
        _, _, terminated, truncated, info = first_eval.step(first_eval.action_space.sample())
        if "is_success" in info:
            successes.append(info["is_success"])
        if terminated or truncated:
            ends += bool("episode" in info)
            first_eval.reset()
    # in evaluation mode is_success is the task's, at real episode ends only (500 steps each)
    assert successes == [False] and ends == 1


def test_an_evaluation_env_built_from_another_config_is_refused_by_name():
    with pytest.raises(ValueError, match="goal_scale"):
        _zoo_run({"goal_scale": 0.25})


def test_a_following_env_without_a_learner_warns_once():
    env = HACLZooWrapper(Monitor(gym.make("HACL/Maze15-v0")), config="maze15", seed_episodes=5, option_steps=3)
    env.reset(seed=0)
    with pytest.warns(RuntimeWarning, match="without the training learner"):
        for _ in range(3):
            env.step(0)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for _ in range(6):  # two more options: no second warning
            _, _, terminated, truncated, _ = env.step(0)
            if terminated or truncated:
                env.reset()


def test_the_zoo_wrapper_records_its_yaml_arguments_in_the_spec():
    env = HACLZooWrapper(Monitor(gym.make("HACL/Maze15-v0")), config="maze15", seed_episodes=5)
    (spec,) = [w for w in env.spec.additional_wrappers if w.name == "HACLZooWrapper"]
    assert spec.kwargs == {"config": "maze15", "position_fn": None, "seed": None, "seed_episodes": 5}


#: the entries whose executor settings are the package's: the paper's tasks and PointMaze (flat
#: inputs, EXECUTOR_DEFAULTS) and Montezuma (frames, IMAGE_EXECUTOR_DEFAULTS)
FLAT_ENTRIES = (
    "HACL/StochasticChain-v0",
    "HACL/Maze15-v0",
    "HACL/Maze20-v0",
    "HACL/PointMaze15-v0",
    "HACL/PointMazeMedium-v0",
)
IMAGE_ENTRIES = ("ALE/MontezumaRevenge-v5",)
#: an entry's keys that are not executor hyperparameters
ZOO_KEYS = {"env_wrapper", "callback", "n_envs", "n_timesteps", "policy"}


def _as_yaml_value(name, value):
    """A default as the zoo file writes it: policy_kwargs is the Python expression rl-zoo3 evaluates."""
    if name == "policy_kwargs":
        return "dict(" + ", ".join(f"{key}={item!r}" for key, item in value.items()) + ")"
    return value


@pytest.mark.parametrize("algo", sorted(name[:-4] for name in os.listdir(CONFIGS) if name.endswith(".yml")))
def test_the_zoo_files_hold_the_packages_executor_settings(algo):
    """One source: sb3_hacl/presets/executors/<algo>.json; every zoo entry on those tasks agrees field by field."""
    from sb3_hacl.hacl import EXECUTOR_DEFAULTS, IMAGE_EXECUTOR_DEFAULTS

    if algo not in EXECUTOR_DEFAULTS:
        pytest.skip(f"{algo}: the package has no defaults for it (sb3-hacl train takes the library's own)")
    config = load_config(algo)
    checked = 0
    for entries, table in ((FLAT_ENTRIES, EXECUTOR_DEFAULTS), (IMAGE_ENTRIES, IMAGE_EXECUTOR_DEFAULTS)):
        for env_id in entries:
            if env_id not in config:
                continue
            expected = {name: _as_yaml_value(name, value) for name, value in table.get(algo, {}).items()}
            given = {name: value for name, value in config[env_id].items() if name not in ZOO_KEYS}
            assert given == expected, f"{algo}.yml {env_id} disagrees with sb3_hacl/presets/executors/{algo}.json"
            checked += 1
    assert checked


CONTINUOUS_ALGOS = ("sac", "td3", "tqc")
CONTINUOUS_ENTRIES = ("HACL/PointMaze15-v0", "HACL/PointMazeMedium-v0")


@pytest.mark.parametrize("algo", CONTINUOUS_ALGOS)
def test_the_continuous_config_files_train_through_rl_zoo3(algo, tmp_path, monkeypatch, capsys):
    pytest.importorskip("gymnasium_robotics")
    from sb3_hacl.hacl import EXECUTOR_DEFAULTS

    config = load_config(algo)
    assert set(CONTINUOUS_ENTRIES) <= set(config)
    for env_id in CONTINUOUS_ENTRIES:  # the executor settings are the package's
        entry = config[env_id]
        for name in ("learning_starts", "batch_size", "train_freq", "gradient_steps"):
            assert entry[name] == EXECUTOR_DEFAULTS[algo][name]
    env_id = "HACL/PointMaze15-v0"
    conf = write_fast_copy(algo, tmp_path, env_id)
    args = ["--algo", algo, "--env", env_id, "--gym-packages", "sb3_hacl", "-conf", str(conf), "-n", "300"]
    args += ["--eval-freq", "-1", "--log-interval", "1", "--log-folder", str(tmp_path / "logs"), "--seed", "0"]
    args += ["-params", "n_envs:2", "learning_starts:100", "buffer_size:2000"]
    zoo_train(monkeypatch, args)
    assert "n_macros" in capsys.readouterr().out
    agent = HierarchicalAgent.load(run_folder(tmp_path / "logs", algo, env_id) / "hacl_agent.zip")
    assert agent.learner.ready and type(agent.executor).__name__ == algo.upper()
