"""``auto``: HACL's settings chosen from the env itself, on env classes written here."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import textwrap

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from sb3_hacl import HACL
from sb3_hacl.auto import GRAPH_CEILING, STALL_ARRIVALS, WALK_MACROS, choose_config, measure_env
from sb3_hacl.presets import get_preset, resolve_config


class Courtyard(gym.Env):
    """An open ``side x side`` yard whose cells are ``cell`` position units apart; the goal is the far corner."""

    def __init__(self, side: int = 7, cell: float = 0.5) -> None:
        self.side, self.cell = side, cell
        self.observation_space = spaces.Box(0.0, 1.0, (2,), np.float32)
        self.action_space = spaces.Discrete(4)
        self.xy = np.zeros(2, dtype=int)

    def agent_position(self) -> np.ndarray:
        return self.xy.astype(float) * self.cell

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.xy = np.zeros(2, dtype=int)
        return self.xy.astype(np.float32) / (self.side - 1), {}

    def step(self, action):
        move = ((0, 1), (1, 0), (0, -1), (-1, 0))[int(action)]
        self.xy = np.clip(self.xy + move, 0, self.side - 1)
        done = bool((self.xy == self.side - 1).all())
        return self.xy.astype(np.float32) / (self.side - 1), float(done), done, False, {}


class Line(gym.Env):
    """States 0..n-1 on a line, the goal at the right end."""

    def __init__(self, n: int = 12, spacing: float = 1.0) -> None:
        self.n = n
        self.spacing = spacing
        self.observation_space = spaces.Discrete(n)
        self.action_space = spaces.Discrete(2)
        self.state = 0

    def agent_position(self) -> np.ndarray:
        return np.array([self.spacing * self.state])

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.state = 0
        return self.state, {}

    def step(self, action):
        self.state = int(np.clip(self.state + (1 if action else -1), 0, self.n - 1))
        done = self.state == self.n - 1
        return self.state, float(done), done, False, {}


class Drift(gym.Env):
    """A point pushed by continuous forces: positions off any lattice."""

    def __init__(self) -> None:
        self.observation_space = spaces.Box(-10.0, 10.0, (2,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.p = np.zeros(2)

    def agent_position(self) -> np.ndarray:
        return self.p.copy()

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.p = np.zeros(2)
        return self.p.astype(np.float32), {}

    def step(self, action):
        self.p = np.clip(self.p + 0.05 * np.asarray(action, dtype=float), -10, 10)
        return self.p.astype(np.float32), 0.0, False, False, {}


def courtyard(limit: int = 200, cell: float = 0.5):
    return lambda: gym.wrappers.TimeLimit(Courtyard(cell=cell), limit)


def test_a_factory_with_no_config_is_configured_from_its_env():
    agent = HACL(courtyard(cell=0.5), n_envs=2, seed=0)
    try:
        auto, config = agent.auto, agent.config
        assert auto is not None and auto.measurements.lattice
        assert auto.measurements.position_step == pytest.approx(0.5)  # the yard's own cell size
        assert auto.measurements.step_limit == 200
        assert config.delta == pytest.approx(0.5 * math.sqrt(2))
        assert config.planning and config.probe_steps == config.option_steps // 2
        assert config.probe_walk == config.option_steps and "probe_walk" in auto.reasons
        assert config.stall_draw == STALL_ARRIVALS and "stall_draw" in auto.reasons
        assert config.stall_fill and "door" in auto.reasons["stall_fill"]
        assert config.n_explore == 1  # one of the two envs stays HC-exploit
        # the measuring walks are the graph seeding: counted once, in frames, before training
        assert agent.learner.seed_frames == auto.measurements.frames == agent.frames > 0
        assert agent.learner.ready and agent.seed_graph() == 0
        assert set(auto.reasons) >= {"delta", "option_steps", "seed_episodes", "probe_distance", "max_targets", "max_macros"}
        record = agent.auto_record
        assert record is not None and record["chosen"]["delta"] == config.delta
        assert json.loads(json.dumps(record)) == record  # what summary.json holds
    finally:
        agent.close()


def test_a_single_env_runs_hc_exploit_only():
    agent = HACL(courtyard(), n_envs=1, seed=0)
    try:
        assert agent.config.n_explore == 0 and "n_explore" in agent.auto.reasons
    finally:
        agent.close()


def test_another_cell_size_gives_another_delta():
    small = choose_config(measure_env(courtyard(cell=0.25)())[0])
    large = choose_config(measure_env(courtyard(cell=2.0)())[0])
    assert small.config.delta == pytest.approx(0.25 * math.sqrt(2))
    assert large.config.delta == pytest.approx(2.0 * math.sqrt(2))


def test_a_line_of_states_gets_exact_states_and_the_conductors():
    choice = choose_config(measure_env(gym.wrappers.TimeLimit(Line(), 100))[0])
    assert choice.config.delta == 0.0 and not choice.config.planning
    assert choice.config.probe_walk == 0  # a line's walks fall back to its start: not measured there
    assert choice.config.stall_draw == 0 and not choice.config.stall_fill  # tried on grids only
    assert choice.config.initial_targets == get_preset("chain").initial_targets
    assert "line" in choice.reasons["planning"]
    # HC-exploit's model with R-max's optimism, and clipped relative subgoals (the chain's fixes)
    assert choice.config.exploit_model and choice.config.exploit_optimism == 3 and choice.config.goal_clip == 1.0
    assert "R-max" in choice.reasons["exploit_optimism"] and "LEFT" in choice.reasons["goal_clip"]
    assert choice.config.terminal_step_cost and choice.config.aim_at_target
    # no bootstrapped failure past a timed-out option, and c3 paid back per state walked towards the subgoal
    assert choice.config.terminal_timeout and choice.config.progress_reward == pytest.approx(0.1)
    grid = choose_config(measure_env(courtyard(cell=1.0)())[0]).config
    assert not grid.exploit_model and grid.exploit_optimism == 0 and grid.goal_clip == 0.0  # lines only
    assert not grid.terminal_step_cost and not grid.aim_at_target
    assert not grid.terminal_timeout and grid.progress_reward == 0.0


def test_a_line_with_wider_states_scales_the_clip_and_the_progress_reward():
    wide = choose_config(measure_env(gym.wrappers.TimeLimit(Line(spacing=2.0), 100))[0]).config
    assert wide.goal_clip == pytest.approx(2.0)  # one state, in position units
    assert wide.progress_reward == pytest.approx(0.05)  # c3 per state walked


def test_turning_stall_draw_off_turns_stall_fill_off_with_it():
    measured = measure_env(courtyard(cell=1.0)())[0]
    assert choose_config(measured).config.stall_fill  # on a grid, with stall_draw
    choice = choose_config(measured, {"stall_draw": 0})
    assert choice.config.stall_draw == 0 and not choice.config.stall_fill  # a valid config, not an error
    assert "stall_draw" in choice.reasons["stall_fill"]


def test_a_line_pays_back_the_step_cost_the_user_set():
    measured = measure_env(gym.wrappers.TimeLimit(Line(spacing=2.0), 100))[0]
    choice = choose_config(measured, {"c3": 0.3})
    assert choice.config.c3 == pytest.approx(0.3)
    assert choice.config.progress_reward == pytest.approx(0.15)  # the user's c3 per state, not the default's
    assert "0.3" in choice.reasons["progress_reward"]
    with pytest.raises(TypeError, match="c3"):
        choose_config(measured, {"c3": "cheap"})


def test_continuous_positions_get_the_finest_delta_that_keeps_the_walks_graph_small():
    measurements, _ = measure_env(gym.wrappers.TimeLimit(Drift(), 300))
    assert not measurements.lattice
    choice = choose_config(measurements)
    delta = choice.config.delta
    assert measurements.growth[round(delta, 9)] <= WALK_MACROS
    finer = [d for d in measurements.growth if 0 < d < delta]
    assert finer and all(measurements.growth[d] > WALK_MACROS for d in finer)


def test_the_option_length_follows_the_step_limit():
    long = choose_config(measure_env(courtyard(limit=2000)())[0]).config
    short = choose_config(measure_env(courtyard(limit=100)())[0]).config
    assert long.option_steps == 40 and short.option_steps == 40  # at least 40 ...
    slow = choose_config(measure_env(gym.wrappers.TimeLimit(Drift(), 1000))[0]).config
    assert 40 < slow.option_steps <= 1000 // 4  # ... and at most a quarter of the limit


def test_the_users_fields_win_and_are_not_explained():
    agent = HACL(courtyard(), config={"preset": "auto", "delta": 2.0, "option_steps": 12}, n_envs=2, seed=0)
    try:
        assert agent.config.delta == 2.0 and agent.config.option_steps == 12
        assert agent.auto is not None and agent.auto.overrides == ("delta", "option_steps")
        assert "delta" not in agent.auto.reasons and "option_steps" not in agent.auto.reasons
    finally:
        agent.close()
    with pytest.raises(TypeError, match="unknown HACL parameter"):
        HACL(courtyard(), config={"preset": "auto", "deltaa": 2.0}, n_envs=2)


def test_a_given_config_or_preset_is_not_measured():
    agent = HACL("HACL/Maze15-v0", config="maze15-plan", n_envs=2, seed=0)
    try:
        assert agent.auto is None and agent.auto_record is None and agent.frames == 0
        assert agent.config == get_preset("maze15-plan")
    finally:
        agent.close()
    assert resolve_config({"preset": "maze15-plan", "option_steps": 60}) == get_preset("maze15-plan").replace(option_steps=60)
    with pytest.raises(ValueError, match="auto"):
        get_preset("auto")


def test_a_registered_task_defaults_to_auto_too():
    agent = HACL("HACL/Maze15-v0", n_envs=2, seed=0)
    try:
        assert agent.auto is not None
        plan = get_preset("maze15-plan")
        for name in ("delta", "option_steps", "seed_episodes", "planning", "probe_distance", "probe_steps"):
            assert getattr(agent.config, name) == getattr(plan, name), name
        assert agent.config.max_macros == GRAPH_CEILING
    finally:
        agent.close()


def test_a_resumed_run_keeps_what_auto_chose(tmp_path):
    path = str(tmp_path / "checkpoint.zip")
    agent = HACL(courtyard(), n_envs=2, seed=0)
    try:
        agent.learn(agent.frames + 300)
        agent.save_checkpoint(path)
        record, config = agent.auto_record, agent.config
    finally:
        agent.close()
    resumed = HACL.resume(path, env=courtyard())
    try:
        assert resumed.auto is None and resumed.auto_record == record  # not measured again
        assert resumed.config == config
    finally:
        resumed.close()


ENV_MODULE = '''
import gymnasium as gym
import numpy as np
from gymnasium import spaces


class Corridor(gym.Env):
    """A 2 x 9 corridor, cells one unit apart; no preset knows it."""

    def __init__(self):
        self.observation_space = spaces.Box(0.0, 1.0, (2,), np.float32)
        self.action_space = spaces.Discrete(4)
        self.xy = np.zeros(2, dtype=int)

    def agent_position(self):
        return self.xy.astype(float)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.xy = np.zeros(2, dtype=int)
        return self.xy / np.array([8.0, 1.0], dtype=np.float32), {}

    def step(self, action):
        move = ((0, 1), (1, 0), (0, -1), (-1, 0))[int(action)]
        self.xy = np.clip(self.xy + move, 0, (8, 1))
        done = bool(self.xy[0] == 8)
        return (self.xy / np.array([8.0, 1.0])).astype(np.float32), float(done), done, False, {}


gym.register("Corridor-v0", entry_point=Corridor, max_episode_steps=60)
'''


def test_the_cli_with_no_preset_configures_a_users_env(tmp_path):
    (tmp_path / "corridor_env.py").write_text(textwrap.dedent(ENV_MODULE))
    out = tmp_path / "run"
    env = {**os.environ, "PYTHONPATH": str(tmp_path)}
    command = [
        sys.executable, "-m", "sb3_hacl.cli", "train", "--env", "corridor_env:Corridor-v0", "--timesteps", "1500",
        "--n-envs", "2", "--check-freq", "1000", "--eval-episodes", "1", "--out", str(out), "--no-progress-bar",
    ]  # fmt: skip
    done = subprocess.run(command, capture_output=True, text=True, env=env, cwd=tmp_path, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "HACL auto: measured 5 random walks" in done.stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["preset"] == "auto"
    assert summary["auto"]["chosen"]["delta"] == pytest.approx(math.sqrt(2))
    assert summary["auto"]["measurements"]["step_limit"] == 60
    assert summary["config"]["planning"] is True


def test_an_unknown_env_id_is_one_line_that_names_the_module_id_form(tmp_path):
    with pytest.raises(gym.error.NameNotFound, match=r"module:id form, e\.g\. 'my_package\.envs:MyEnv-v0'"):
        HACL("NoSuchEnv-v0")
    sb3_hacl = os.path.join(os.path.dirname(sys.executable), "sb3-hacl")
    done = subprocess.run(
        [sb3_hacl, "train", "--env", "NoSuchEnv-v0", "--out", str(tmp_path / "run")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    lines = done.stderr.strip().splitlines()
    assert done.returncode != 0 and len(lines) == 1, done.stderr
    assert lines[0].startswith("sb3-hacl: Environment `NoSuchEnv` doesn't exist") and "module:id form" in lines[0]


def _printed_block(doc: str) -> list[str]:
    """The lines of the first ``HACL auto:`` output block of a docs page, without its ``...``."""
    path = os.path.join(os.path.dirname(__file__), "..", "docs", doc)
    with open(path) as stream:
        text = stream.read()
    block = text[text.index("HACL auto: measured") :].split("```")[0]
    return [line for line in block.splitlines() if line.strip() and line.strip() != "..."]


def test_the_auto_page_prints_what_auto_says_on_maze15():
    from sb3_hacl.auto import auto_configure

    said = auto_configure(lambda: gym.make("HACL/Maze15-v0"), seed=0, n_envs=6).describe().splitlines()
    printed = _printed_block("auto.md")
    assert len(printed) >= 4 and all(line in said for line in printed), [line for line in printed if line not in said]


def test_the_custom_env_page_prints_what_auto_says_on_the_warehouse():
    from sb3_hacl.auto import auto_configure

    sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "examples", "warehouse"))
    try:
        from run_example import make_warehouse
    finally:
        sys.path.pop(0)
    said = auto_configure(make_warehouse, seed=0, n_envs=6).describe().splitlines()
    printed = _printed_block("custom-env.md")
    assert len(printed) >= 4 and all(line in said for line in printed), [line for line in printed if line not in said]
