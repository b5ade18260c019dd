"""Montezuma's Revenge: RAM positions, the screen calibration, life-loss clipping and the key points."""

import gymnasium as gym
import numpy as np
import pytest

ale_py = pytest.importorskip("ale_py")
gym.register_envs(ale_py)

from stable_baselines3.common.monitor import Monitor  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv  # noqa: E402

from sb3_hacl.envs.montezuma import (  # noqa: E402
    FLOOR_Y,
    KEY_BIT,
    KEYPOINTS_KEY,
    LifeLossEndsEpisode,
    MontezumaKeyPoints,
    agent_pixel_box,
    global_to_room,
    montezuma_global_position,
    montezuma_position,
)
from sb3_hacl.wrappers import TRAJECTORY_KEY, AgentPositionWrapper, GraphRecorder  # noqa: E402

NOOP, RIGHT, LEFT = 0, 3, 4


def small_montezuma_agent(n_steps):
    from sb3_hacl import HACL
    from sb3_hacl.presets import get_preset

    config = get_preset("montezuma").replace(seed_episodes=10, n_explore=1)
    return HACL(
        "ALE/MontezumaRevenge-v5",
        config=config,
        n_envs=2,
        vec_env="dummy",
        seed=0,
        env_kwargs={"repeat_action_probability": 0.0},
        algo_kwargs={"n_steps": n_steps, "batch_size": 64, "n_epochs": 1},
    )


def make_mr(frameskip=4):
    return gym.make("ALE/MontezumaRevenge-v5", repeat_action_probability=0.0, frameskip=frameskip)


def ram(env):
    return env.unwrapped.ale.getRAM()


def test_moving_right_increases_x_and_leaving_room_1_changes_the_room():
    env = make_mr()
    env.reset(seed=0)
    for _ in range(10):
        env.step(NOOP)
    start = ram(env)
    assert (start[3], start[42]) == (1, 77)
    env.step(RIGHT)
    env.step(RIGHT)
    assert ram(env)[42] > start[42]
    position = montezuma_position(env)
    assert np.array_equal(position, montezuma_global_position(1, int(ram(env)[42]), int(ram(env)[43])))
    ale = env.unwrapped.ale
    ale.setRAM(3, 0)  # into room 0 (the left neighbour): the position jumps by a room pitch
    assert montezuma_position(env)[0] < position[0] - 144


def test_screen_calibration_of_panama_joe():
    env = make_mr(frameskip=1)
    env.reset(seed=0)
    for _ in range(60):
        env.step(NOOP)
    ale = env.unwrapped.ale
    base = ale.cloneState()

    def frame(x, y):
        ale.restoreState(base)
        ale.setRAM(42, x)
        ale.setRAM(43, y)
        env.step(NOOP)
        return ale.getScreenRGB().copy()

    away = frame(20, 100)
    for x, y in [(77, 235), (97, 215), (120, FLOOR_Y)]:
        changed = np.any(frame(x, y) != away, axis=2)
        changed[:45] = False  # the score and inventory band
        rows, columns = np.nonzero(changed)
        assert (columns.min(), rows.min(), columns.max(), rows.max()) == agent_pixel_box(x, y)


def test_global_to_room_inverts_the_global_position():
    for room, x, y in [(1, 77, 235), (0, 3, 148), (21, 250, 10)]:
        assert global_to_room(montezuma_global_position(room, x, y)) == (room, x, y)
    assert global_to_room(np.array([-500.0, 0.0])) is None


def test_a_lost_life_ends_the_episode_and_the_clip_drops_the_dead_positions():
    env = GraphRecorder(AgentPositionWrapper(LifeLossEndsEpisode(Monitor(make_mr()))), clip_length=30, chunk_size=10_000)
    env.reset(seed=0)
    for _ in range(10):
        env.step(NOOP)
    steps, info, terminated = 10, {}, False
    while not terminated:  # walk right off the ledge: a fatal fall
        _, _, terminated, truncated, info = env.step(RIGHT)
        steps += 1
        assert steps < 400 and not truncated
    positions, clip = info[TRAJECTORY_KEY]
    assert clip == 30 and len(positions) == steps + 1  # the recorder reports all, the graph drops 30
    # the episode ended when Joe reappeared at the respawn point, a jump the clip drops
    assert np.abs(positions[-1] - positions[-2]).sum() > 15
    lives = env.unwrapped.ale.lives()
    _, reset_info = env.reset()  # the game goes on (one life fewer) from the respawn point, without a step
    assert env.unwrapped.ale.lives() == lives and not info.get("episode")
    assert np.array_equal(reset_info["agent_position"], positions[-1])
    env.reset(seed=0)  # a seed restarts the game
    assert env.unwrapped.ale.lives() == 6


class FakeALE:
    def __init__(self):
        self.ram = np.zeros(128, dtype=np.uint8)
        self.ram[3], self.ram[42], self.ram[43] = 1, 77, 235

    def getRAM(self):
        return self.ram

    def lives(self):
        return int(self.ram[58]) + 1


