"""
Exact optimality checks for the paper's tasks.

Both checks are exact rather than statistical: the chain check enumerates every situation a
policy can reach, the maze check exploits that the maze is deterministic.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Hashable
from dataclasses import dataclass
from typing import Any, Optional

import numpy as np

from sb3_hacl.envs.chain import HIGH_REWARD, LEFT, LOW_REWARD, RIGHT
from sb3_hacl.type_aliases import PolicyStep


def chain_optimal_return_infinite_horizon(n_states: int) -> float:
    """
    Expected undiscounted return of the optimal chain policy without a step limit.

    Going right from ``s1`` is a fair random walk; it reaches ``s_{N-1}`` before the absorbing
    ``s0`` with probability ``1/(N-1)`` (gambler's ruin). After a visit, walking left earns 10
    for sure; otherwise the walk is absorbed at ``s0`` with 0.01. For N = 17 this is
    ``10/16 + 0.01 * 15/16 = 0.634375``.

    :param n_states: number of chain states N (>= 3)
    """
    if n_states < 3:
        raise ValueError(f"n_states must be >= 3, got {n_states}")
    reach = 1.0 / (n_states - 1)
    return HIGH_REWARD * reach + LOW_REWARD * (1.0 - reach)


def chain_optimal_return(n_states: int, max_episode_steps: int) -> float:
    """
    Exact optimal expected return under the step limit, by backward induction over
    ``(steps left, state, visited)``. A truncated episode earns nothing.

    :param n_states: number of chain states N (>= 3)
    :param max_episode_steps: the env's step limit (>= 1)
    """
    if n_states < 3:
        raise ValueError(f"n_states must be >= 3, got {n_states}")
    if max_episode_steps < 1:
        raise ValueError(f"max_episode_steps must be >= 1, got {max_episode_steps}")
    top = n_states - 1
    # value[v, s]: optimal value with the remaining steps, visited flag v, in state s (s0 is terminal).
    value = np.zeros((2, n_states))
    states = np.arange(1, n_states)
    left_next = states - 1
    right_next = np.minimum(states + 1, top)
    for _ in range(max_episode_steps):
        new = np.zeros_like(value)
        for visited in (0, 1):
            q_left = _chain_backup(value, left_next, visited, top)
            q_right = 0.5 * _chain_backup(value, right_next, visited, top) + 0.5 * q_left
            new[visited, 1:] = np.maximum(q_left, q_right)
        value = new
    return float(value[0, 1])


def _chain_backup(value: np.ndarray, next_states: np.ndarray, visited: int, top: int) -> np.ndarray:
    """Reward plus continuation value of landing in ``next_states``."""
    now_visited = np.where(next_states == top, 1, visited)
    terminal = next_states == 0
    reward = np.where(terminal, np.where(now_visited == 1, HIGH_REWARD, LOW_REWARD), 0.0)
    return reward + np.where(terminal, 0.0, value[now_visited, next_states])


def chain_canonical_policy_return(n_states: int, max_episode_steps: int) -> float:
    """
    Exact expected return of "right until ``s_{N-1}`` is visited, then left" under the step limit,
    by propagating the state distribution forward.

    :param n_states: number of chain states N (>= 3)
    :param max_episode_steps: the env's step limit (>= 1)
    """
    top = n_states - 1
    dist = np.zeros((2, n_states))
    dist[0, 1] = 1.0
    expected = 0.0
    for _ in range(max_episode_steps):
        new = np.zeros_like(dist)
        # not visited: RIGHT
        for s in range(1, n_states):
            p = dist[0, s]
            if p == 0.0:
                continue
            up = min(s + 1, top)
            new[1 if up == top else 0, up] += 0.5 * p
            new[0, s - 1] += 0.5 * p
        # visited: LEFT
        new[1, :-1] += dist[1, 1:]
        expected += HIGH_REWARD * new[1, 0] + LOW_REWARD * new[0, 0]
        new[:, 0] = 0.0
        dist = new
    return expected


@dataclass(frozen=True)
class OptimalityResult:
    """Outcome of an exact optimality check.

    :param optimal: whether the policy is optimal
    :param n_situations: how many distinct situations were examined
    :param deviation: the chain's first situation in which the policy deviates, ``(state,
        visited_end, policy_state, action)`` (``None``: it never deviates, or a task checked by
        its episode length)
    :param length: a goal task's (maze, MiniGrid) greedy episode's steps to the goal, ``None`` when it
        never got there (and on the chain)
    """

    optimal: bool
    n_situations: int
    deviation: Optional[tuple[Any, ...]] = None
    length: Optional[int] = None

    def __bool__(self) -> bool:
        return self.optimal


def is_optimal_chain_policy(
    step_fn: PolicyStep,
    n_states: int = 17,
    initial_state: Hashable = None,
    max_situations: int = 1_000_000,
) -> OptimalityResult:
    """
    Decide exactly whether a deterministic policy is optimal on the stochastic chain.

    A policy is optimal iff in every situation it can reach it plays ``RIGHT`` while ``s_{N-1}``
    has not been visited and ``LEFT`` afterwards (any other action in a reachable situation
    strictly lowers the expected return). The check walks every reachable
    ``(state, visited, policy_state)`` breadth-first, following both outcomes of ``RIGHT``, so
    the answer is exact: no sampling, no statistical error. A reactive policy (one that ignores
    its state) is never optimal, since it must act differently in the same state before and
    after the visit.

    :param step_fn: ``step_fn(observation, policy_state) -> (action, next_policy_state)``
    :param n_states: number of chain states N
    :param initial_state: the policy state at the episode start
    :param max_situations: give up (``RuntimeError``) if more situations are reachable, e.g.
        when the policy state holds an unbounded counter
    """
    top = n_states - 1
    start = (1, False, initial_state)
    seen = {start}
    queue = deque([start])
    while queue:
        state, visited, policy_state = queue.popleft()
        action, next_policy_state = step_fn(state, policy_state)
        action = int(action)
        wanted = LEFT if visited else RIGHT
        if action != wanted:
            return OptimalityResult(False, len(seen), deviation=(state, visited, policy_state, action))
        successors = [state - 1]
        if action == RIGHT:
            successors.append(min(state + 1, top))
        for nxt in successors:
            if nxt == 0:
                continue
            situation = (nxt, visited or nxt == top, next_policy_state)
            if situation not in seen:
                if len(seen) >= max_situations:
                    raise RuntimeError(
                        f"more than max_situations={max_situations} reachable situations; is the policy state unbounded?"
                    )
                seen.add(situation)
                queue.append(situation)
    return OptimalityResult(True, len(seen))


def is_optimal_maze_policy(step_fn: PolicyStep, env: Any, initial_state: Hashable = None) -> OptimalityResult:
    """
    Decide exactly whether a deterministic policy walks a shortest path to the goal.

    The maze is deterministic, so one episode decides: the policy is optimal iff it reaches the
    goal in exactly ``env.unwrapped.shortest_path_length()`` steps.

    :param step_fn: ``step_fn(observation, policy_state) -> (action, next_policy_state)``
    :param env: a (possibly wrapped) :class:`~sb3_hacl.envs.maze.GridMazeEnv`
    :param initial_state: the policy state at the episode start
    """
    target = env.unwrapped.shortest_path_length()
    obs, _ = env.reset()
    policy_state = initial_state
    for step in range(1, target + 1):
        action, policy_state = step_fn(obs, policy_state)
        obs, _, terminated, truncated, _ = env.step(int(action))
        if terminated:
            return OptimalityResult(step == target, step, length=step)
        if truncated:
            break
    return OptimalityResult(False, target)


def sample_chain_policy(
    step_fn: Callable[[Any, Any], tuple[int, Any]],
    n_states: int = 17,
    episodes: int = 1000,
    max_episode_steps: int = 500,
    seed: int = 0,
    initial_state: Any = None,
) -> OptimalityResult:
    """
    A sampled optimality check on the chain, for policies whose state cannot be enumerated (an
    LSTM's): play ``episodes`` episodes of the real dynamics and require ``RIGHT`` before
    ``s_{N-1}`` is visited and ``LEFT`` after, at every step of every episode.

    It is weaker than :func:`is_optimal_chain_policy` (it can miss a deviation in a history it
    never samples), so it errs in the checked policy's favour.

    :param step_fn: ``step_fn(observation, policy_state) -> (action, next_policy_state)``; the
        state needs not be hashable
    :param n_states: number of chain states N
    :param episodes: episodes to sample
    :param max_episode_steps: the env's step limit (an episode cut there without a deviation is fine)
    :param seed: seed of the ``RIGHT`` outcomes
    :param initial_state: the policy state at the episode start
    """
    rng = np.random.default_rng(seed)
    top, checked = n_states - 1, 0
    for _ in range(episodes):
        state, visited, policy_state = 1, False, initial_state
        for _ in range(max_episode_steps):
            action, policy_state = step_fn(state, policy_state)
            checked += 1
            if int(action) != (LEFT if visited else RIGHT):
                return OptimalityResult(False, checked, deviation=(state, visited, None, int(action)))
            state = min(state + 1, top) if action == RIGHT and rng.random() < 0.5 else state - 1
            visited = visited or state == top
            if state == 0:
                break
    return OptimalityResult(True, checked)
