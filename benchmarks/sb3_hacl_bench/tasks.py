"""
The benchmark's tasks: the paper's three, two bigger mazes, and the robustness set of generated
layouts that no preset was tuned on.

The robustness layouts are :func:`~sb3_hacl.envs.generate_maze` outputs for the seeds in
:data:`ROBUSTNESS_SEEDS`, fixed once (2026-12-15) and never used for tuning: the presets were
chosen on the shipped layouts with tuning seeds 100+, and every generator seed used anywhere
else is below 100 (the shipped layouts are seeds 5, 15 and 0).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cache
from typing import Any, Optional

from sb3_hacl.envs.maze_layout import generate_maze, generate_rooms, generate_spiral, generate_zigzag


@dataclass(frozen=True)
class BenchTask:
    """
    :param env_id: the gymnasium id
    :param preset: our HACL preset for it
    :param paper_preset: the paper's (Table B.4) preset, if it has one
    :param family: ``"chain"``, ``"maze"``, ``"minigrid"`` or ``"pointmaze"`` (which methods apply)
    :param env_kwargs: keyword arguments of ``gym.make`` (a generated layout)
    :param robustness: one of the robustness layouts
    :param source: the task whose trained agent ``hacl-warm`` starts from (the same maze, another goal)
    :param suite: the generalisation-suite family the task belongs to (:data:`SUITE_TASKS`), if any
    :param horizon: the long-horizon cell's family the task belongs to (:data:`LONG_TASKS`), or
        ``"tuning"`` for the layouts that cell's changes are tuned on (:data:`LONG_TUNING_TASKS`)
    :param tuning_for: the generalisation-suite family whose changes are tuned on this task
        (:data:`SUITE_TUNING_TASKS`), never in the suite itself
    """

    env_id: str
    preset: str
    paper_preset: Optional[str]
    family: str
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    robustness: bool = False
    source: Optional[str] = None
    suite: Optional[str] = None
    horizon: Optional[str] = None
    tuning_for: Optional[str] = None


#: maze side -> generator seeds of its robustness layouts
ROBUSTNESS_SEEDS: dict[int, tuple[int, ...]] = {15: tuple(range(1000, 1010)), 20: tuple(range(2000, 2010))}
_STEP_LIMITS = {15: 500, 20: 800}


@cache
def robustness_layout(size: int, seed: int) -> str:
    """The ASCII layout of one robustness maze."""
    return generate_maze(size, seed).to_ascii()


def _robustness_tasks() -> dict[str, BenchTask]:
    tasks = {}
    for size, seeds in ROBUSTNESS_SEEDS.items():
        for seed in seeds:
            kwargs = {"layout": robustness_layout(size, seed), "max_episode_steps": _STEP_LIMITS[size]}
            tasks[f"maze{size}-g{seed}"] = BenchTask(f"HACL/Maze{size}-v0", f"maze{size}", None, "maze", kwargs, True)
    return tasks


#: Maze15 with its goal moved to the far dead end of the top right (row 1, column 13): 36 steps
#: from the start, 59 from the old goal; picked before any run (2026-12-15), never tuned on
MOVED_GOAL = (1, 13)


def moved_goal_layout(name: str = "maze15", goal: tuple[int, int] = MOVED_GOAL) -> str:
    """A shipped layout with its goal moved to ``goal`` (row, column), as ASCII."""
    from sb3_hacl.envs.maze_layout import load_shipped_layout

    rows = [list(row) for row in load_shipped_layout(name).to_ascii().splitlines()]
    rows = [["." if cell == "G" else cell for cell in row] for row in rows]
    if rows[goal[0]][goal[1]] != ".":
        raise ValueError(f"the moved goal {goal} is not a free cell of {name}")
    rows[goal[0]][goal[1]] = "G"
    return "\n".join("".join(row) for row in rows) + "\n"


TASKS: dict[str, BenchTask] = {
    "chain": BenchTask("HACL/StochasticChain-v0", "chain", "chain-paper", "chain"),
    "maze15": BenchTask("HACL/Maze15-v0", "maze15", "maze15-paper", "maze"),
    "maze20": BenchTask("HACL/Maze20-v0", "maze20", "maze20-paper", "maze"),
    "maze30": BenchTask("HACL/Maze30-v0", "maze30", None, "maze"),
    "maze40": BenchTask("HACL/Maze40-v0", "maze40", None, "maze"),
    "maze15-moved": BenchTask(
        "HACL/Maze15-v0", "maze15", None, "maze", {"layout": moved_goal_layout(), "max_episode_steps": 500}, source="maze15"
    ),
    **_robustness_tasks(),
    # MiniGrid on fixed layouts (sb3_hacl.envs.minigrid): the layout of seed 0 of each
    "fourrooms": BenchTask("HACL/MiniGrid-FourRooms-v0", "minigrid", None, "minigrid"),
    # "multiroom4" is MiniGrid's old MultiRoom-N4-S5-v0: 6 rooms of at most 5 cells (its cells were
    # run on that id, which now is a deprecated alias of this one, the same env)
    "multiroom4": BenchTask("HACL/MiniGrid-MultiRoom-N6-S5-v0", "minigrid", None, "minigrid"),
    "multiroom6": BenchTask("HACL/MiniGrid-MultiRoom-N6-v0", "minigrid", None, "minigrid"),
    "doorkey8": BenchTask("HACL/MiniGrid-DoorKey-8x8-v0", "minigrid", None, "minigrid"),
    "keycorridor": BenchTask("HACL/MiniGrid-KeyCorridorS3R3-v0", "minigrid", None, "minigrid"),
    # continuous actions (sb3_hacl.envs.pointmaze): Maze15's layout for a ball
    "pointmaze15": BenchTask("HACL/PointMaze15-v0", "pointmaze", None, "pointmaze"),
    "pointmaze-medium": BenchTask("HACL/PointMazeMedium-v0", "pointmaze", None, "pointmaze"),
}

#: The generalisation suite (issue 36): tasks that no preset and no tuning run saw, fixed on
#: 2026-12-22 before any run of the ``auto`` configuration, and never tuned on. Generator seeds
#: 3000+ (mazes), 6000+ (rooms) and MiniGrid layout seeds 7000+ were used nowhere before. family
#: -> (task name -> (env id, gym.make kwargs, frame budget)).
SUITE_MAZE_SEEDS: dict[int, tuple[int, ...]] = {15: (3000, 3001), 20: (4000, 4001), 30: (5000,)}
SUITE_ROOMS_SEEDS = (6000, 6001)
SUITE_CHAIN_STATES = (17, 25, 40)
SUITE_MINIGRID_SEEDS = (7000, 7001, 7002)
#: the MiniGrid tasks' tuning twins (layout seeds of the tuning range, fixed on 2026-12-24): changes
#: aimed at the suite's MiniGrid family (issue 36's object gap) are tried on these only
SUITE_TUNING_MINIGRID_SEEDS = (100, 101, 102, 103)
SUITE_BUDGET = 2_000_000
#: the 30x30 mazes' budget (the issue's 5M)
SUITE_BIG_BUDGET = 5_000_000
#: methods of the suite, each at its own default: HACL's ``auto`` and the two exploration baselines
#: (and on the chain the recurrent count-bonus agent, its one flat opponent that can be optimal)
SUITE_METHODS = ("hacl-auto", "ppo-count", "ppo-rnd")
SUITE_CHAIN_METHODS = (*SUITE_METHODS, "rppo-count")
SUITE_SEEDS = (0, 1, 2)

#: The long-horizon cell (issue 40), fixed on 2026-12-22 before any run on it and never tuned on:
#: 5 generated layouts at 30 x 30 (generator seeds 8000+) and at 40 x 40 (9000+), seeds used nowhere
#: before; chains of 40 (the suite's own) and 60 states; one spiral and one zigzag corridor of 25 x 25
#: (286-step paths). Changes for long horizons are tuned on :data:`LONG_TUNING_TASKS` only.
LONG_MAZE_SEEDS: dict[int, tuple[int, ...]] = {30: tuple(range(8000, 8005)), 40: tuple(range(9000, 9005))}
LONG_CHAIN_STATES = (40, 60)
LONG_CORRIDOR_SIDE = 25
#: the registered step limits of the shipped mazes of these sides, and the corridors' (about 5x the path)
LONG_STEP_LIMITS = {30: 2000, 40: 4000, "corridor": 1500}
#: the tuning layouts of the long-horizon work: generator seeds 100-103 at 30 x 30 and at 40 x 40 (the
#: tuning seeds' range), the 21 x 21 spiral of the issue (198 steps) and a 21 x 21 zigzag
LONG_TUNING_MAZE_SEEDS = (100, 101, 102, 103)
LONG_TUNING_CORRIDOR_SIDE = 21
#: and a 30-state chain (fixed on 2026-12-24)
LONG_TUNING_CHAIN_STATES = 30


@cache
def rooms_layout(seed: int) -> str:
    """The ASCII layout of one suite rooms maze: 4 x 4 rooms of 4 x 4 cells (21 x 21)."""
    return generate_rooms(4, 4, seed).to_ascii()


def _suite_tasks() -> dict[str, BenchTask]:
    limits = {15: 500, 20: 800, 30: 2000}
    tasks: dict[str, BenchTask] = {}
    for size, seeds in SUITE_MAZE_SEEDS.items():
        for seed in seeds:
            kwargs = {"layout": robustness_layout(size, seed), "max_episode_steps": limits[size]}
            preset = f"maze{size}"
            tasks[f"gen-maze{size}-s{seed}"] = BenchTask(
                f"HACL/Maze{size}-v0", preset, None, "maze", kwargs, suite=f"maze{size}"
            )
    for seed in SUITE_ROOMS_SEEDS:
        kwargs = {"layout": rooms_layout(seed), "max_episode_steps": 500}
        tasks[f"gen-rooms-s{seed}"] = BenchTask("HACL/Maze20-v0", "maze20", None, "maze", kwargs, suite="rooms")
    for n_states in SUITE_CHAIN_STATES:
        kwargs = {"n_states": n_states}
        horizon = "chain" if n_states in LONG_CHAIN_STATES else None  # the long-horizon cell shares it
        tasks[f"gen-chain{n_states}"] = BenchTask(
            "HACL/StochasticChain-v0", "chain", None, "chain", kwargs, suite="chain", horizon=horizon
        )
    for name, env_id in (
        ("fourrooms", "HACL/MiniGrid-FourRooms-v0"),
        ("multiroom4", "HACL/MiniGrid-MultiRoom-N4-S5-v1"),
        ("multiroom6", "HACL/MiniGrid-MultiRoom-N6-v0"),
        ("doorkey8", "HACL/MiniGrid-DoorKey-8x8-v0"),
        ("keycorridor", "HACL/MiniGrid-KeyCorridorS3R3-v0"),
    ):
        for seed in SUITE_MINIGRID_SEEDS:
            tasks[f"gen-{name}-l{seed}"] = BenchTask(
                env_id, "minigrid", None, "minigrid", {"layout_seed": seed}, suite="minigrid"
            )
        for seed in SUITE_TUNING_MINIGRID_SEEDS:
            tasks[f"tune-{name}-l{seed}"] = BenchTask(
                env_id, "minigrid", None, "minigrid", {"layout_seed": seed}, tuning_for="minigrid"
            )
    return tasks


def suite_budget(task: str) -> int:
    """A suite task's frame budget (the long-horizon cell's too)."""
    spec = TASKS[task]
    return SUITE_BIG_BUDGET if spec.suite == "maze30" or spec.horizon == "maze40" else SUITE_BUDGET


def _long_tasks() -> dict[str, BenchTask]:
    tasks: dict[str, BenchTask] = {}
    for size, seeds in LONG_MAZE_SEEDS.items():
        for seed in seeds:
            kwargs = {"layout": robustness_layout(size, seed), "max_episode_steps": LONG_STEP_LIMITS[size]}
            tasks[f"long-maze{size}-s{seed}"] = BenchTask(
                f"HACL/Maze{size}-v0", f"maze{size}", None, "maze", kwargs, horizon=f"maze{size}"
            )
    for n_states in LONG_CHAIN_STATES:
        if f"gen-chain{n_states}" not in TASKS:
            tasks[f"long-chain{n_states}"] = BenchTask(
                "HACL/StochasticChain-v0", "chain", None, "chain", {"n_states": n_states}, horizon="chain"
            )
    for name, side, horizon in (
        *((kind, LONG_CORRIDOR_SIDE, "corridor") for kind in ("spiral", "zigzag")),
        *((f"tune-{kind}", LONG_TUNING_CORRIDOR_SIDE, "tuning") for kind in ("spiral", "zigzag")),
    ):
        generator = generate_spiral if name.endswith("spiral") else generate_zigzag
        kwargs = {"layout": generator(side).to_ascii(), "max_episode_steps": LONG_STEP_LIMITS["corridor"]}
        tasks[f"{name}{side}"] = BenchTask("HACL/Maze20-v0", "maze20", None, "maze", kwargs, horizon=horizon)
    # the 40 x 40 ones were declared on 2026-12-24, before any run on them, for the frozen-target
    # stall that the cell's 40 x 40 runs showed and no 30 x 30 tuning run did
    for size in (30, 40):
        for seed in LONG_TUNING_MAZE_SEEDS:
            kwargs = {"layout": robustness_layout(size, seed), "max_episode_steps": LONG_STEP_LIMITS[size]}
            task = BenchTask(f"HACL/Maze{size}-v0", f"maze{size}", None, "maze", kwargs, horizon="tuning")
            tasks[f"tune-maze{size}-s{seed}"] = task
    # the chains' tuning twin (fixed on 2026-12-24 before any change was tried on it; its first run
    # was scripts/chain_reach.py's diagnosis): 30 states, in neither the cell (40, 60) nor the suite
    # (17, 25, 40); run seeds 100 and up
    tasks[f"tune-chain{LONG_TUNING_CHAIN_STATES}"] = BenchTask(
        "HACL/StochasticChain-v0", "chain", None, "chain", {"n_states": LONG_TUNING_CHAIN_STATES}, horizon="tuning"
    )
    # the suite's rooms mazes have tuning twins too (generate_rooms seeds 100-103, never in the suite)
    for seed in LONG_TUNING_MAZE_SEEDS:
        kwargs = {"layout": rooms_layout(seed), "max_episode_steps": 500}
        tasks[f"tune-rooms-s{seed}"] = BenchTask("HACL/Maze20-v0", "maze20", None, "maze", kwargs, horizon="tuning")
    return tasks


def suite_methods(task: str) -> tuple[str, ...]:
    """The methods a suite task runs."""
    return SUITE_CHAIN_METHODS if TASKS[task].suite == "chain" else SUITE_METHODS


TASKS.update(_suite_tasks())
TASKS.update(_long_tasks())
#: the suite's tasks, in the order they are run (cheapest families first)
SUITE_TASKS = tuple(name for name, spec in TASKS.items() if spec.suite is not None)
#: the long-horizon cell's tasks and its tuning layouts
LONG_TASKS = tuple(name for name, spec in TASKS.items() if spec.horizon not in (None, "tuning"))
LONG_TUNING_TASKS = tuple(name for name, spec in TASKS.items() if spec.horizon == "tuning")
#: the generalisation suite's tuning twins (never in the suite)
SUITE_TUNING_TASKS = tuple(name for name, spec in TASKS.items() if spec.tuning_for is not None)
MINIGRID_TASKS = ("fourrooms", "multiroom4", "multiroom6", "doorkey8", "keycorridor")
POINTMAZE_TASKS = ("pointmaze15", "pointmaze-medium")
HEADLINE_TASKS = ("chain", "maze15", "maze20")
SCALE_TASKS = ("maze15", "maze20", "maze30", "maze40")

#: methods that apply to one task family only: HER needs a goal position, the planner a reward that
#: depends on where the agent is, and the recurrent agent is the chain's fair flat opponent
METHOD_FAMILIES: dict[str, tuple[str, ...]] = {
    "dqn-her": ("maze",),
    "hacl-plan": ("maze", "minigrid"),
    "hacl-explore": ("maze", "minigrid"),
    "hacl-warm": ("maze",),
    "hacl-warm-map": ("maze",),
    "hacl-warm-graph": ("maze",),
    "rppo-count": ("chain",),
    "hacl-sac": ("pointmaze",),
    "hacl-sac-her": ("pointmaze",),
    "hacl-tqc": ("pointmaze",),
    "sac": ("pointmaze",),
    "sac-her": ("pointmaze",),
    "tqc-her": ("pointmaze",),
    "sac-count": ("pointmaze",),
}
#: the methods a continuous-action task runs (the others are built for discrete actions)
CONTINUOUS_METHODS = ("hacl-sac", "hacl-sac-her", "hacl-tqc", "sac", "sac-her", "tqc-her", "sac-count")
#: methods that need the paper's preset of the task
PAPER_METHODS = ("hacl-paper",)


def task_supports(task: str, method: str) -> Optional[str]:
    """Why ``method`` does not run on ``task`` (``None`` if it does)."""
    spec = TASKS[task]
    families = METHOD_FAMILIES.get(method)
    if families is not None and spec.family not in families:
        return f"{method} runs on {' and '.join(families)} tasks only, not {task!r}"
    if spec.family == "pointmaze" and method not in CONTINUOUS_METHODS:
        return f"{task!r} has continuous actions; its methods are {list(CONTINUOUS_METHODS)}"
    if method in PAPER_METHODS and spec.paper_preset is None:
        return f"{task!r} has no paper preset for {method}"
    if method.startswith("hacl-warm") and spec.source is None:
        return f"{task!r} has no source task for hacl-warm to start from"
    return None
