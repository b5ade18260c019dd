"""
HACL's settings chosen from the env itself (the ``auto`` preset).

A user's env has no preset. :func:`measure_env` takes a few random-walk episodes in it, the same
walks that seed the state graph (Algorithm 3, line 1), so the measurement costs no extra frames,
and records what the settings depend on:

- the step limit and the walks' episode lengths;
- the position space: its dimensions, whether positions lie on a lattice (a grid) and its step,
  the random walk's per-step displacement, and how many values each axis took and how often it
  changed (a carried-object or a room axis takes few values and changes seldom);
- how the graph of those walks grows with ``delta``.

:func:`choose_config` turns that into an :class:`~sb3_hacl.config.HACLConfig`, every choice with
its reason (:class:`AutoChoice`). The rules, and the tuning they come from, are in
``docs/auto.md``; any field the user sets wins over them.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Optional, Union

import gymnasium as gym
import numpy as np

from sb3_hacl.config import HACLConfig, max_targets_within
from sb3_hacl.envs.adapter import adapter_for
from sb3_hacl.graph import StateGraph
from sb3_hacl.positions import PositionFn, resolve_position_fn
from sb3_hacl.random_walk import RandomWalks
from sb3_hacl.validation import check_int

#: the preset name that asks for this module
AUTO = "auto"
#: random-walk episodes measured (and seeded with): the planner presets' 5
WALKS = 5
#: the longest measured walk, for envs with a long step limit or none
MAX_WALK_STEPS = 2_000
#: deltas tried, in units of the position step
DELTA_FACTORS = (1.0, math.sqrt(2), 2.0, 2 * math.sqrt(2), 4.0, 8.0, 16.0, 32.0, 64.0, 128.0)
#: the most macro-states the measuring walks' graph may have; a finer delta is too fine
WALK_MACROS = 48
#: subgoal reach time per delta of distance, in steps of the position's per-step speed: the
#: planner presets' 40 steps for a delta of sqrt(2) cells at one cell a step (chosen on Maze15 and
#: Maze20, tuning seeds 100-103)
STEPS_PER_DELTA = 40 / math.sqrt(2)
#: the HC-explore tables' memory budget, which sets the target set's capacity
TABLE_BUDGET = 64 * 2**20
#: the state graph's ceiling: its arrays grow by doubling as it fills, so this bounds memory only
GRAPH_CEILING = 8192
#: HC-explore arrivals without a new macro-state, with nothing for Algorithm 2 to add, after which
#: the explorers draw any target (``stall_draw``): the one value tried, on the Maze20 tuning seeds
STALL_ARRIVALS = 100


@dataclass(frozen=True)
class EnvMeasurements:
    """
    What the measuring walks saw.

    :param walks: random-walk episodes
    :param frames: their environment steps
    :param step_limit: the env's step limit (its spec or ``TimeLimit``), or ``None``
    :param episode_length: the walks' median episode length
    :param terminated: the fraction of walks that the env terminated (rather than its limit)
    :param reward_seen: whether any walk got a non-zero reward
    :param position_dim: the position's dimensions
    :param lattice: whether every position change is a multiple of one step on every axis
    :param lattice_step: that step (``None`` off a lattice)
    :param position_step: the median displacement of the steps that moved (the typical step)
    :param speed: the 90th percentile of the non-zero per-step displacements
    :param still: the fraction of steps that did not move the agent
    :param axis_values: distinct values each axis took (a carried-object or room axis takes few)
    :param axis_changes: per axis, the fraction of the moving steps that changed it
    :param distinct_positions: distinct positions visited
    :param growth: ``delta -> macro-states`` of the walks' graph, for each tried delta
    """

    walks: int
    frames: int
    step_limit: Optional[int]
    episode_length: float
    terminated: float
    reward_seen: bool
    position_dim: int
    lattice: bool
    lattice_step: Optional[float]
    position_step: float
    speed: float
    still: float
    axis_values: tuple[int, ...]
    axis_changes: tuple[float, ...]
    distinct_positions: int
    growth: dict[float, int]

    def to_dict(self) -> dict[str, Any]:
        values = dict(self.__dict__)
        values["axis_values"] = list(self.axis_values)
        values["axis_changes"] = list(self.axis_changes)
        values["growth"] = {f"{delta:g}": count for delta, count in self.growth.items()}
        return values


@dataclass(frozen=True)
class AutoChoice:
    """
    The ``auto`` configuration of one env.

    :param config: the chosen config (the user's fields applied)
    :param measurements: what it was chosen from
    :param reasons: field -> why it has its value
    :param overrides: the fields the user set
    :param walks: the measuring walks, which seed the graph
    """

    config: HACLConfig
    measurements: EnvMeasurements
    reasons: dict[str, str]
    overrides: tuple[str, ...] = ()
    walks: Optional[RandomWalks] = field(default=None, compare=False, repr=False)

    def to_dict(self) -> dict[str, Any]:
        """What a run records of the choice (``summary.json``'s ``auto``)."""
        chosen = {name: getattr(self.config, name) for name in self.reasons}
        return {
            "chosen": chosen,
            "reasons": dict(self.reasons),
            "overrides": list(self.overrides),
            "measurements": self.measurements.to_dict(),
        }

    def describe(self) -> str:
        """One line per chosen field, for the log."""
        lines = [f"HACL auto: measured {self.measurements.walks} random walks ({self.measurements.frames} frames)"]
        for name, why in self.reasons.items():
            lines.append(f"  {name} = {getattr(self.config, name)!r}: {why}")
        return "\n".join(lines)


def step_limit_of(env: gym.Env) -> Optional[int]:
    """An env's step limit: its spec's ``max_episode_steps``, else the first ``TimeLimit`` inside."""
    spec = getattr(env, "spec", None)
    limit = getattr(spec, "max_episode_steps", None) if spec is not None else None
    current: Any = env
    while limit is None and isinstance(current, gym.Wrapper):
        if isinstance(current, gym.wrappers.TimeLimit):
            limit = current._max_episode_steps
        current = current.env
    return None if limit is None else int(limit)


def measure_env(
    env: gym.Env,
    position_fn: Union[str, PositionFn, None] = None,
    seed: int = 0,
    walks: int = WALKS,
    max_walk_steps: int = MAX_WALK_STEPS,
) -> tuple[EnvMeasurements, RandomWalks]:
    """
    Random-walk episodes in ``env``, and what they say about it.

    :param env: the task env (its family's walk wrappers are added, as for the graph seeding)
    :param position_fn: how to locate the agent (detected as HACL does by default)
    :param seed: seeds the first reset and the actions
    :param walks: episodes
    :param max_walk_steps: the longest episode, for envs with a longer limit or none
    :return: the measurements, and the walks (to seed the graph with)
    """
    check_int("walks", walks, minimum=1)
    check_int("max_walk_steps", max_walk_steps, minimum=1)
    adapter = adapter_for(env)
    task = env if adapter is None else adapter.wrap_walk(env)
    locate = resolve_position_fn(task, position_fn)
    task.action_space.seed(seed)
    trajectories, frames, lengths, terminated, reward_seen = [], 0, [], 0, False
    for episode in range(walks):
        task.reset(seed=seed if episode == 0 else None)
        positions = [np.asarray(locate(task), dtype=float).reshape(-1)]
        steps, done = 0, False
        while not done:
            _, reward, term, trunc, _ = task.step(task.action_space.sample())
            positions.append(np.asarray(locate(task), dtype=float).reshape(-1))
            steps += 1
            reward_seen = reward_seen or float(reward) != 0.0
            terminated += int(bool(term))
            done = bool(term or trunc) or steps >= max_walk_steps
        frames += steps
        lengths.append(steps)
        trajectories.append(np.asarray(positions, dtype=float))
    random_walks = RandomWalks(trajectories, frames)
    return _measure(random_walks, lengths, terminated, reward_seen, step_limit_of(env)), random_walks


def _measure(
    walks: RandomWalks, lengths: list[int], terminated: int, reward_seen: bool, step_limit: Optional[int]
) -> EnvMeasurements:
    steps = np.concatenate([np.diff(t, axis=0) for t in walks.trajectories if len(t) > 1] or [np.zeros((0, 1))])
    dim = int(walks.trajectories[0].shape[1])
    norms = np.linalg.norm(steps, axis=1) if len(steps) else np.zeros(0)
    moved = norms[norms > 1e-9]
    every = np.concatenate(walks.trajectories)
    values_per_axis = [np.unique(every[:, axis]) for axis in range(dim)]
    axis_values = tuple(len(values) for values in values_per_axis)
    moves = max(int((norms > 1e-9).sum()), 1)
    axis_changes = tuple(round(float((np.abs(steps[:, axis]) > 1e-9).sum()) / moves, 4) for axis in range(dim))
    nonzero = np.abs(steps[np.abs(steps) > 1e-9]) if len(steps) else np.zeros(0)
    base = float(nonzero.min()) if len(nonzero) else 1.0
    ratio = nonzero / base
    lattice = bool(len(nonzero)) and bool(np.all(np.abs(ratio - np.round(ratio)) < 1e-6))
    lattice_step = base if lattice else None
    position_step = float(np.median(moved)) if len(moved) else 1.0
    speed = float(np.quantile(moved, 0.9)) if len(moved) else position_step
    growth = {}
    for factor in (0.0, *DELTA_FACTORS):
        delta = factor * position_step
        graph = StateGraph(delta, max_macros=GRAPH_CEILING)
        for trajectory in walks.trajectories:
            graph.update(trajectory)
        growth[round(delta, 9)] = graph.n_macros
    return EnvMeasurements(
        walks=len(walks.trajectories),
        frames=int(walks.frames),
        step_limit=step_limit,
        episode_length=float(np.median(lengths)),
        terminated=terminated / len(lengths),
        reward_seen=reward_seen,
        position_dim=dim,
        lattice=lattice,
        lattice_step=lattice_step,
        position_step=position_step,
        speed=speed,
        still=float(1.0 - len(moved) / max(len(norms), 1)),
        axis_values=axis_values,
        axis_changes=axis_changes,
        distinct_positions=len(np.unique(np.round(every, 6), axis=0)),
        growth=growth,
    )


def _delta(m: EnvMeasurements) -> tuple[float, str]:
    """``delta``: exact states on a line, else the finest of sqrt(2), 2, ... typical steps keeping the walks' graph small."""
    if m.lattice and m.position_dim == 1:
        return 0.0, "positions on a line: every state is its own macro-state (merging neighbours loses the order)"
    kind = f"a lattice of step {m.lattice_step:g}" if m.lattice else "continuous positions"
    for factor in DELTA_FACTORS[1:]:
        macros = m.growth[round(factor * m.position_step, 9)]
        if macros <= WALK_MACROS:
            return factor * m.position_step, (
                f"{kind}, a typical step of {m.position_step:.3g}: {factor:.3g} steps, the finest from sqrt(2) on "
                f"whose walks' graph has <= {WALK_MACROS} macro-states ({macros}); on a grid, one every other cell"
            )
    delta = round(DELTA_FACTORS[-1] * m.position_step, 9)
    return float(delta), f"{kind}: the largest tried delta ({m.growth[delta]} macro-states from the walks)"


def choose_config(m: EnvMeasurements, overrides: Optional[Mapping[str, Any]] = None, n_envs: int = 6) -> AutoChoice:
    """
    The ``auto`` config for measured env ``m``; ``overrides`` (config fields) win over the rules.

    :param m: :func:`measure_env`'s measurements
    :param overrides: fields the user set
    :param n_envs: the run's parallel envs (HC-explore takes some of them)
    """
    overrides = dict(overrides or {})
    HACLConfig._check_known(overrides)
    values: dict[str, Any] = {}
    reasons: dict[str, str] = {}

    def choose(name: str, value: Any, why: str) -> None:
        values[name] = value
        reasons[name] = why

    delta, why = _delta(m)
    choose("delta", delta, why)
    line = m.lattice and m.position_dim == 1
    limit = m.step_limit or int(m.episode_length)
    if line:
        # a line has one way between two points: nothing to plan; the conductors' memory of the
        # previous subgoal can represent a reward that depends on the way (the chain's)
        choose("planning", False, "positions on a line: one way between any two states, nothing to plan")
        choose("option_steps", 40, "the paper's s = 40")
        choose("seed_episodes", m.walks, "the measuring walks seed the graph")
        choose(
            "exploit_model",
            True,
            "HC-exploit by value iteration on counts of every option: it learns a reward that the explorers "
            "find (solved both tune-chain30 runs that auto had never solved; docs/long-horizon.md)",
        )
        choose("exploit_optimism", 3, "R-max's exploration of the model: each context's subgoals tried 3 times")
        choose(
            "goal_clip",
            round(m.position_step, 9),
            "far subgoals given one state away in their direction: the executor sees the way, not the "
            "distance (unclipped it pressed LEFT towards subgoals 9 or more states right; with the two "
            "flags below it solved 7 of the chains' 8 tuning runs at a median 180k, against 396k at a clip of 5: "
            "docs/long-horizon.md)",
        )
        choose(
            "terminal_timeout",
            True,
            "a timed-out option ends the executor's episode: SB3 bootstraps no failure past it, so a hopeless "
            "timeout is no dearer than ending the episode (the chain's s0)",
        )
        # the step cost the run pays: the user's c3 if they set it, else the line's base (the chain preset's)
        # (replace checks the user's value and names it if it is bad)
        c3 = _line_base().replace(**{k: v for k, v in overrides.items() if k == "c3"}).c3
        choose(
            "progress_reward",
            round(c3 / m.position_step, 9),
            f"each state walked towards the subgoal earns the step cost c3 = {c3:g} back: a far subgoal pays on the way",
        )
        choose(
            "terminal_step_cost",
            True,
            "a terminated option pays the step costs it had left: without it the executor near s0 ended the "
            "episode rather than try a far subgoal",
        )
        choose(
            "aim_at_target",
            True,
            "HC-explore's subgoal is its target: the whole line is found in thousands of frames, not hundreds of "
            "thousands; with terminal_step_cost it solved the chains' 4 tuning runs (auto without both: 3; "
            "docs/long-horizon.md)",
        )
    else:
        choose("planning", True, "positions in 2 or more dimensions: the graph planner (our extension)")
        reach = math.ceil(STEPS_PER_DELTA * max(delta, m.position_step) / max(m.speed, 1e-9))
        cap = max(40, limit // 4)
        option_steps = int(min(max(reach, 40), cap))
        choose(
            "option_steps",
            option_steps,
            f"{STEPS_PER_DELTA:.1f} steps per delta at the walks' speed {m.speed:.3g} per step "
            f"({reach}), at least 40 and at most a quarter of the step limit ({cap})",
        )
        choose("seed_episodes", m.walks, f"the measuring walks ({m.frames} frames) seed the graph")
        choose("probe_distance", 4.0, "4 deltas: the planner presets' (tuned on Maze15 and Maze20)")
        choose("probe_steps", max(option_steps // 2, 1), "half an option")
        choose("wanderer_attempts", True, "every explorer's arrivals count for the curriculum, as the planner presets")
        choose(
            "probe_walk",
            option_steps,
            "an option's length of random actions after each explorer arrival (Go-Explore's explore step): "
            "it broke the stalls of the 30x30 tuning layouts (docs/long-horizon.md)",
        )
        choose(
            "stall_draw",
            STALL_ARRIVALS,
            f"once Algorithm 2 has nothing to add and {STALL_ARRIVALS} explorer arrivals found no macro-state, "
            "HC-explore draws any target until the graph grows: it broke the frozen curricula of the Maze20 "
            "tuning seeds and cost at most 1.03x on the tuning runs where none froze (docs/long-horizon.md)",
        )
        # it acts while stall_draw's stall lasts: off with it where the user turns stall_draw off
        drawing = bool(overrides.get("stall_draw", STALL_ARRIVALS))
        choose(
            "stall_fill",
            drawing,
            "while the curriculum is frozen, the newest macro-states that are not targets become targets: on a "
            "MultiRoom tuning twin the room behind the first door neighboured both targets and was never one "
            "(docs/minigrid.md)"
            if drawing
            else "off, as stall_draw is: it acts while stall_draw's stall lasts",
        )
    targets = min(max_targets_within(TABLE_BUDGET), 812)
    choose("max_targets", targets, f"the most targets whose HC-explore tables fit in {TABLE_BUDGET // 2**20} MiB")
    choose(
        "max_macros",
        GRAPH_CEILING,
        "the graph's arrays grow as it fills; this only bounds its memory (relative subgoals need no one-hot of M)",
    )
    base = HACLConfig()
    if line:
        base = _line_base()
        for name, value in base.to_dict().items():
            if name not in values and value != getattr(HACLConfig(), name):
                choose(name, value, "the conductors' settings for a line of states (the chain preset's)")
    source = "the chain preset's" if line else "the default"
    choose(
        "n_explore",
        min(base.n_explore, n_envs - 1),
        f"{source} {base.n_explore}, leaving one of the {n_envs} envs at least to HC-exploit",
    )
    chosen = {name: value for name, value in values.items() if name not in overrides}
    reasons = {name: why for name, why in reasons.items() if name not in overrides}
    config = base.replace(**{**chosen, **overrides})
    return AutoChoice(config, m, reasons, tuple(sorted(overrides)))


def _line_base() -> HACLConfig:
    """The conductors' settings for a line of states: the chain preset's (a target set that grows a state at a time)."""
    from sb3_hacl.presets import PRESETS

    return PRESETS["chain"]


def auto_configure(
    make_task: Callable[[], gym.Env],
    overrides: Optional[Mapping[str, Any]] = None,
    position_fn: Union[str, PositionFn, None] = None,
    seed: int = 0,
    n_envs: int = 6,
) -> AutoChoice:
    """
    Measure a fresh task env from ``make_task`` and choose the config (:func:`measure_env`,
    :func:`choose_config`); the returned choice holds the walks, which seed the graph.
    """
    env = make_task()
    try:
        measurements, walks = measure_env(env, position_fn=position_fn, seed=seed)
    finally:
        env.close()
    choice = choose_config(measurements, overrides, n_envs)
    return AutoChoice(choice.config, measurements, choice.reasons, choice.overrides, walks)
