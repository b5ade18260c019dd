"""The count bonus: beta / sqrt(n(cell)), exact, with counts shared by every env of the run."""

import math

import numpy as np
import pytest
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv

import sb3_hacl  # noqa: F401  (registers the tasks)
from sb3_hacl.envs.maze import DOWN, LEFT, RIGHT, UP
from sb3_hacl.exploration import VecCountBonus, make_count_bonus_env, position_cell

# Maze15's start is the top-left free cell (1, 1): UP and LEFT bump into the outer wall.


def test_the_bonus_is_beta_over_the_root_of_the_visit_count():
    venv = make_count_bonus_env("HACL/Maze15-v0", n_envs=1, beta=0.3, seed=0)
    venv.reset()
    bonuses = []
    for _ in range(5):  # bump into the wall: the same cell, visit after visit
        _, reward, _, _ = venv.step(np.array([UP]))
        bonuses.append(float(reward[0]))
    assert bonuses == pytest.approx([0.3 / math.sqrt(n) for n in range(1, 6)], rel=1e-6)
    _, reward, _, _ = venv.step(np.array([RIGHT]))  # a new cell: the first visit again
    assert float(reward[0]) == pytest.approx(0.3, rel=1e-6)
    assert venv.count_of([1.0, 1.0]) == 5 and venv.n_cells == 2
    venv.close()


def test_counts_are_shared_across_subprocess_workers():
    venv = make_count_bonus_env("HACL/Maze15-v0", n_envs=2, beta=1.0, seed=0, vec_env="subproc")
    try:
        venv.reset()
        _, reward, _, _ = venv.step(np.array([LEFT, LEFT]))  # both workers stay on the start cell
        # one count for the run: the first worker's visit is the first, the second worker's the second
        assert reward.tolist() == pytest.approx([1.0, 1.0 / math.sqrt(2)], rel=1e-6)
        _, reward, _, _ = venv.step(np.array([UP, RIGHT]))
        assert reward.tolist() == pytest.approx([1.0 / math.sqrt(3), 1.0], rel=1e-6)
        assert venv.count_of([1.0, 1.0]) == 3 and venv.count_of([2.0, 1.0]) == 1
    finally:
        venv.close()


def test_the_extrinsic_return_stays_in_the_monitor():
    venv = make_count_bonus_env("HACL/StochasticChain-v0", n_envs=2, beta=0.5, seed=0)
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, seed=0)
    model.learn(256)
    returns = [info["r"] for info in model.ep_info_buffer]
    assert returns and set(returns) <= {0.01, 10.0, 0.0}  # the chain's own returns, no bonus in them


def test_cells_round_positions_down():
    assert position_cell([2.9, -0.1], 1.0) == (2, -1)
    assert position_cell([5.0, 9.99], 5.0) == (1, 1)


def test_bad_parameters_and_missing_positions_are_refused_by_name():
    venv = make_count_bonus_env("HACL/Maze15-v0", n_envs=1, seed=0)
    with pytest.raises(ValueError, match="beta"):
        VecCountBonus(venv, beta=0.0)
    with pytest.raises(ValueError, match="cell_size"):
        VecCountBonus(venv, cell_size=-1.0)
    with pytest.raises(ValueError, match="vec_env"):
        make_count_bonus_env("HACL/Maze15-v0", vec_env="ray")
    import gymnasium as gym

    bare = VecCountBonus(DummyVecEnv([lambda: gym.make("HACL/Maze15-v0")]))
    bare.reset()
    with pytest.raises(ValueError, match="AgentPositionWrapper"):
        bare.step(np.array([DOWN]))


def test_the_counts_are_saved_and_restored_and_refused_under_other_settings():
    import json

    venv = make_count_bonus_env("HACL/Maze15-v0", n_envs=2, beta=0.1, seed=0)
    venv.reset()
    for _ in range(5):
        venv.step(np.array([RIGHT, DOWN]))
    state = json.loads(json.dumps(venv.state_dict()))  # JSON all the way
    again = make_count_bonus_env("HACL/Maze15-v0", n_envs=2, beta=0.1, seed=0)
    again.load_state_dict(state)
    assert again.counts == venv.counts and again.n_cells == venv.n_cells > 1
    other = make_count_bonus_env("HACL/Maze15-v0", n_envs=2, beta=0.3, seed=0)
    with pytest.raises(ValueError, match=r"beta=0\.1"):
        other.load_state_dict(state)
