"""
Is the task solved? Exact optimality of a trained agent, the callback that records when (CLI and
benchmark alike), and SB3's ``evaluate_policy`` on real task episodes.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Optional, Union

import gymnasium as gym
import numpy as np
from stable_baselines3.common.evaluation import evaluate_policy

from sb3_hacl.agent import HierarchicalAgent
from sb3_hacl.callbacks import EveryNTimestepsOnGrid
from sb3_hacl.envs import make_task_env
from sb3_hacl.envs.adapter import adapter_for
from sb3_hacl.envs.optimality import OptimalityResult
from sb3_hacl.validation import check_float, check_int
from sb3_hacl.wrappers.evaluation import make_eval_env


def is_solved(policy: HierarchicalAgent, task_env: Any) -> Optional[OptimalityResult]:
    """
    Exact optimality of ``policy`` on ``task_env``, by its task family's check (the chain's and the
    mazes', :func:`~sb3_hacl.envs.native.exact_optimality`); ``None`` for a task without one.
    """
    adapter = adapter_for(task_env)
    if adapter is None or adapter.optimality is None:
        return None
    return adapter.optimality(policy.step_fn, task_env)  # type: ignore[no-any-return]


def evaluate_agent(
    policy: HierarchicalAgent,
    env_id: Union[str, Callable[[], gym.Env]],
    episodes: int,
    deterministic: bool = True,
    seed: int = 0,
    env_kwargs: Optional[dict[str, Any]] = None,
) -> dict[str, float]:
    """
    SB3's ``evaluate_policy`` on real task episodes (an env from :func:`~sb3_hacl.wrappers.evaluation.make_eval_env`);
    success is the task's ``info["is_success"]`` at episode end.

    :param policy: the trained agent
    :param env_id: the task's gymnasium id, or a factory of the task env (with your wrappers)
    :param episodes: episodes to run
    :param deterministic: greedy actions
    :param seed: seed of the first reset
    :param env_kwargs: keyword arguments of ``gym.make``
    :raises ValueError: if the env's observation or action space is not the agent's
    :return: ``episodes``, ``mean_return``, ``std_return``, ``success_rate`` (NaN if the task reports none), ``mean_length``
    """
    task = make_task_env(env_id, **(env_kwargs or {})) if isinstance(env_id, str) else env_id()
    where = env_id if isinstance(env_id, str) else (task.spec.id if task.spec is not None else "the env")
    try:
        policy.check_spaces(task.observation_space, task.action_space, where=where)
    except ValueError:
        task.close()
        raise
    env = make_eval_env(task)
    env.reset(seed=seed)
    successes: list[bool] = []

    def on_step(local_vars: dict[str, Any], _globals: dict[str, Any]) -> None:
        if local_vars["done"]:
            successes.append(bool(local_vars["info"].get("is_success", False)))

    returns, lengths = evaluate_policy(
        policy, env, n_eval_episodes=episodes, deterministic=deterministic, return_episode_rewards=True, callback=on_step
    )
    env.close()
    return {
        "episodes": episodes,
        "mean_return": float(np.mean(returns)),
        "std_return": float(np.std(returns)),
        "success_rate": float(np.mean(successes)) if successes else float("nan"),
        "mean_length": float(np.mean(lengths)),
    }


def evaluate_goal(
    policy: HierarchicalAgent,
    env_id: Union[str, Callable[[], gym.Env]],
    goal: Any,
    episodes: int,
    deterministic: bool = True,
    seed: int = 0,
    env_kwargs: Optional[dict[str, Any]] = None,
) -> dict[str, Any]:
    """
    Go anywhere: ``episodes`` episodes from the task's start, the policy heading for ``goal``
    (:meth:`HierarchicalAgent.predict` with ``goal=``). An episode succeeds when the agent gets
    within ``delta / 2`` of ``goal`` (on a grid with ``delta = sqrt 2``: its very cell), and stops
    there; otherwise it runs to the task's own end.

    :param goal: a position of the graph's dimension
    :param seed: seed of the first reset, and of torch's generator (an unstuck option samples)
    :return: ``episodes``, ``success_rate``, ``mean_steps`` (of the successes; NaN without one),
        ``goal``, and the nearest macro-state's ``macro_position`` and ``macro_distance``
    """
    import torch

    graph = policy.learner.graph
    dim = int(graph.position_dim or 0)
    point = np.asarray(goal, dtype=float).reshape(-1)
    if point.shape != (dim,) or not np.all(np.isfinite(point)):
        raise ValueError(f"goal must be a finite position of dimension {dim} (the agent's graph), got {goal!r}")
    check_int("episodes", episodes, minimum=1)
    task = make_task_env(env_id, **(env_kwargs or {})) if isinstance(env_id, str) else env_id()
    env = make_eval_env(task, monitor=False)
    radius = policy.config.delta / 2
    torch.manual_seed(seed)
    steps_to_goal: list[int] = []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        state, steps, done = None, 0, False
        while True:
            offset = np.asarray(obs["agent_position"], dtype=float) - point
            if float(offset @ offset) <= radius**2:
                steps_to_goal.append(steps)
                break
            if done:
                break
            action, state = policy.predict(obs, state, deterministic=deterministic, goal=point)
            obs, _, terminated, truncated, _ = env.step(action)
            steps += 1
            done = terminated or truncated
    env.close()
    macro = int(graph.nearest(point[None])[0][0])
    macro_position = graph.position_of(macro)
    return {
        "episodes": episodes,
        "goal": point.tolist(),
        "success_rate": len(steps_to_goal) / episodes,
        "mean_steps": float(np.mean(steps_to_goal)) if steps_to_goal else float("nan"),
        "macro_position": macro_position.tolist(),
        "macro_distance": float(np.linalg.norm(macro_position - point)),
    }


class SolveChecks(EveryNTimestepsOnGrid):
    """
    Every ``check_freq`` timesteps (``model.num_timesteps``, over all envs, at the first step at or
    past each multiple): is the greedy policy exactly optimal? The one solved check of the CLI and
    the benchmark.

    With ``stays_solved`` (the default), a run is solved at frames ``F`` only if it is optimal at a
    check at ``F`` *and* at the first check after a further ``max(confirm_frames,
    confirm_fraction * F)`` frames; a solve lost by then is recorded in :attr:`lost`, and the next
    optimal check becomes the new candidate. Without it (the reproduction grid's first-optimal
    rule), the first optimal check is the solve.

    :param check: ``check() -> {"optimal": bool, ...}`` or ``None`` (nothing to check yet); a
        ``"solved"`` entry, where there is one, is what counts instead (MiniGrid's tasks are
        solved by reaching the goal, the benchmark's ``solves_by_goal``)
    :param frames_of: the run's frames so far (every environment step, seeding included)
    :param check_freq: timesteps between checks
    :param stays_solved: apply the stays-solved rule
    :param confirm_frames: least frames between a solve and its confirmation
    :param confirm_fraction: ... or this fraction of the frames at the solve, if more
    :param stop_on_solve: stop training once solved (after the confirmation, with ``stays_solved``)
    """

    def __init__(
        self,
        check: Callable[[], Optional[dict[str, Any]]],
        frames_of: Callable[[], int],
        check_freq: int,
        stays_solved: bool = True,
        confirm_frames: int = 200_000,
        confirm_fraction: float = 0.5,
        stop_on_solve: bool = True,
    ) -> None:
        super().__init__(check_int("check_freq", check_freq, minimum=1))
        self.check, self.frames_of = check, frames_of
        self.check_freq = check_freq
        self.stays_solved, self.stop_on_solve = bool(stays_solved), bool(stop_on_solve)
        self.confirm_frames = check_int("confirm_frames", confirm_frames, minimum=0)
        self.confirm_fraction = check_float("confirm_fraction", confirm_fraction, minimum=0.0)
        self.curve: list[dict[str, Any]] = []
        self.first_optimal: Optional[int] = None
        self.candidate: Optional[int] = None
        self.confirm_at: Optional[int] = None
        self.solved_at: Optional[int] = None
        self.confirmed_at: Optional[int] = None
        self.lost: list[int] = []

    @property
    def pending(self) -> bool:
        """A solve waits for its confirmation."""
        return self.candidate is not None and self.solved_at is None

    @property
    def checks(self) -> list[tuple[int, bool]]:
        """``(frames, optimal)`` of every check so far."""
        return [(int(point["frames"]), bool(point.get("solved", point["optimal"]))) for point in self.curve]

    def _on_event(self) -> bool:
        point = self.check()
        if point is None:
            return True
        frames = self.frames_of()
        point["frames"] = frames
        self.curve.append(point)
        return self._record(bool(point.get("solved", point["optimal"])), frames)

    def _record(self, optimal: bool, frames: int) -> bool:
        """Apply the rule to one check; returns whether training goes on."""
        if optimal and self.first_optimal is None:
            self.first_optimal = frames
        if not self.stays_solved:
            if optimal and self.solved_at is None:
                self.solved_at = self.confirmed_at = frames
            return not (optimal and self.stop_on_solve)
        if self.pending and frames >= self.confirm_at:  # type: ignore[operator]
            if optimal:
                self.solved_at, self.confirmed_at = self.candidate, frames
                return not self.stop_on_solve
            self.lost.append(self.candidate)  # type: ignore[arg-type]
            self.candidate = self.confirm_at = None
        elif optimal and self.candidate is None and self.solved_at is None:
            self.candidate = frames
            self.confirm_at = frames + max(self.confirm_frames, round(self.confirm_fraction * frames))
        return True

    def state_dict(self) -> dict[str, Any]:
        """What a checkpoint keeps of the checks (JSON-able)."""
        fields = ("curve", "first_optimal", "candidate", "confirm_at", "solved_at", "confirmed_at", "lost")
        return {"next": self.next_trigger, **{name: getattr(self, name) for name in fields}}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` (or the older ``{"solved_at", "checks"}`` of CLI checkpoints)."""
        if "curve" not in state:
            state = {
                "solved_at": state.get("solved_at"),
                "curve": [{"frames": f, "optimal": o} for f, o in state.get("checks", [])],
            }
        for name in ("first_optimal", "candidate", "confirm_at", "solved_at", "confirmed_at"):
            setattr(self, name, state.get(name))
        self.curve = [dict(point) for point in state.get("curve", [])]
        self.lost = [int(frames) for frames in state.get("lost", [])]
        if "next" in state:
            self.last_time_trigger = int(state["next"]) - self.n_steps


class SolvedCallback(SolveChecks):
    """
    :class:`SolveChecks` for a HACL run: HC-exploit plus the executor, checked exactly (chain,
    mazes; other tasks are not checked), frames counted with the graph seeding; logs ``hacl/optimal``.

    :param hacl_callback: the run's :class:`~sb3_hacl.callbacks.HACLCallback` (for the learner)
    :param task_env: a task env to evaluate on (not a training env)
    :param check_freq: timesteps (over all envs) between checks
    :param stop_on_solve: stop ``learn`` once solved
    :param rule: ``"stays-solved"`` (the default) or ``"first-optimal"``
    """

    def __init__(
        self,
        hacl_callback: Any,
        task_env: Any,
        check_freq: int = 12_000,
        stop_on_solve: bool = True,
        rule: str = "stays-solved",
    ) -> None:
        if rule not in ("stays-solved", "first-optimal"):
            raise ValueError(f"rule must be 'stays-solved' or 'first-optimal', got {rule!r}")
        super().__init__(
            self._check_hacl,
            lambda: int(hacl_callback.frames),
            check_freq,
            rule == "stays-solved",
            stop_on_solve=stop_on_solve,
        )
        self.hacl_callback = hacl_callback
        self.task_env = task_env

    def _check_hacl(self) -> Optional[dict[str, Any]]:
        learner = self.hacl_callback.learner
        if not learner.ready:
            return None
        policy = HierarchicalAgent(self.model, learner, task_observation_space=self.task_env.observation_space)
        result = is_solved(policy, self.task_env)
        if result is None:
            return None
        self.logger.record("hacl/optimal", float(result.optimal))
        if result.optimal and self.first_optimal is None and self.verbose:
            print(f"HACL: optimal policy at {self.hacl_callback.frames} frames")
        return {"optimal": bool(result.optimal)}
