import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import sb3_hacl
from sb3_hacl.envs import REGISTRATIONS, GridMazeEnv, StochasticChainEnv, generate_maze, load_shipped_layout, parse_layout
from sb3_hacl.envs.chain import LEFT, RIGHT
from sb3_hacl.envs.maze import DOWN, UP
from sb3_hacl.envs.maze import RIGHT as MAZE_RIGHT
from sb3_hacl.envs.maze_layout import SHIPPED, find_shipped_seed

SMALL_MAZE = """
#######
#S..#G#
#.#.#.#
#.#...#
#######
"""


@pytest.mark.parametrize("env_id", sorted(REGISTRATIONS))
def test_registered_tasks_pass_both_env_checkers(env_id):
    env = gym.make(env_id, render_mode="rgb_array")
    gym_check_env(env.unwrapped)
    sb3_check_env(gym.make(env_id), warn=True, skip_render_check=True)


@pytest.mark.parametrize("env_id", sorted(REGISTRATIONS))
def test_the_step_limit_is_the_specs_time_limit_and_gym_make_can_change_it(env_id):
    limit = REGISTRATIONS[env_id][1]["max_episode_steps"]
    env = gym.make(env_id)
    assert env.spec.max_episode_steps == limit and isinstance(env, gym.wrappers.TimeLimit)
    assert env.unwrapped.max_episode_steps is None  # one limit, not two
    longer = gym.make(env_id, max_episode_steps=limit + 7)  # past the default: not cut at the default
    assert longer.spec.max_episode_steps == limit + 7
    if not isinstance(longer.unwrapped, GridMazeEnv):
        return  # the chain ends at s0 whatever the policy: no episode runs into its limit for sure
    longer.reset(seed=0)
    steps, done = 0, False
    while not done:
        _, _, terminated, truncated, _ = longer.step(0)  # UP / LEFT: never reaches a goal
        steps, done = steps + 1, terminated or truncated
    assert (steps, truncated, terminated) == (limit + 7, True, False)


def test_a_directly_built_task_keeps_its_own_limit_and_refuses_a_bad_one():
    env = GridMazeEnv(max_episode_steps=3)
    env.reset(seed=0)
    assert [env.step(0)[3] for _ in range(3)] == [False, False, True]
    with pytest.raises(ValueError, match="max_episode_steps must be None or an integer >= 1, got 0"):
        GridMazeEnv(max_episode_steps=0)


@pytest.mark.parametrize(
    "kwargs", [{"layout": SMALL_MAZE}, {"observation_mode": "xy"}, {"layout": "maze20", "observation_mode": "xy"}]
)
def test_maze_variants_pass_both_env_checkers(kwargs):
    gym_check_env(GridMazeEnv(render_mode="rgb_array", **kwargs))
    sb3_check_env(GridMazeEnv(**kwargs), warn=True)


def test_short_chain_passes_checkers():
    gym_check_env(StochasticChainEnv(n_states=5, render_mode="rgb_array"))
    sb3_check_env(StochasticChainEnv(n_states=5))


# --- chain --------------------------------------------------------------------------------------
def test_chain_left_is_deterministic_and_ends_with_the_small_reward():
    env = StochasticChainEnv()
    obs, _ = env.reset(seed=0)
    assert obs == 1
    obs, reward, terminated, truncated, _ = env.step(LEFT)
    assert (obs, reward, terminated, truncated) == (0, 0.01, True, False)


def test_chain_right_moves_right_half_the_time():
    env = StochasticChainEnv(n_states=17)
    env.reset(seed=0)
    moves = []
    for _ in range(4000):
        env.reset()
        env._state = 8  # middle of the chain, far from both ends
        obs, *_ = env.step(RIGHT)
        moves.append(obs - 8)
    moves = np.array(moves)
    assert set(moves.tolist()) == {-1, 1}
    assert abs(np.mean(moves == 1) - 0.5) < 0.035  # > 4 standard errors


def test_chain_rightmost_blocks_right_and_pays_ten_after_a_visit():
    env = StochasticChainEnv(n_states=4)
    env.reset(seed=1)
    env._state = 2
    while env.state != 3:
        env.step(RIGHT)
        if env.state == 0:
            env.reset()
            env._state = 2
    assert env.visited_end
    for _ in range(50):
        obs, *_ = env.step(RIGHT)
        if obs != 3:
            break
    assert obs == 2  # never beyond the end
    total, done = 0.0, False
    while not done:
        _, reward, done, _, info = env.step(LEFT)
        total += reward
    assert total == 10.0 and info["is_success"]


def test_chain_step_limit_truncates_without_reward():
    env = StochasticChainEnv(n_states=5, max_episode_steps=3)
    env.reset(seed=0)
    env._state = 4
    env._visited_end = True
    results = [env.step(RIGHT) for _ in range(3)]
    assert [r[3] for r in results] == [False, False, True] or any(r[2] for r in results)
    assert all(r[1] == 0 for r in results if not r[2])


@pytest.mark.parametrize("kwargs", [{"n_states": 2}, {"max_episode_steps": 0}, {"render_mode": "human"}])
def test_chain_bad_kwargs(kwargs):
    with pytest.raises(ValueError):
        StochasticChainEnv(**kwargs)


