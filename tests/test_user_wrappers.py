"""Your own env wrappers and any SB3 / sb3-contrib executor, in the facade and the CLI, saved with the run."""

import json

import gymnasium as gym
import pytest
from conftest import FAST, tiny_ppo

import sb3_hacl.envs  # noqa: F401 - registers the HACL ids
from sb3_hacl import HACL
from sb3_hacl.agent import HierarchicalAgent
from sb3_hacl.cli import main
from sb3_hacl.envs.user_wrappers import parse_wrapper, resolve_wrappers, wrapper_specs
from sb3_hacl.hacl import ALGORITHMS
from sb3_hacl.presets import get_preset


class ShortEpisodes(gym.Wrapper):
    """A user's wrapper: episodes of at most ``limit`` steps, and a flag to see that it is there."""

    def __init__(self, env, limit=100):
        super().__init__(env)
        self.limit, self.steps, self.user_wrapped = limit, 0, True

    def reset(self, **kwargs):
        self.steps = 0
        return self.env.reset(**kwargs)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.steps += 1
        return obs, reward, terminated, truncated or self.steps >= self.limit, info


def _agent(**kwargs):
    config = get_preset("maze15").replace(n_explore=1, **FAST)
    return HACL("HACL/Maze15-v0", config=config, n_envs=2, algo_kwargs=tiny_ppo(2), **kwargs)


def test_parse_wrapper():
    assert parse_wrapper("gymnasium.wrappers:TimeLimit") == {"class": "gymnasium.wrappers:TimeLimit", "kwargs": {}}
    assert parse_wrapper('m.n:C:{"a": [1, 2]}') == {"class": "m.n:C", "kwargs": {"a": [1, 2]}}
    for bad, match in [("NoModule", "module:Class"), ("m:C:{oops", "not JSON"), ("m:C:[1]", "JSON object")]:
        with pytest.raises(ValueError, match=match):
            parse_wrapper(bad)


def test_wrapper_specs_name_classes_and_refuse_nonsense():
    assert wrapper_specs([ShortEpisodes, (ShortEpisodes, {"limit": 5})]) == [
        {"class": "test_user_wrappers:ShortEpisodes", "kwargs": {}},
        {"class": "test_user_wrappers:ShortEpisodes", "kwargs": {"limit": 5}},
    ]
    with pytest.raises(ValueError, match=r"env_wrappers\[0\] must be a class"):
        wrapper_specs([42])
    with pytest.raises(ValueError, match=r"is not a gymnasium\.Wrapper subclass"):
        resolve_wrappers([{"class": "collections:OrderedDict", "kwargs": {}}])
    with pytest.raises(ValueError, match="cannot be imported"):
        resolve_wrappers([{"class": "no_such_module:W", "kwargs": {}}])


def test_a_wrapped_env_is_checkpointed_and_resumed_with_its_wrappers(tmp_path):
    agent = _agent(env_wrappers=[(ShortEpisodes, {"limit": 50})])
    assert agent.env.get_attr("user_wrapped") == [True, True]
    agent.learn(agent.seed_graph() + 300)
    agent.save_checkpoint(tmp_path / "ck.zip")
    assert agent.policy().metadata["env_wrappers"] == [{"class": "test_user_wrappers:ShortEpisodes", "kwargs": {"limit": 50}}]
    agent.close()
    with pytest.raises(ValueError, match="env wrapper 'test_user_wrappers:ShortEpisodes' is not a known"):
        HACL.load_checkpoint(tmp_path / "ck.zip")  # a name read from a file: not imported without trust
    resumed, _ = HACL.load_checkpoint(tmp_path / "ck.zip", custom_classes=[ShortEpisodes])
    assert resumed.env.get_attr("limit") == [50, 50]
    resumed.close()
    trusted, _ = HACL.load_checkpoint(tmp_path / "ck.zip", trust=True)
    assert trusted.env.get_attr("user_wrapped") == [True, True]
    trusted.close()


def _factory_maze():
    return ShortEpisodes(gym.make("HACL/Maze15-v0"), limit=60)


def test_a_run_on_an_env_factory_is_checkpointed_and_resumed_with_the_factory_given_again(tmp_path):
    config = get_preset("maze15").replace(n_explore=1, **FAST)
    agent = HACL(_factory_maze, config=config, n_envs=2, algo_kwargs=tiny_ppo(2))
    agent.learn(agent.seed_graph() + 300, checkpoint_path=str(tmp_path / "ck.zip"), checkpoint_freq=100)
    frames, n_macros = agent.frames, agent.learner.graph.n_macros
    agent.close()
    with pytest.raises(ValueError, match=r"\['env'\] could not be saved; pass them again"):
        HACL.load_checkpoint(tmp_path / "ck.zip")
    resumed = HACL.resume(str(tmp_path / "ck.zip"), env=_factory_maze)
    assert resumed.frames == frames and resumed.learner.graph.n_macros == n_macros
    assert resumed.env.get_attr("limit") == [60, 60]
    resumed.learn(frames + 200)
    assert resumed.frames > frames
    resumed.close()


def test_known_wrappers_resolve_from_a_file_without_trust():
    [(cls, kwargs)] = resolve_wrappers(
        [{"class": "gymnasium.wrappers:TimeLimit", "kwargs": {"max_episode_steps": 9}}], trust=False
    )
    assert cls is gym.wrappers.TimeLimit and kwargs == {"max_episode_steps": 9}


