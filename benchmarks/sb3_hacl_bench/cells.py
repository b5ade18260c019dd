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
from stable_baselines3.common.callbacks import BaseCallback

import sb3_hacl
from sb3_hacl.agent import HierarchicalAgent
from sb3_hacl.config import apply_ablation
from sb3_hacl.envs import adapter_for
from sb3_hacl.evaluation import SolveChecks, is_solved
from sb3_hacl.hacl import HACL
from sb3_hacl.io_utils import atomic_write_text
from sb3_hacl.presets import get_preset
from sb3_hacl_bench.methods import BASELINE_METHODS, MethodRun, check_point, make_baseline_run, make_flat_run
from sb3_hacl_bench.tasks import TASKS, task_supports

#: method -> what it runs; HACL methods use PPO as the executor, but those of :data:`CONTINUOUS_EXECUTORS`
HACL_METHODS = (
    "hacl",
    "hacl-auto",
    "hacl-paper",
    "hacl-noabs",
    "hacl-no2hl",
    "hacl-nocl",
    "hacl-random",
    "hacl-plan",
    "hacl-explore",
    "hacl-warm",
    "hacl-warm-map",
    "hacl-warm-graph",
    "hacl-sac",
    "hacl-sac-her",
    "hacl-tqc",
)
#: the methods on the graph-planner preset (the warm starts' variants of hacl-plan)
PLANNER_METHODS = ("hacl-plan", "hacl-warm", "hacl-warm-map", "hacl-warm-graph")
#: frames the source agent of ``hacl-warm`` trains on its own task before the transfer (not counted)
WARM_SOURCE_FRAMES = 400_000
FLAT_METHODS = ("ppo", "a2c", "dqn", "sac")
METHODS = HACL_METHODS + FLAT_METHODS + BASELINE_METHODS
CELL_FORMAT = "sb3-hacl/bench-cell"
#: how a run counts as solved (see :class:`SolveChecks`); the committed reproduction grid used the first
RULES = ("first-optimal", "stays-solved")
#: HACL's methods for continuous actions -> their executor: SAC, SAC relabelling its subgoals
#: through HER, and sb3-contrib's TQC (every one with ``EXECUTOR_DEFAULTS``' continuous settings)
CONTINUOUS_EXECUTORS = {"hacl-sac": "sac", "hacl-sac-her": "sac", "hacl-tqc": "tqc"}
#: the methods of the reproduction grid (run under the first-optimal rule, in folders named by the method)
REPRODUCTION_METHODS = (
    *(m for m in HACL_METHODS if m not in (*PLANNER_METHODS, "hacl-auto", "hacl-explore", *CONTINUOUS_EXECUTORS)),
    "ppo",
    "a2c",
    "dqn",
)


def native_rule(method: str) -> str:
    """The rule a method's plain folder holds: the reproduction grid's first-optimal one, else stays-solved."""
    return "first-optimal" if method in REPRODUCTION_METHODS else "stays-solved"


