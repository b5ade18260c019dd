import os
import zipfile

import gymnasium as gym
import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, settings
from stable_baselines3.common.monitor import Monitor

from sb3_hacl import HACL, StateGraph
from sb3_hacl.config import HACLConfig
from sb3_hacl.envs import GridMazeEnv
from sb3_hacl.high_level import EXPLOIT, HighLevel
from sb3_hacl.presets import get_preset
from sb3_hacl.wrappers import AgentPositionWrapper, GraphRecorder, HACLOptionWrapper

# "ci" (the default) draws the same examples every run, so a landing never depends on a lucky draw;
# "dev" (HYPOTHESIS_PROFILE=dev) draws new ones each run, and more of them: run it to hunt for bugs
settings.register_profile("ci", max_examples=60, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("dev", max_examples=200, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

# One torch thread, as every training command here runs: the tests' networks are small, and two
# threads on two cores beside other work are far slower than one (SAC's updates by about 50x).
# The commands the tests start as subprocesses read it from OMP_NUM_THREADS: without it, a 30,000-step
# `sb3-hacl train` beside the other pytest worker took 115 s instead of 26 s.
torch.set_num_threads(1)
os.environ.setdefault("OMP_NUM_THREADS", "1")


@pytest.fixture
def by_hand():
    """``by_hand(policy, env, n_episodes, seed)``: see :func:`rollout_by_hand`."""
    return rollout_by_hand


def rollout_by_hand(policy, env, n_episodes, seed):
    """Returns and lengths of ``n_episodes`` greedy episodes stepped one by one, the option state carried by hand."""
    returns, lengths = [], []
    obs, _ = env.reset(seed=seed)
    for _ in range(n_episodes):
        state, total, steps, done = None, 0.0, 0, False
        while not done:
            action, state = policy.predict(obs, state, deterministic=True)
            obs, reward, terminated, truncated, _ = env.step(action)
            total, steps, done = total + float(reward), steps + 1, terminated or truncated
        returns.append(total)
        lengths.append(steps)
        obs, _ = env.reset()
    return returns, lengths


def zip_members(path):
    """Every member of a zip file (or stream), by name."""
    with zipfile.ZipFile(path) as archive:
        return {name: archive.read(name) for name in archive.namelist()}


def write_zip(path, members):
    """A zip file (or stream) holding ``members``; returns ``path``."""
    with zipfile.ZipFile(path, "w") as archive:
        for name, data in members.items():
            archive.writestr(name, data)
    return path


#: config changes that make a test run cheap: a few seeding walks, frequent syncs
FAST = {"seed_episodes": 10, "sync_interval": 32}


def tiny_ppo(n_envs=3):
    """PPO settings for smoke runs: 32 steps per env and one epoch over one full mini-batch (no truncated batch)."""
    return {"n_steps": 32, "batch_size": 32 * n_envs, "n_epochs": 1}


def small_hacl(*, env="HACL/Maze15-v0", algo="ppo", n_envs=3, vec_env="dummy", seed=0, **config_changes):
    """A cheap HACL run: the task's preset with one HC-explore env and :data:`FAST`, tiny executor settings."""
    config = get_preset("maze15" if "Maze" in env else "chain").replace(n_explore=1, **{**FAST, **config_changes})
    algo_kwargs = {"ppo": tiny_ppo(n_envs), "a2c": {"n_steps": 5}, "dqn": {"learning_starts": 200, "buffer_size": 5000}}[algo]
    return HACL(env, algo=algo, config=config, n_envs=n_envs, vec_env=vec_env, seed=seed, algo_kwargs=algo_kwargs)


CORRIDOR = """
#########
#S......#
#######G#
#########
"""


# --- a hand-made learner on a corridor (the option wrapper's and the conductors' tests) ---------
def corridor_learner(option_steps=40, n_explore=0, **overrides):
    """Macro-states at x = 1, 3, 5, 7 of the corridor's row 1 (delta 1), all of them targets."""
    fields = {"goal_encoding": "onehot", "observation_layout": "dict", **overrides}
    config = HACLConfig(
        delta=1.0,
        max_macros=16,
        max_targets=8,
        initial_targets=4,
        option_steps=option_steps,
        n_explore=n_explore,
        seed_episodes=0,
        **fields,
    )
    graph = StateGraph(1.0, max_macros=16)
    graph.update(np.array([[1.0, 1.0], [3.0, 1.0], [5.0, 1.0], [7.0, 1.0]]))
    learner = HighLevel(config, graph)
    learner.targets.targets = [0, 1, 2, 3]
    learner.targets.history = []
    learner.targets._record(graph, (0, 1, 2, 3), "initial", 0)
    return learner


def force_choice(learner, role, previous, slot):
    """Make the conductor choose `slot` from context `previous` (with certainty, up to 1e-40)."""
    conductor = learner.conductors[role]
    conductor.logits[:, previous, :] = -100.0
    conductor.logits[:, previous, slot] = 100.0


def corridor_env(learner, role=EXPLOIT):
    counter = StepCounter(GridMazeEnv(layout=CORRIDOR, max_episode_steps=30))
    monitored = Monitor(counter)
    env = HACLOptionWrapper(GraphRecorder(AgentPositionWrapper(monitored)), learner.config, role=role, learner=learner, seed=0)
    return env, counter, monitored


class StepCounter(gym.Wrapper):
    """Counts real resets and steps of the task env."""

    def __init__(self, env):
        super().__init__(env)
        self.resets, self.steps = 0, 0

    def reset(self, **kwargs):
        self.resets += 1
        return self.env.reset(**kwargs)

    def step(self, action):
        self.steps += 1
        return self.env.step(action)


def pytest_collection_modifyitems(config, items):
    """The learning checks (``-m slow``) train for long: they get hours, not the default suite's 10 minutes a test."""
    for item in items:
        if item.get_closest_marker("slow") is not None and item.get_closest_marker("timeout") is None:
            item.add_marker(pytest.mark.timeout(6 * 3600))
