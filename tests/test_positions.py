import gymnasium as gym
import numpy as np
import pytest

import sb3_hacl  # noqa: F401
from sb3_hacl.envs.minigrid import minigrid_position
from sb3_hacl.envs.montezuma import MONTEZUMA_ROOMS, montezuma_global_position, montezuma_position
from sb3_hacl.envs.native import native_position
from sb3_hacl.positions import resolve_position_fn


def test_native_positions_of_the_paper_tasks():
    chain = gym.make("HACL/StochasticChain-v0")
    chain.reset(seed=0)
    assert resolve_position_fn(chain) is native_position
    assert native_position(chain).tolist() == [1.0]
    maze = gym.make("HACL/Maze15-v0")
    maze.reset(seed=0)
    layout = maze.unwrapped.layout
    assert native_position(maze).tolist() == [float(layout.start[1]), float(layout.start[0])]


def test_minigrid_position_is_agent_pos():
    minigrid = pytest.importorskip("minigrid")
    gym.register_envs(minigrid)
    env = gym.make("MiniGrid-Empty-5x5-v0")
    env.reset(seed=0)
    assert resolve_position_fn(env) is minigrid_position
    before = minigrid_position(env)
    assert before.tolist() == [*map(float, env.unwrapped.agent_pos), 0.0]  # x, y, nothing carried
    env.step(env.unwrapped.actions.forward)
    assert minigrid_position(env).tolist() == [*map(float, env.unwrapped.agent_pos), 0.0]
    assert np.abs(minigrid_position(env) - before).sum() == 1.0  # Empty-5x5 starts facing a free cell


def test_montezuma_rooms_form_the_level_one_pyramid_and_are_far_apart():
    assert sorted(MONTEZUMA_ROOMS) == list(range(24))
    assert MONTEZUMA_ROOMS[1] == (4, 0) and MONTEZUMA_ROOMS[5] == (4, 1)  # room 5 lies below room 1
    assert [MONTEZUMA_ROOMS[r][1] for r in (0, 3, 8, 15)] == [0, 1, 2, 3]
    corners = [(x, y) for x in (0, 255) for y in (0, 255)]
    closest = min(
        np.linalg.norm(montezuma_global_position(a, *pa) - montezuma_global_position(b, *pb))
        for a in range(24)
        for b in range(a + 1, 24)
        for pa in corners
        for pb in corners
    )
    assert closest >= 144
    with pytest.raises(ValueError, match="room 30"):
        montezuma_global_position(30, 0, 0)


@pytest.fixture(scope="module")
def montezuma():
    ale_py = pytest.importorskip("ale_py")
    gym.register_envs(ale_py)
    env = gym.make("ALE/MontezumaRevenge-v5", repeat_action_probability=0.0, frameskip=4)
    yield env
    env.close()


def test_montezuma_position_from_ram(montezuma):
    montezuma.reset(seed=0)
    assert resolve_position_fn(montezuma) is montezuma_position
    for _ in range(10):  # let the start animation settle
        montezuma.step(0)
    ram = montezuma.unwrapped.ale.getRAM()
    assert ram[3] == 1  # the first room
    start = montezuma_position(montezuma)
    assert start.tolist() == montezuma_global_position(1, int(ram[42]), int(ram[43])).tolist()
    meanings = montezuma.unwrapped.get_action_meanings()
    for _ in range(5):
        montezuma.step(meanings.index("RIGHT"))
    moved = montezuma_position(montezuma)
    assert moved[0] > start[0]  # moving right increases x


def test_unknown_envs_need_an_explicit_position_fn():
    env = gym.make("CartPole-v1")
    with pytest.raises(ValueError, match="position_fn"):
        resolve_position_fn(env)
    custom = lambda e: np.zeros(2)  # noqa: E731
    assert resolve_position_fn(env, custom) is custom
    assert resolve_position_fn(env, "minigrid") is minigrid_position
    with pytest.raises(ValueError, match="position_fn"):
        resolve_position_fn(env, "gps")