@dataclass(frozen=True)
class Cell:
    """
    :param task: a key of :data:`~sb3_hacl_bench.tasks.TASKS`
    :param method: a value of :data:`METHODS`
    :param seed: the run's seed
    :param budget: frames (environment steps, graph seeding included)
    :param check_freq: executor steps (over all envs) between optimality checks
    :param n_envs: parallel envs
    :param rule: a value of :data:`RULES`
    :param params: a baseline's settings over its defaults, as ``((name, value), ...)`` (the sweeps);
        a cell with params has its own folder, ``method@name=value,...``
    """

    task: str
    method: str
    seed: int
    budget: int
    check_freq: int = 12_000
    n_envs: int = 6
    rule: str = "stays-solved"
    params: tuple[tuple[str, Any], ...] = ()

    def __post_init__(self) -> None:
        if self.task not in TASKS:
            raise ValueError(f"task must be one of {sorted(TASKS)}, got {self.task!r}")
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {list(METHODS)}, got {self.method!r}")
        unsupported = task_supports(self.task, self.method)
        if unsupported is not None:
            raise ValueError(unsupported)
        for name in ("budget", "check_freq", "n_envs"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 1:
                raise ValueError(f"{name} must be a positive integer, got {getattr(self, name)!r}")
        if self.rule not in RULES:
            raise ValueError(f"rule must be one of {RULES}, got {self.rule!r}")
        if self.params and self.method not in BASELINE_METHODS:
            raise ValueError(f"params are for the baselines {list(BASELINE_METHODS)}, not {self.method!r}")

    @property
    def folder(self) -> str:
        """
        The method's folder name: the method, with its params if any (``@name=value,...``), and
        the rule if it is not the method's native one (``~stays-solved``: a reproduction method
        run under the comparison's rule).
        """
        folder = self.method
        if self.params:
            folder += "@" + ",".join(f"{name}={value}" for name, value in self.params)
        if self.rule != native_rule(self.method):
            folder += "~" + self.rule
        return folder

    @property
    def name(self) -> str:
        return f"{self.task}/{self.folder}/seed{self.seed}"

    def path(self, out: str) -> str:
        return os.path.join(out, self.task, self.folder, f"seed{self.seed}.json")


def load_cell_result(path: str) -> Optional[dict[str, Any]]:
    """A finished cell's result, or ``None`` if it is missing or unreadable (then it is rerun)."""
    try:
        with open(path) as stream:
            result = json.load(stream)
    except (OSError, json.JSONDecodeError):
        return None
    return result if isinstance(result, dict) and result.get("format") == CELL_FORMAT else None


def _greedy_return(step, env: gym.Env, episodes: int = 5, seed: int = 0) -> float:
    """Mean task return of the greedy policy (``info["task_reward"]`` where a view changed the reward)."""
    returns = []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        state, total, done = None, 0.0, False
        while not done:
            action, state = step(obs, state)
            obs, reward, terminated, truncated, info = env.step(action)
            total += float(info.get("task_reward", reward))
            done = terminated or truncated
        returns.append(total)
    return float(np.mean(returns))


def _hacl_config(cell: Cell, out: str):
    task = TASKS[cell.task]
    if cell.method == "hacl-auto":
        return "auto"  # chosen from the env (sb3_hacl.auto): no preset
    if cell.method == "hacl-paper":
        return get_preset(task.paper_preset)  # type: ignore[arg-type]
    if cell.method in PLANNER_METHODS:
        return get_preset(f"{task.preset}-plan")
    if cell.method == "hacl-explore":
        return get_preset(f"{task.preset}-explore")
    if cell.method == "hacl-sac-her":
        return get_preset(f"{task.preset}-her")
    config = get_preset(task.preset)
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


class HACLRun(MethodRun):
    """HACL (PPO executor): frames include the graph seeding; the check is HC-exploit plus the executor."""

    def __init__(self, agent: HACL, task_env: gym.Env, source: Optional[dict[str, Any]] = None) -> None:
        super().__init__(agent.model)
        self.agent, self.task_space = agent, task_env.observation_space
        self._eval_obs = _eval_obs_fn(task_env)
        self.source = source

    @property
    def frames(self) -> int:
        return self.agent.frames

    def learn(self, total_frames: int, callback: BaseCallback) -> None:
        self.agent.learn(total_frames, callback=callback)

    def _policy(self) -> HierarchicalAgent:
        return HierarchicalAgent(self.agent.model, self.agent.learner, task_observation_space=self.task_space)

    def step_fn(self):
        return self._policy().step_fn(self._eval_obs)

    def check(self, task_env: gym.Env) -> Optional[dict[str, Any]]:
        if not self.agent.learner.ready:
            return None
        result = is_solved(self._policy(), task_env)
        assert result is not None
        point = check_point(result, task_env)
        point["n_macros"] = self.agent.learner.graph.n_macros
        point["n_targets"] = len(self.agent.learner.targets)
        return point

    def final(self) -> dict[str, Any]:
        learner = self.agent.learner
        return {
            "n_macros": learner.graph.n_macros,
            "targets": list(learner.targets.targets),
            "stage": learner.targets.stage,
            # HC-explore's attempts at each target and its successes over the run
            "tallies": {str(target): list(tally) for target, tally in sorted(learner.targets.tallies.items())},
            "seed_frames": learner.seed_frames,
            **({} if self.source is None else {"source": self.source}),
        }

    def close(self) -> None:
        self.agent.close()


def warm_source(cell: Cell, config: Any) -> tuple[HierarchicalAgent, dict[str, Any]]:
    """
    ``hacl-warm``'s source: HACL with the same preset and seed trained :data:`WARM_SOURCE_FRAMES`
    frames on the cell task's source task; its agent, and what it was (not counted in the cell's frames).
    """
    source_task = TASKS[TASKS[cell.task].source]  # type: ignore[index]
    source = HACL(
        source_task.env_id,
        algo="ppo",
        config=config,
        n_envs=cell.n_envs,
        seed=cell.seed,
        env_kwargs=source_task.env_kwargs or None,
    )
    source.learn(WARM_SOURCE_FRAMES)
    policy = source.policy()
    result = is_solved(policy, gym.make(source_task.env_id, **source_task.env_kwargs))
    info = {
        "task": TASKS[cell.task].source,
        "frames": source.frames,
        "optimal_at_end": None if result is None else bool(result.optimal),
        "n_macros": source.learner.graph.n_macros,
    }
    source.env.close()
    return policy, info


def make_run(cell: Cell, out: str, task_env: gym.Env) -> MethodRun:
    """The cell's method, built for its task and seed."""
    task = TASKS[cell.task]
    env_id, kwargs = task.env_id, task.env_kwargs
    if cell.method in HACL_METHODS:
        config = _hacl_config(cell, out)
        source = warm_source(cell, config) if cell.method.startswith("hacl-warm") else None
        algo = CONTINUOUS_EXECUTORS.get(cell.method, "ppo")
        algo_kwargs = _her_executor() if cell.method == "hacl-sac-her" else None
        agent = HACL(
            env_id,
            algo=algo,
            config=config,
            n_envs=cell.n_envs,
            seed=cell.seed,
            env_kwargs=kwargs or None,
            algo_kwargs=algo_kwargs,
        )
        if source is not None:
            method = cell.method
            keep_executor = method != "hacl-warm-graph"
            agent.transfer_from(source[0], keep_curriculum=method == "hacl-warm", keep_executor=keep_executor)
        return HACLRun(agent, task_env, None if source is None else source[1])
    if cell.method in FLAT_METHODS:
        return make_flat_run(cell.method, env_id, cell.n_envs, cell.seed, kwargs)
    return make_baseline_run(cell.method, env_id, cell.n_envs, cell.seed, dict(cell.params), kwargs)


def _her_executor() -> dict[str, Any]:
    """``hacl-sac-her``'s executor: SAC's defaults with ``HerReplayBuffer`` over the subgoals (as ``sac-her``'s)."""
    from sb3_hacl_bench.methods import BASELINE_DEFAULTS, her_replay_kwargs

    return her_replay_kwargs(BASELINE_DEFAULTS["sac-her"]["n_sampled_goal"])


def run_cell(cell: Cell, out: str) -> dict[str, Any]:
    """
    Run one cell and write its JSON (atomically) under ``out``; returns the result. Under the
    stays-solved rule a solve found near the budget is confirmed past it (the budget bounds the
    first solve, not the confirmation check).
    """
    import torch

    torch.set_num_threads(1)
    start = time.time()
    task_env = gym.make(TASKS[cell.task].env_id, **TASKS[cell.task].env_kwargs)
    run = make_run(cell, out, task_env)
    progress = progress_path(cell, out)
    os.makedirs(os.path.dirname(progress), exist_ok=True)
    if os.path.exists(progress):
        os.remove(progress)  # a crashed attempt's: the rerun starts from scratch

    def check() -> Optional[dict[str, Any]]:
        point = run.check(task_env)
        if point is not None:
            with open(progress, "a") as stream:
                stream.write(json.dumps({"frames": run.frames, "wall_seconds": round(time.time() - start, 1), **point}) + "\n")
        return point

    checks = SolveChecks(check, lambda: run.frames, cell.check_freq, cell.rule == "stays-solved")
    run.learn(cell.budget, checks)
    while checks.pending:
        before = run.frames
        run.learn(checks.confirm_at + cell.check_freq + cell.n_envs, checks)  # type: ignore[operator]
        if run.frames == before:
            break
    extra: dict[str, Any] = {}
    if isinstance(run, HACLRun):
        graph_file = os.path.basename(cell.path(out)).replace(".json", ".graph.npz")
        os.makedirs(os.path.dirname(cell.path(out)), exist_ok=True)
        run.agent.learner.graph.save(os.path.join(os.path.dirname(cell.path(out)), graph_file))
        extra = {"config": run.agent.config.to_dict(), "graph_file": graph_file}
        if run.agent.auto_record is not None:
            extra["auto"] = run.agent.auto_record
    check_env = run.check_env(task_env)
    greedy = _greedy_return(run.step_fn(), check_env)
    final, frames = run.final(), run.frames
    run.close()
    flat = cell.method in FLAT_METHODS
    command = (
        f"sb3-hacl bench run --tasks {cell.task} --methods {cell.method} {'--flat-seeds' if flat else '--seeds'} "
        f"{cell.seed} {'--flat-budget' if flat else '--budget'} {cell.budget} --check-freq {cell.check_freq}"
    )
    if cell.rule != "stays-solved":
        command += f" --rule {cell.rule}"
    command += "".join(f" --param {name}={value}" for name, value in cell.params)
    result = {
        "format": CELL_FORMAT,
        "command": command,
        **asdict(cell),
        "params": dict(cell.params),
        "env_id": TASKS[cell.task].env_id,
        "frames_to_solve": checks.solved_at,
        "first_optimal": checks.first_optimal,
        "confirmed_at": checks.confirmed_at,
        "lost_solves": checks.lost,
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
    if os.path.exists(progress):
        os.remove(progress)
    return result


def progress_path(cell: Cell, out: str) -> str:
    """
    Where a running cell appends each check as one JSON line (frames, wall seconds and the check),
    to follow a long run; removed once the cell's result is written.
    """
    return cell.path(out).replace(".json", ".progress.jsonl")


def _eval_obs_fn(task_env: gym.Env):
    adapter = adapter_for(task_env)
    assert adapter is not None, "a benchmark task belongs to a task family"

    def to_observation(obs: Any) -> dict[str, Any]:
        return {"observation": obs, "agent_position": adapter.position(task_env)}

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
