"""The generalisation suite: fixed tasks nobody tuned on, and a verdict that can fail."""

from sb3_hacl.envs.maze_layout import generate_rooms
from sb3_hacl_bench.suite import suite_section, verdict
from sb3_hacl_bench.tasks import SUITE_TASKS, TASKS, suite_budget, suite_methods


def _cells(task, method, frames):
    return [{"seed": seed, "frames_to_solve": f, "budget": 2_000_000} for seed, f in enumerate(frames)]


def test_the_suite_is_the_fixed_one_and_uses_no_tuning_or_shipped_seed():
    spec = {name: TASKS[name] for name in SUITE_TASKS}
    assert len(spec) == 5 + 2 + 3 + 15
    assert {s.suite for s in spec.values()} == {"maze15", "maze20", "maze30", "rooms", "chain", "minigrid"}
    for name in SUITE_TASKS:
        digits = [int(part[1:]) for part in name.split("-") if part[:1] in "sl" and part[1:].isdigit()]
        assert all(seed >= 3000 for seed in digits), name  # tuning seeds are 100-103, robustness 1000-2009
    assert suite_budget("gen-maze30-s5000") == 5_000_000 and suite_budget("gen-maze15-s3000") == 2_000_000
    assert "rppo-count" in suite_methods("gen-chain40") and "rppo-count" not in suite_methods("gen-rooms-s6000")


def test_rooms_layouts_are_reproducible_rooms_with_doors():
    a, b = generate_rooms(4, 4, 6000), generate_rooms(4, 4, 6000)
    assert a.to_ascii() == b.to_ascii() and a.shape == (21, 21)
    assert a.shortest_path_length() > 0 and (~a.walls).sum() == 16 * 16 + 15  # 16 rooms, a spanning tree of doors


def test_the_verdict_says_where_auto_loses():
    task = "gen-maze15-s3000"
    cells = {
        (task, "hacl-auto"): _cells(task, "hacl-auto", [100_000, 100_000, 120_000]),
        (task, "ppo-count"): _cells(task, "ppo-count", [50_000, None, 50_000]),
        ("maze15", "hacl-auto"): _cells("maze15", "hacl-auto", [100_000] * 3),
        ("maze15", "hacl-plan"): _cells("maze15", "hacl-plan", [70_000] * 3),
    }
    lines, rows = suite_section(cells)
    judged = rows[-1]
    assert judged["fractions"]["maze15"]["met"]  # 3/3 against 2/3
    assert not judged["medians"][task]["met"] and not judged["medians_met"]  # 100k against 50k
    assert not judged["presets"]["maze15"]["met"] and judged["presets"]["maze15"]["ratio"] > 1.4
    text = "\n".join(lines)
    assert "**not met**" in text and "Not run yet" in text
    assert f"{task}/ppo-rnd (0 seeds)" in text  # a method missing where others ran is said
    assert verdict([], [], {})["median_share"] is None


def test_the_verdict_names_a_tie_at_never_and_the_baselines_that_did_not_run():
    task = "gen-chain40"
    cells = {
        (task, "hacl-auto"): _cells(task, "hacl-auto", [None, None, 900_000]),
        (task, "ppo-count"): _cells(task, "ppo-count", [None, None, None]),
    }
    lines, rows = suite_section(cells)
    judged = rows[-1]
    assert judged["medians"][task]["met"] and judged["medians"][task]["both_never"]
    assert judged["fractions"]["chain"]["not_run"] == ["ppo-rnd", "rppo-count"]
    text = "\n".join(lines)
    assert "1 of them a tie at never" in text
    assert "(not run: PPO + RND, RecurrentPPO + count bonus)" in text


def test_auto_chooses_the_grid_delta_on_every_suite_task():
    """The suite's runs were made before the delta rule counted typical steps; both rules choose these."""
    import math

    import gymnasium as gym

    from sb3_hacl.auto import choose_config, measure_env

    for name in SUITE_TASKS:
        spec = TASKS[name]
        config = choose_config(measure_env(gym.make(spec.env_id, **spec.env_kwargs))[0]).config
        expected = 0.0 if spec.suite == "chain" else math.sqrt(2)
        assert config.delta == expected and config.option_steps == 40, name