class ScriptedMontezuma(gym.Env):
    """Replays (ram changes, reward) steps through a fake ALE."""

    observation_space = gym.spaces.Discrete(1)
    action_space = gym.spaces.Discrete(1)

    def __init__(self, script):
        self.ale, self.script = FakeALE(), script

    def reset(self, seed=None, options=None):
        self.ale, self.index = FakeALE(), 0
        return 0, {}

    def step(self, action):
        changes, reward = self.script[self.index]
        for address, value in changes.items():
            self.ale.ram[address] = value
        self.index += 1
        return 0, reward, self.index == len(self.script), False, {}


def test_key_points_of_a_scripted_game():
    script = [({43: FLOOR_Y, 42: 20}, 0.0), ({42: 22}, 0.0)]  # walking on the floor, alive: down the ladders
    script += [({65: KEY_BIT}, 100.0), ({65: 0}, 300.0), ({3: 5}, 0.0), ({}, 100.0)]
    env = MontezumaKeyPoints(ScriptedMontezuma(script))
    env.reset()
    info = {}
    for _ in script:
        _, _, _, _, info = env.step(0)
    assert info[KEYPOINTS_KEY] == {"ladders": True, "key": True, "door": True, "sword": True, "rooms": 2}
    # standing still on the floor (1 pixel is not a walk); room 1's +100 is the key, not the sword
    short = MontezumaKeyPoints(ScriptedMontezuma([({43: FLOOR_Y, 42: 20}, 0.0), ({42: 21}, 0.0), ({}, 0.0), ({}, 100.0)]))
    short.reset()
    for _ in range(4):
        _, _, _, _, info = short.step(0)
    assert info[KEYPOINTS_KEY] == {"ladders": False, "key": False, "door": False, "sword": False, "rooms": 1}
    # fatal falls to the floor, as the game plays them (tests/test_montezuma.py's random games):
    # Joe lies still for 13 steps, the life lost on landing or only at the respawn on top
    lost_on_landing = [({58: 5}, 0.0), ({43: FLOOR_Y, 42: 37, 58: 4}, 0.0)] + [({}, 0.0)] * 12 + [({43: 235}, 0.0)]
    lost_at_respawn = [({58: 5}, 0.0), ({43: FLOOR_Y, 42: 37}, 0.0)] + [({}, 0.0)] * 12 + [({43: 235, 58: 4}, 0.0)]
    # a death on the floor voids the visit, even if the body is then moved (x changes while dead)
    moved_after_death = [({43: FLOOR_Y, 42: 37, 58: 5}, 0.0), ({58: 4}, 0.0), ({42: 40}, 0.0)]
    for fall in (lost_on_landing, lost_at_respawn, moved_after_death):
        fallen = MontezumaKeyPoints(ScriptedMontezuma(fall))
        fallen.reset()
        for _ in fall:
            _, _, _, _, info = fallen.step(0)
        assert info[KEYPOINTS_KEY]["ladders"] is False


def test_a_real_fatal_fall_to_the_floor_is_not_down_the_ladders_but_walking_there_is():
    def placed(x, y):
        env = LifeLossEndsEpisode(MontezumaKeyPoints(make_mr()))
        env.reset(seed=0)
        for _ in range(3):
            env.step(NOOP)
        env.unwrapped.ale.setRAM(42, x)
        env.unwrapped.ale.setRAM(43, y)
        return env

    fall = placed(40, 192)  # on the left of the middle level: walking left drops Joe to the floor
    ys, terminated, steps = [], False, 0
    while not terminated:
        _, _, terminated, _, _ = fall.step(LEFT)
        ys.append(int(fall.unwrapped.ale.getRAM()[43]))
        steps += 1
        assert steps < 100
    assert ys.count(FLOOR_Y) >= 10  # he lay on the floor, dead, before he respawned on top
    assert fall.get_wrapper_attr("reached")["ladders"] is False
    walk = placed(20, FLOOR_Y)  # alive on the floor: walking right there counts
    for _ in range(3):
        walk.step(RIGHT)
    assert walk.get_wrapper_attr("reached")["ladders"] is True


def test_key_points_need_an_ale_env():
    with pytest.raises(ValueError, match="ALE"):
        MontezumaKeyPoints(gym.make("HACL/Maze15-v0"))


