"""
One benchmark cell: a (task, method, seed) run until the exactly optimal policy or the budget,
with its learning curve, written as one JSON file.
"""

from __future__ import annotations

import json
import os
import platform
import time
from dataclasses import asdict, dataclass
from typing import Any, Optional

import gymnasium as gym
import numpy as np
from stable_baselines3 import A2C, DQN, PPO
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env

import sb3_hacl
from sb3_hacl.config import apply_ablation, get_preset
from sb3_hacl.envs import GridMazeEnv, StochasticChainEnv, is_optimal_chain_policy, is_optimal_maze_policy
from sb3_hacl.evaluation import is_solved
from sb3_hacl.hacl import EXECUTOR_DEFAULTS, HACL
from sb3_hacl.io_utils import atomic_write_text
from sb3_hacl.policy import HierarchicalPolicy

#: task name -> (gymnasium id, our preset, the paper's preset)
TASKS = {
    "chain": ("HACL/StochasticChain-v0", "chain", "chain-paper"),
    "maze15": ("HACL/Maze15-v0", "maze15", "maze15-paper"),
    "maze20": ("HACL/Maze20-v0", "maze20", "maze20-paper"),
}
#: method -> what it runs; HACL methods use PPO as the executor
HACL_METHODS = ("hacl", "hacl-paper", "hacl-noabs", "hacl-no2hl", "hacl-nocl", "hacl-random")
FLAT_METHODS = ("ppo", "a2c", "dqn")
METHODS = HACL_METHODS + FLAT_METHODS
_FLAT_CLASSES: dict[str, type[BaseAlgorithm]] = {"ppo": PPO, "a2c": A2C, "dqn": DQN}
CELL_FORMAT = "sb3-hacl/bench-cell"