@pytest.mark.parametrize("name", ["ppo", "dqn", "qrdqn", "trpo", "ppo_lstm", "stable_baselines3:A2C"])
def test_any_sb3_or_contrib_executor_by_name(name, tmp_path):
    """The CI matrix for Discrete actions: trains, saves, loads, and SB3's evaluate_policy plays it."""
    if name in ("qrdqn", "trpo", "ppo_lstm"):
        pytest.importorskip("sb3_contrib")
    from stable_baselines3.common.evaluation import evaluate_policy

    from sb3_hacl import make_eval_env

    kwargs = {"qrdqn": {"learning_starts": 100, "buffer_size": 1000}, "trpo": {"n_steps": 64, "batch_size": 64}}
    kwargs["dqn"] = kwargs["qrdqn"]
    kwargs["ppo"] = {"n_steps": 32, "batch_size": 64, "n_epochs": 1}
    kwargs["ppo_lstm"] = {"n_steps": 32, "batch_size": 64, "n_epochs": 1}
    agent = HACL(
        "HACL/Maze15-v0",
        algo=name,
        config=get_preset("maze15").replace(n_explore=1, **FAST),
        n_envs=2,
        algo_kwargs=kwargs.get(name, {"n_steps": 8}),
    )
    assert (
        type(agent.model)
        .__name__.lower()
        .startswith({"ppo_lstm": "recurrentppo", "stable_baselines3:A2C": "a2c"}.get(name, name))
    )
    agent.learn(agent.seed_graph() + 256)
    agent.save(tmp_path / "agent.zip")
    agent.close()
    policy = HierarchicalAgent.load(tmp_path / "agent.zip")
    assert type(policy.executor) is type(agent.model)
    mean, _ = evaluate_policy(policy, make_eval_env(gym.make("HACL/Maze15-v0", max_episode_steps=60)), n_eval_episodes=1)
    assert 0.0 <= mean <= 1.0
    assert {"qrdqn", "trpo", "ars", "tqc", "ppo_lstm", "ppo_mask", "sac", "td3", "ddpg"} <= set(ALGORITHMS)


def test_maskable_ppo_without_masks_is_refused_with_what_to_do():
    pytest.importorskip("sb3_contrib")
    with pytest.raises(ValueError, match=r"MaskablePPO needs action masks.*ActionMasker"):
        _agent(algo="ppo_mask")


def test_the_cli_takes_wrappers_kwargs_and_any_algo_and_resumes_them(tmp_path):
    pytest.importorskip("sb3_contrib")  # qrdqn
    out = tmp_path / "run"
    command = ["train", "--set", "seed_episodes=10", "--set", "n_explore=1", "--n-envs", "2", "--eval-episodes", "1"]
    command += ["--no-progress-bar", "--checkpoint-freq", "500", "--out", str(out), "--timesteps", "7000"]
    command += [
        "--wrapper",
        'gymnasium.wrappers:TimeLimit:{"max_episode_steps": 120}',
        "--env-kwargs",
        '{"observation_mode": "xy"}',
    ]
    command += ["--algo", "qrdqn", "--algo-kwargs", '{"learning_starts": 200, "buffer_size": 2000}', "--device", "cpu"]
    assert main(command) == 0
    saved = json.loads((out / "train_args.json").read_text())
    assert saved["algo"] == "qrdqn" and saved["env_kwargs"] == {"observation_mode": "xy"}
    agent = HierarchicalAgent.load(out / "agent.zip")
    assert agent.metadata["env_wrappers"] == [{"class": "gymnasium.wrappers:TimeLimit", "kwargs": {"max_episode_steps": 120}}]
    assert agent.metadata["env_kwargs"] == {"observation_mode": "xy"}
    assert main(["train", "--resume", str(out), "--timesteps", "9000", "--no-progress-bar"]) == 0
    assert json.loads((out / "summary.json").read_text())["frames"] >= 9000
    resumed = HierarchicalAgent.load(out / "agent.zip")  # the name it was given, not the class it resolved to
    assert resumed.metadata["env_wrappers"] == agent.metadata["env_wrappers"]
    assert main(["evaluate", str(out / "agent.zip"), "--episodes", "1"]) == 0
    with pytest.raises(SystemExit, match="cannot change on resume"):
        main(["train", "--resume", str(out), "--timesteps", "12000", "--wrapper", "gymnasium.wrappers:TimeLimit"])


def test_bad_json_flags_are_named(capsys):
    with pytest.raises(SystemExit):
        main(["train", "--algo-kwargs", "{not json"])
    assert "--algo-kwargs must be a JSON object" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["train", "--env-kwargs", "[1, 2]"])
    assert "--env-kwargs must be a JSON object" in capsys.readouterr().err


def test_a_known_wrapper_resolves_even_when_rl_zoo3_has_patched_it():
    pytest.importorskip("rl_zoo3")
    import rl_zoo3  # noqa: F401 - replaces gymnasium.wrappers.TimeLimit with its PatchedTimeLimit

    from sb3_hacl.save_util import _known_classes

    _known_classes.cache_clear()
    try:
        [(cls, _)] = resolve_wrappers([{"class": "gymnasium.wrappers:TimeLimit", "kwargs": {}}], trust=False)
        assert cls is gym.wrappers.TimeLimit
    finally:
        _known_classes.cache_clear()


def _all_moves(env):
    import numpy as np

    return np.ones(env.action_space.n, dtype=bool)


def test_maskable_ppo_serves_with_an_action_masker():
    pytest.importorskip("sb3_contrib")
    from sb3_contrib.common.wrappers import ActionMasker

    agent = _agent(algo="ppo_mask", env_wrappers=[(ActionMasker, {"action_mask_fn": _all_moves})])
    agent.learn(agent.seed_graph() + 200)
    assert type(agent.model).__name__ == "MaskablePPO" and agent.model.num_timesteps > 0
    agent.close()