def test_the_hacl_stack_on_montezuma_passes_the_env_checkers_and_paints_the_subgoal():
    from gymnasium.utils.env_checker import check_env as gym_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    from sb3_hacl.envs.montezuma import MontezumaExecutorObservation
    from sb3_hacl.presets import get_preset
    from sb3_hacl.wrappers import make_hacl_env

    # the raw AtariEnv, without gym.make's spec: gymnasium's checker cannot rebuild a spec whose
    # wrappers (SB3's Monitor) do not record their arguments
    task = ale_py.AtariEnv(game="montezuma_revenge", frameskip=4, repeat_action_probability=0.0)
    env = make_hacl_env(task, get_preset("montezuma").replace(seed_episodes=10))
    assert isinstance(env, MontezumaExecutorObservation)
    assert env.observation_space["observation"].shape == (80, 80, 1)
    env.get_wrapper_attr("seed_graph")(seed=0)
    gym_check(env, skip_render_check=True)
    sb3_check(env, warn=False)
    obs, _ = env.reset(seed=0)
    assert obs["observation"].dtype == np.uint8 and obs["observation"].shape == (80, 80, 1)
    frame = env.unwrapped.ale.getScreenRGB()
    goal = env.get_wrapper_attr("subgoal_position")()
    painted = env.paint_subgoal(frame)
    same_room = goal is not None and global_to_room(goal)[0] == int(env.unwrapped.ale.getRAM()[3])
    assert same_room  # seed 0: the first subgoal is in room 1, where the agent starts
    changed = np.any(painted != frame, axis=2)
    rows, columns = np.nonzero(changed)
    assert changed.sum() <= 36 and np.all(painted[changed] == 255)  # a white square of at most 6x6
    _, x, y = global_to_room(goal)
    left, top, right, bottom = agent_pixel_box(round(x), round(y))
    assert left <= columns.mean() <= right and top <= rows.mean() <= bottom  # where Joe would stand


def test_a_short_hacl_ppo_run_on_montezuma_logs_the_key_points(tmp_path):
    from stable_baselines3.common.logger import configure

    agent = small_montezuma_agent(n_steps=64)
    agent.model.set_logger(configure(str(tmp_path), ["csv"]))
    agent.learn(agent.seed_graph() + 3000)
    header = (tmp_path / "progress.csv").read_text().splitlines()[0].split(",")
    assert {"hacl/keypoint/ladders", "hacl/keypoint/key", "hacl/keypoint/door", "hacl/keypoint/sword"} <= set(header)
    assert "hacl/rooms_visited" in header and "hacl/n_macros" in header
    agent.close()


def test_room_background_places_positions_over_the_sprite():
    from sb3_hacl.envs.montezuma import room_background

    frame, (x0, x1, y1, y0) = room_background(make_mr())
    assert frame.shape == (210, 160, 3) and (x1 - x0, y1 - y0) == (160, 210)
    for x, y in [(77, 235), (20, FLOOR_Y), (140, 200)]:
        X, Y = montezuma_global_position(1, x, y)
        column, row = X - x0, Y - y0  # pixel-edge coordinates in the frame
        left, top, right, bottom = agent_pixel_box(x, y)
        assert left <= column <= right + 1 and top <= row <= bottom + 1
        assert (column, row) == ((left + right + 1) / 2, (top + bottom + 1) / 2)  # the sprite's centre


def test_a_saved_montezuma_agent_reloads_and_plays_with_sb3_evaluate_policy(tmp_path, by_hand):
    from stable_baselines3.common.evaluation import evaluate_policy

    from sb3_hacl.agent import HierarchicalAgent
    from sb3_hacl.wrappers.evaluation import make_eval_env

    agent = small_montezuma_agent(n_steps=32)
    agent.learn(agent.seed_graph() + 256)
    agent.save(tmp_path / "mr.zip")
    loaded = HierarchicalAgent.load(tmp_path / "mr.zip")
    assert loaded.metadata["executor_view"] == "montezuma"
    env = make_eval_env(make_mr())
    obs, _ = env.reset(seed=0)
    assert loaded.predict(obs)[0] == agent.policy().predict(obs)[0]
    env.reset(seed=5)
    returns, lengths = evaluate_policy(loaded, env, n_eval_episodes=1, return_episode_rewards=True)
    assert (returns, lengths) == by_hand(loaded, make_eval_env(make_mr()), 1, seed=5)
    agent.close()


def test_image_tasks_get_the_atari_executor_defaults():
    from sb3_hacl import HACL
    from sb3_hacl.hacl import EXECUTOR_DEFAULTS, IMAGE_EXECUTOR_DEFAULTS

    agent = small_montezuma_agent(n_steps=64)  # its own n_steps, batch_size and n_epochs win
    assert agent.model.learning_rate == IMAGE_EXECUTOR_DEFAULTS["ppo"]["learning_rate"]
    assert agent.model.clip_range(1.0) == 0.1 and agent.model.n_steps == 64
    agent.close()
    maze = HACL("HACL/Maze15-v0", n_envs=2, seed=0)
    assert maze.model.learning_rate == EXECUTOR_DEFAULTS["ppo"]["learning_rate"]
    assert isinstance(maze.env, DummyVecEnv) and maze.vec_env == "dummy"  # "auto" off Atari
    maze.close()


def test_atari_ids_run_their_envs_in_subprocesses_by_default():
    from sb3_hacl import HACL
    from sb3_hacl.presets import get_preset

    agent = HACL("ALE/MontezumaRevenge-v5", config=get_preset("montezuma").replace(seed_episodes=2), n_envs=2, seed=0)
    assert isinstance(agent.env, SubprocVecEnv) and agent.vec_env == "subproc"
    agent.close()