@dataclass(frozen=True)
class Cell:
    """
    :param task: a key of :data:`TASKS`
    :param method: a value of :data:`METHODS`
    :param seed: the run's seed
    :param budget: frames (environment steps, graph seeding included)
    :param check_freq: executor steps (over all envs) between optimality checks
    :param n_envs: parallel envs
    """

    task: str
    method: str
    seed: int
    budget: int
    check_freq: int = 12_000
    n_envs: int = 6

    def __post_init__(self) -> None:
        if self.task not in TASKS:
            raise ValueError(f"task must be one of {sorted(TASKS)}, got {self.task!r}")
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {list(METHODS)}, got {self.method!r}")
        for name in ("budget", "check_freq", "n_envs"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 1:
                raise ValueError(f"{name} must be a positive integer, got {getattr(self, name)!r}")

    @property
    def name(self) -> str:
        return f"{self.task}/{self.method}/seed{self.seed}"

    def path(self, out: str) -> str:
        return os.path.join(out, self.task, self.method, f"seed{self.seed}.json")


def load_cell_result(path: str) -> Optional[dict[str, Any]]:
    """A finished cell's result, or ``None`` if it is missing or unreadable (then it is rerun)."""
    try:
        with open(path) as stream:
            result = json.load(stream)
    except (OSError, json.JSONDecodeError):
        return None
    return result if isinstance(result, dict) and result.get("format") == CELL_FORMAT else None


class _Checks(BaseCallback):
    """Every ``check_every`` executor steps: is the policy exactly optimal, and its greedy return."""

    def __init__(self, check, frames_of, check_every: int, stop_on_solve: bool = True) -> None:
        super().__init__()
        self.check, self.frames_of, self.check_every, self.stop_on_solve = check, frames_of, check_every, stop_on_solve
        self.curve: list[dict[str, Any]] = []
        self.solved_at: Optional[int] = None
        self._next = check_every

    def _on_step(self) -> bool:
        if self.num_timesteps < self._next:
            return True
        self._next += self.check_every
        point = self.check()
        if point is None:
            return True
        point["frames"] = self.frames_of()
        self.curve.append(point)
        if point["optimal"] and self.solved_at is None:
            self.solved_at = point["frames"]
        return not (point["optimal"] and self.stop_on_solve)


def _greedy_return(step, env: gym.Env, episodes: int = 5, seed: int = 0) -> float:
    returns = []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        state, total, done = None, 0.0, False
        while not done:
            action, state = step(obs, state)
            obs, reward, terminated, truncated, _ = env.step(action)
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    return float(np.mean(returns))


def _hacl_config(cell: Cell, out: str):
    _, ours, paper = TASKS[cell.task]
    if cell.method == "hacl-paper":
        return get_preset(paper)
    config = get_preset(ours)
    if cell.method in ("hacl-noabs", "hacl-no2hl", "hacl-random"):
        return apply_ablation(config, cell.method.removeprefix("hacl-"))
    if cell.method == "hacl-nocl":
        source = nocl_source(out, cell.task)
        if source is None:
            raise RuntimeError(f"{cell.name}: HACL-NoCL needs a finished 'hacl' cell of {cell.task} for its graph")
        graph_path, targets = source
        return config.replace(fixed_graph=graph_path, fixed_targets=tuple(targets))
    return config


def nocl_source(out: str, task: str) -> Optional[tuple[str, list[int]]]:
    """
    HACL*: the run whose graph and final targets HACL-NoCL takes (the paper's "one HACL trial with
    a good graph"): among the finished ``hacl`` cells of ``task``, a solved one first, then the
    fewest macro-states, then the lowest seed; ``None`` while none has finished.
    """
    folder = os.path.join(out, task, "hacl")
    if not os.path.isdir(folder):
        return None
    candidates = []
    for name in sorted(os.listdir(folder)):
        result = load_cell_result(os.path.join(folder, name)) if name.endswith(".json") else None
        if result is not None:
            key = (result["frames_to_solve"] is None, result["final"]["n_macros"], result["seed"])
            candidates.append((key, os.path.join(folder, result["graph_file"]), result["final"]["targets"]))
    if not candidates:
        return None
    _, graph_path, targets = min(candidates, key=lambda candidate: candidate[0])
    return graph_path, targets


def run_cell(cell: Cell, out: str) -> dict[str, Any]:
    """Run one cell and write its JSON (atomically) under ``out``; returns the result."""
    import torch

    torch.set_num_threads(1)
    env_id = TASKS[cell.task][0]
    start = time.time()
    task_env = gym.make(env_id)
    extra: dict[str, Any] = {}
    if cell.method in HACL_METHODS:
        config = _hacl_config(cell, out)
        agent = HACL(env_id, algo="ppo", config=config, n_envs=cell.n_envs, seed=cell.seed)
        task_space = task_env.observation_space

        def check_hacl() -> Optional[dict[str, Any]]:
            if not agent.learner.ready:
                return None
            policy = HierarchicalPolicy(agent.model, agent.learner, task_observation_space=task_space)
            result = is_solved(policy, task_env)
            assert result is not None
            point: dict[str, Any] = {"optimal": bool(result.optimal), "n_macros": agent.learner.graph.n_macros}
            point["n_targets"] = len(agent.learner.targets)
            return point

        checks = _Checks(check_hacl, lambda: agent.frames, cell.check_freq)
        agent.learn(cell.budget, callback=checks)
        frames, model = agent.frames, agent.model
        graph_file = os.path.basename(cell.path(out)).replace(".json", ".graph.npz")
        os.makedirs(os.path.dirname(cell.path(out)), exist_ok=True)
        agent.learner.graph.save(os.path.join(os.path.dirname(cell.path(out)), graph_file))
        final = {
            "n_macros": agent.learner.graph.n_macros,
            "targets": list(agent.learner.targets.targets),
            "stage": agent.learner.targets.stage,
            "seed_frames": agent.learner.seed_frames,
        }
        extra = {"config": config.to_dict(), "graph_file": graph_file}
        final_policy = HierarchicalPolicy(model, agent.learner, task_observation_space=task_space)
        final_step = final_policy.step_fn(_eval_obs_fn(task_env))
        greedy = _greedy_return(final_step, task_env)
        agent.close()
    else:
        algo = _FLAT_CLASSES[cell.method]
        model = algo(
            "MlpPolicy",
            make_vec_env(env_id, n_envs=cell.n_envs, seed=cell.seed),
            seed=cell.seed,
            verbose=0,
            **EXECUTOR_DEFAULTS[cell.method],
        )

        def check_flat() -> dict[str, Any]:
            return {"optimal": flat_is_optimal(model, task_env)}

        checks = _Checks(check_flat, lambda: int(model.num_timesteps), cell.check_freq)
        model.learn(cell.budget, callback=checks)
        frames = int(model.num_timesteps)
        final = {}
        greedy = _greedy_return(lambda obs, state: (int(model.predict(obs, deterministic=True)[0]), None), task_env)
        model.get_env().close()  # type: ignore[union-attr]
    seeds_flag = "--flat-seeds" if cell.method in FLAT_METHODS else "--seeds"
    budget_flag = "--flat-budget" if cell.method in FLAT_METHODS else "--budget"
    result = {
        "format": CELL_FORMAT,
        "command": f"sb3-hacl bench run --tasks {cell.task} --methods {cell.method} {seeds_flag} {cell.seed} "
        f"{budget_flag} {cell.budget} --check-freq {cell.check_freq}",
        **asdict(cell),
        "env_id": env_id,
        "frames_to_solve": checks.solved_at,
        "frames": frames,
        "wall_seconds": round(time.time() - start, 1),
        "optimal_at_end": bool(checks.curve[-1]["optimal"]) if checks.curve else False,
        "final_greedy_return": greedy,
        "final": final,
        "curve": checks.curve,
        "machine": machine_description(),
        "versions": _versions(),
        "date": time.strftime("%Y-%m-%d %H:%M"),
        **extra,
    }
    os.makedirs(os.path.dirname(cell.path(out)), exist_ok=True)
    atomic_write_text(cell.path(out), json.dumps(result, indent=1) + "\n")
    return result


def flat_is_optimal(model: BaseAlgorithm, task_env: gym.Env) -> bool:
    """The plain SB3 agent's greedy policy, checked exactly like HACL's."""

    def step(obs: Any, state: Any) -> tuple[int, Any]:
        return int(model.predict(obs, deterministic=True)[0]), None

    unwrapped = task_env.unwrapped
    if isinstance(unwrapped, StochasticChainEnv):
        return is_optimal_chain_policy(step, n_states=unwrapped.n_states).optimal
    if isinstance(unwrapped, GridMazeEnv):
        return is_optimal_maze_policy(step, task_env).optimal
    raise ValueError(f"no optimality check for {type(unwrapped).__name__}")


def _eval_obs_fn(task_env: gym.Env):
    def to_observation(obs: Any) -> dict[str, Any]:
        return {"observation": obs, "agent_position": task_env.unwrapped.agent_position()}  # type: ignore[attr-defined]

    return to_observation


def machine_description() -> str:
    """What a result file says about the machine that produced it."""
    return f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"


def _versions() -> dict[str, str]:
    import gymnasium
    import stable_baselines3
    import torch

    return {
        "sb3_hacl": sb3_hacl.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "gymnasium": gymnasium.__version__,
        "torch": torch.__version__,
        "numpy": np.__version__,
    }