def test_the_long_horizon_cell_is_fixed_apart_from_its_tuning_layouts():
    """Issue 40's cell: 5 + 5 unseen generated layouts, two chains, two corridors of 150+ steps."""
    import numpy as np

    from sb3_hacl.envs.maze_layout import parse_layout
    from sb3_hacl_bench.tasks import LONG_TASKS, LONG_TUNING_TASKS

    families = {}
    for name in LONG_TASKS:
        families.setdefault(TASKS[name].horizon, []).append(name)
    assert {family: len(names) for family, names in families.items()} == {"maze30": 5, "maze40": 5, "chain": 2, "corridor": 2}
    assert sorted(TASKS[name].env_kwargs["n_states"] for name in families["chain"]) == [40, 60]
    assert "gen-chain40" in families["chain"]  # shared with the generalisation suite
    # the chains' tuning twin is a length that neither the cell nor the suite has
    tuning_chains = [TASKS[name].env_kwargs["n_states"] for name in LONG_TUNING_TASKS if TASKS[name].family == "chain"]
    chains_elsewhere = {spec.env_kwargs.get("n_states") for name, spec in TASKS.items() if name not in LONG_TUNING_TASKS}
    assert tuning_chains == [30] and not chains_elsewhere & set(tuning_chains)
    assert suite_budget("long-maze40-s9000") == 5_000_000 and suite_budget("long-maze30-s8000") == 2_000_000
    layouts = {}
    for name in (*LONG_TASKS, *LONG_TUNING_TASKS):
        kwargs = TASKS[name].env_kwargs
        if "layout" in kwargs:
            layouts[name] = kwargs["layout"]
            layout = parse_layout(kwargs["layout"])
            assert kwargs["max_episode_steps"] > 3 * layout.shortest_path_length(), name
    # the cell's layouts are none of the tuning ones nor of any other benchmark task
    others = {spec.env_kwargs.get("layout") for name, spec in TASKS.items() if name not in layouts}
    assert len(set(layouts.values())) == len(layouts) and not others & set(layouts.values())
    for name in families["corridor"]:
        layout = parse_layout(layouts[name])
        free = ~layout.walls
        assert layout.shortest_path_length() >= 150 and free.sum() == layout.shortest_path_length() + 1, name
        around = sum(np.roll(free, shift, axis) for shift in (1, -1) for axis in (0, 1))
        assert (around[free] <= 2).all(), name  # one corridor, no branch


def test_the_corridor_generators_give_one_corridor_at_every_side():
    import numpy as np

    from sb3_hacl.envs.maze_layout import generate_spiral, generate_zigzag

    for side in range(5, 32):
        for generate in (generate_spiral, generate_zigzag):
            layout = generate(side)
            free = ~layout.walls
            around = sum(np.roll(free, shift, axis) for shift in (1, -1) for axis in (0, 1))
            assert (around[free] <= 2).all() and free.sum() == layout.shortest_path_length() + 1, (generate, side)
    assert generate_spiral(21).shortest_path_length() == 198  # the spiral: a 198-step path
    for generate in (generate_spiral, generate_zigzag):
        try:
            generate(4)
        except ValueError as error:
            assert "size must be >= 5" in str(error)
        else:
            raise AssertionError(f"{generate.__name__}(4) did not refuse")


def test_the_minigrid_tuning_twins_are_apart_from_the_suite():
    """Changes for the suite's MiniGrid family are tried on layout seeds of the tuning range only."""
    from sb3_hacl_bench.tasks import SUITE_TUNING_TASKS

    assert SUITE_TUNING_TASKS and not set(SUITE_TUNING_TASKS) & set(SUITE_TASKS)
    suite_ids = {TASKS[name].env_id for name in SUITE_TASKS if TASKS[name].suite == "minigrid"}
    for name in SUITE_TUNING_TASKS:
        spec = TASKS[name]
        assert spec.tuning_for == "minigrid" and spec.suite is None and spec.horizon is None, name
        assert spec.env_id in suite_ids and 100 <= spec.env_kwargs["layout_seed"] <= 103, name
    seeds = {TASKS[name].env_kwargs["layout_seed"] for name in SUITE_TASKS if TASKS[name].suite == "minigrid"}
    assert seeds.isdisjoint(TASKS[name].env_kwargs["layout_seed"] for name in SUITE_TUNING_TASKS)


def test_the_report_names_the_auto_cells_run_before_stall_fill():
    old, new = {"stall_draw": 100, "stall_fill": False}, {"stall_draw": 100, "stall_fill": True}
    line = {"stall_draw": 0, "stall_fill": False}  # a line takes neither: current, not stale
    cells = {
        ("gen-maze15-s3000", "hacl-auto"): [{**r, "config": old} for r in _cells("", "", [60_000] * 3)],
        ("gen-maze20-s4000", "hacl-auto"): [{**r, "config": new} for r in _cells("", "", [80_000] * 3)],
        ("gen-chain17", "hacl-auto"): [{**r, "config": line} for r in _cells("", "", [70_000] * 3)],
    }
    text = "\n".join(suite_section(cells)[0])
    stale = next(entry for entry in text.splitlines() if "before it took `stall_fill`" in entry)
    assert "gen-maze15-s3000" in stale and "gen-maze20-s4000" not in stale and "gen-chain17" not in stale
