"""Is the task solved? Exact optimality of a trained agent, and a callback that records when."""

from __future__ import annotations

from typing import Any, Optional

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from sb3_hacl.envs import GridMazeEnv, StochasticChainEnv, is_optimal_chain_policy, is_optimal_maze_policy
from sb3_hacl.envs.optimality import OptimalityResult
from sb3_hacl.policy import HierarchicalPolicy
from sb3_hacl.validation import check_int


def is_solved(policy: HierarchicalPolicy, task_env: Any) -> Optional[OptimalityResult]:
    """
    Exact optimality of ``policy`` on the chain or a maze (``None`` for other tasks).

    The chain check walks every situation the deterministic agent can reach (its state is the
    option: previous subgoal, subgoal, steps); the maze check walks the one deterministic episode.
    """
    unwrapped = task_env.unwrapped
    if isinstance(unwrapped, StochasticChainEnv):

        def chain_obs(state: int) -> dict[str, Any]:
            return {"observation": state, "agent_position": np.array([float(state)])}

        return is_optimal_chain_policy(policy.step_fn(chain_obs), n_states=unwrapped.n_states)
    if isinstance(unwrapped, GridMazeEnv):

        def maze_obs(obs: Any) -> dict[str, Any]:
            return {"observation": obs, "agent_position": unwrapped.agent_position()}

        return is_optimal_maze_policy(policy.step_fn(maze_obs), task_env)
    return None


class SolvedCallback(BaseCallback):
    """
    Every ``check_freq`` steps, test whether HC-exploit plus the executor is optimal; record the
    frames (graph seeding included) at the first success, and optionally stop training there.

    :param hacl_callback: the run's :class:`~sb3_hacl.callbacks.HACLCallback` (for the learner)
    :param task_env: a task env to evaluate on (not a training env)
    :param check_freq: steps between checks
    :param stop_on_solve: stop ``learn`` at the first success
    """

    def __init__(self, hacl_callback: Any, task_env: Any, check_freq: int = 10_000, stop_on_solve: bool = True) -> None:
        super().__init__()
        self.hacl_callback = hacl_callback
        self.task_env = task_env
        self.check_freq = check_int("check_freq", check_freq, minimum=1)
        self.stop_on_solve = stop_on_solve
        self.solved_at: Optional[int] = None
        self.checks: list[tuple[int, bool]] = []

    def _on_step(self) -> bool:
        if self.n_calls % self.check_freq != 0 or not self.hacl_callback.learner.ready:
            return True
        policy = HierarchicalPolicy(
            self.model, self.hacl_callback.learner, task_observation_space=self.task_env.observation_space
        )
        result = is_solved(policy, self.task_env)
        if result is None:
            return True
        frames = self.hacl_callback.frames
        self.checks.append((frames, result.optimal))
        self.logger.record("hacl/optimal", float(result.optimal))
        if result.optimal and self.solved_at is None:
            self.solved_at = frames
            if self.verbose:
                print(f"HACL: optimal policy at {frames} frames")
        return not (result.optimal and self.stop_on_solve)
