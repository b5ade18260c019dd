import gymnasium as gym
import numpy as np
import pytest

import sb3_hacl  # noqa: F401
from sb3_hacl.envs import (
    StochasticChainEnv,
    chain_canonical_policy_return,
    chain_optimal_return,
    chain_optimal_return_infinite_horizon,
    is_optimal_chain_policy,
    is_optimal_maze_policy,
)
from sb3_hacl.envs.chain import LEFT, RIGHT


def canonical(n_states):
    """Right until the end was seen (remembered in the policy state), then left."""

    def step(obs, seen_end):
        seen_end = bool(seen_end) or obs == n_states - 1
        return (LEFT if seen_end else RIGHT), seen_end

    return step


def test_exact_optimal_return_figures():
    assert chain_optimal_return_infinite_horizon(17) == pytest.approx(10 / 16 + 0.01 * 15 / 16, abs=1e-15)
    assert chain_optimal_return_infinite_horizon(17) == pytest.approx(0.634375)
    optimum = chain_optimal_return(17, 500)
    canonical_value = chain_canonical_policy_return(17, 500)
    # the 500-step limit costs ~1e-4; near the limit, going left for 0.01 beats the long walk,
    # so the canonical policy is 2e-7 short of the finite-horizon optimum
    assert 0.634270 < canonical_value < optimum < 0.634375
    assert optimum - canonical_value < 1e-6
    # with a generous limit everything agrees with the closed form
    assert chain_optimal_return(6, 2000) == pytest.approx(chain_optimal_return_infinite_horizon(6), abs=1e-12)
    assert chain_canonical_policy_return(6, 2000) == pytest.approx(chain_optimal_return_infinite_horizon(6), abs=1e-12)


def test_optimal_return_matches_simulation():
    env = StochasticChainEnv(n_states=17)
    env.reset(seed=123)
    step = canonical(17)
    episodes = 60_000
    returns = np.empty(episodes)
    for i in range(episodes):
        obs, _ = env.reset()
        state, total, done = False, 0.0, False
        while not done:
            action, state = step(obs, state)
            obs, reward, terminated, truncated, _ = env.step(action)
            total += reward
            done = terminated or truncated
        returns[i] = total
    exact = chain_canonical_policy_return(17, 500)
    standard_error = returns.std() / np.sqrt(episodes)
    assert abs(returns.mean() - exact) < 4 * standard_error
    # the check is sharp: any bias above 0.1 (e.g. a wrong right-move probability) fails it
    assert 4 * standard_error < 0.05
    assert np.mean(returns == 10.0) == pytest.approx(1 / 16, abs=4 * np.sqrt(1 / 16 * 15 / 16 / episodes))


def test_canonical_policy_is_optimal():
    result = is_optimal_chain_policy(canonical(17), n_states=17, initial_state=False)
    assert result.optimal and bool(result)
    assert result.n_situations == 2 * 16 - 1  # states 1..16 unvisited and 1..16 visited, minus (16, unvisited)


@pytest.mark.parametrize(
    "policy",
    [
        lambda obs, s: (RIGHT, s),  # never comes back
        lambda obs, s: (LEFT, s),  # the 0.01 policy flat RL converges to
        lambda obs, s: (RIGHT if obs < 16 else LEFT, s),  # reactive: goes right again after the visit
    ],
)
def test_reactive_policies_are_not_optimal(policy):
    result = is_optimal_chain_policy(policy, n_states=17)
    assert not result.optimal
    assert result.deviation is not None


def test_turning_back_one_state_early_is_not_optimal():
    def early(obs, seen):
        seen = bool(seen) or obs >= 15
        return (LEFT if seen else RIGHT), seen

    result = is_optimal_chain_policy(early, n_states=17, initial_state=False)
    assert not result.optimal
    state, visited, _, action = result.deviation
    assert (state, visited, action) == (15, False, LEFT)


def test_option_style_policy_state_is_explored_exhaustively():
    # A policy whose state is (subgoal, steps in option): bounded, so the check terminates.
    def option_policy(obs, state):
        subgoal, steps = state
        if subgoal == 16 and obs == 16:
            subgoal, steps = 0, 0
        steps = 0 if steps >= 5 else steps + 1
        return (RIGHT if subgoal == 16 else LEFT), (subgoal, steps)

    assert is_optimal_chain_policy(option_policy, n_states=17, initial_state=(16, 0)).optimal


def test_the_sampled_check_passes_the_optimal_policy_and_catches_a_rare_deviation():
    from sb3_hacl.envs.optimality import sample_chain_policy

    # an unhashable, unbounded state (a list of the history), as an LSTM's would be
    def optimal(obs, history):
        history = [*(history or []), obs]
        return (LEFT if 16 in history else RIGHT), history

    assert sample_chain_policy(optimal, n_states=17, episodes=300).optimal

    def slips_late(obs, history):  # errs only deep in a long walk right: 1 episode in many reaches it
        history = [*(history or []), obs]
        action = LEFT if 16 in history else RIGHT
        return (LEFT if len(history) > 60 and 16 not in history else action), history

    result = sample_chain_policy(slips_late, n_states=17, episodes=1000)
    assert not result.optimal and result.deviation[1] is False and result.deviation[3] == LEFT


def test_unbounded_policy_state_is_reported():
    with pytest.raises(RuntimeError, match="max_situations"):
        step = canonical(17)
        counting = lambda obs, state: (step(obs, state[0])[0], (step(obs, state[0])[1], state[1] + 1))  # noqa: E731
        is_optimal_chain_policy(counting, n_states=17, initial_state=(False, 0), max_situations=1000)


def shortest_path_policy(env):
    layout = env.unwrapped.layout
    to_goal = layout.distances_from(layout.goal)
    moves = [(-1, 0), (1, 0), (0, -1), (0, 1)]
    width = layout.walls.shape[1]

    def step(obs, state):
        r, c = divmod(int(obs), width)
        best = min(
            range(4),
            key=lambda a: (
                to_goal[r + moves[a][0], c + moves[a][1]] if to_goal[r + moves[a][0], c + moves[a][1]] >= 0 else 10**9
            ),
        )
        return best, state

    return step


@pytest.mark.parametrize("env_id", ["HACL/Maze15-v0", "HACL/Maze20-v0"])
def test_maze_shortest_path_policy_is_optimal_and_a_detour_is_not(env_id):
    env = gym.make(env_id)
    result = is_optimal_maze_policy(shortest_path_policy(env), env)
    assert result.optimal and result.length == env.unwrapped.shortest_path_length()
    greedy = shortest_path_policy(env)

    def detour(obs, bumped):
        if not bumped:
            return 0, True  # one wasted step into a wall (UP from the start)
        return greedy(obs, None)[0], True

    assert not is_optimal_maze_policy(detour, env, initial_state=False).optimal
    assert not is_optimal_maze_policy(lambda obs, s: (0, s), env).optimal  # never arrives