# --- mazes --------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_shipped_layouts_are_the_generator_output_for_the_stated_seed(name):
    seed, generated = find_shipped_seed(name)
    shipped = load_shipped_layout(name)
    assert np.array_equal(shipped.walls, generated.walls)
    assert (shipped.start, shipped.goal) == (generated.start, generated.goal)
    assert (
        f"seed={seed}" in (sb3_hacl.envs.maze_layout.resources.files("sb3_hacl.envs") / "layouts" / f"{name}.txt").read_text()
    )
    size, low, high = SHIPPED[name]
    assert shipped.shape == (size, size)
    assert low <= shipped.shortest_path_length() <= high


def test_stated_path_lengths():
    assert gym.make("HACL/Maze15-v0").unwrapped.shortest_path_length() == 73
    assert gym.make("HACL/Maze20-v0").unwrapped.shortest_path_length() == 97


def test_generator_is_deterministic_and_mazes_are_connected():
    a, b = generate_maze(15, 3), generate_maze(15, 3)
    assert np.array_equal(a.walls, b.walls)
    dist = a.distances_from(a.start)
    assert np.all(dist[~a.walls] >= 0)  # every free cell reachable


def test_maze_wall_bump_does_nothing_and_reward_only_at_goal():
    env = GridMazeEnv(layout=SMALL_MAZE)
    obs, _ = env.reset(seed=0)
    assert env.agent_position().tolist() == [1.0, 1.0]
    obs2, reward, terminated, _truncated, _ = env.step(UP)  # into the outer wall
    assert obs2 == obs and reward == 0 and not terminated
    path = [MAZE_RIGHT, MAZE_RIGHT, DOWN, DOWN, MAZE_RIGHT, MAZE_RIGHT, UP, UP]
    assert env.step(path[0])[0] != obs
    rewards = [env.step(a)[1] for a in path[1:-1]]
    assert rewards == [0.0] * 6
    _, reward, terminated, _, info = env.step(UP)
    assert reward == 1.0 and terminated and info["is_success"]
    assert env.shortest_path_length() == 8


def test_maze_observation_modes_are_positions_only():
    index_env = GridMazeEnv(layout=SMALL_MAZE)
    xy_env = GridMazeEnv(layout=SMALL_MAZE, observation_mode="xy")
    assert index_env.reset()[0] == 1 * 7 + 1
    assert xy_env.reset()[0].tolist() == [1.0, 1.0]
    xy_env.step(DOWN)
    assert xy_env.step(DOWN)[0].tolist() == [1.0, 3.0]  # (x, y) = (column, row)


def test_maze_step_limit_truncates():
    env = GridMazeEnv(layout=SMALL_MAZE, max_episode_steps=2)
    env.reset()
    assert env.step(UP)[3] is False
    assert env.step(UP)[3] is True


def test_maze_render_shows_the_agent():
    env = GridMazeEnv(layout=SMALL_MAZE, render_mode="rgb_array", cell_pixels=4)
    env.reset()
    frame = env.render()
    assert frame.shape == (5 * 4, 7 * 4, 3) and frame.dtype == np.uint8
    assert tuple(frame[1 * 4 + 1, 1 * 4 + 1]) == (220, 30, 30)  # agent on the start cell
    env.step(DOWN)
    frame = env.render()
    assert tuple(frame[2 * 4 + 1, 1 * 4 + 1]) == (220, 30, 30)
    assert tuple(frame[0, 0]) == (40, 40, 40)
    assert GridMazeEnv(layout=SMALL_MAZE).render() is None


def test_custom_layout_through_gym_make():
    env = gym.make("HACL/Maze15-v0", layout=SMALL_MAZE)
    assert env.unwrapped.shortest_path_length() == 8


def test_layout_without_outer_wall_keeps_the_agent_inside():
    env = GridMazeEnv(layout="S.G\n")
    env.reset()
    assert env.step(UP)[0] == 0 and env.step(2)[0] == 0


@pytest.mark.parametrize(
    "text, match",
    [
        ("", "empty"),
        ("#S#\n#G##\n", "same length"),
        ("#S.x\n#..G\n", "unknown character"),
        ("#S..\n#..S\n", "exactly one S and one G"),
        ("S#G\n", "cannot be reached"),
    ],
)
def test_bad_layouts_are_rejected(text, match):
    with pytest.raises(ValueError, match=match):
        parse_layout(text)


def test_bad_maze_kwargs():
    with pytest.raises(ValueError, match="layout"):
        GridMazeEnv(layout="maze99")
    with pytest.raises(ValueError, match="observation_mode"):
        GridMazeEnv(observation_mode="pixels")
    with pytest.raises(TypeError, match="layout"):
        GridMazeEnv(layout=3)


def test_position_adjacency_is_the_free_step_graph():
    env = GridMazeEnv(layout=SMALL_MAZE)
    positions, pairs = env.position_adjacency()
    walls = env.layout.walls
    assert len(positions) == int((~walls).sum())
    for a, b in pairs:
        assert np.abs(positions[a] - positions[b]).sum() == 1
    # every free step appears once
    expected = sum(
        1
        for r in range(walls.shape[0])
        for c in range(walls.shape[1])
        for dr, dc in ((1, 0), (0, 1))
        if not walls[r, c] and r + dr < walls.shape[0] and c + dc < walls.shape[1] and not walls[r + dr, c + dc]
    )
    assert len(pairs) == expected
