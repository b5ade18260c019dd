"""HACLConfig: the presets follow Table B.4, ablations are flags, bad values are refused by name."""

import math
import pathlib

import pytest

import sb3_hacl
from sb3_hacl.config import HACLConfig, apply_ablation
from sb3_hacl.presets import PRESETS, get_preset


def test_presets_follow_table_b4():
    chain, maze15, maze20, mr = (PRESETS[k] for k in ("chain-paper", "maze15-paper", "maze20-paper", "montezuma-paper"))
    assert (chain.delta, chain.initial_targets, chain.expand_count, chain.sample_window, chain.success_threshold) == (
        0,
        2,
        1,
        2,
        0.2,
    )
    assert chain.decision_budget == {"base": 10_000, "factor": 2.0} and chain.n_explore == 4
    assert (maze15.delta, maze15.initial_targets, maze15.expand_count, maze15.success_threshold) == (math.sqrt(2), 6, 3, 0.5)
    assert maze15.decision_budget is None and maze15.n_explore == 2 and maze20.n_explore == 3
    assert (mr.delta, mr.clip_length, mr.expand_count, mr.success_threshold, mr.decision_budget, mr.n_explore) == (
        20,
        30,
        2,
        0.4,
        2500,
        1,
    )
    assert (mr.option_steps, mr.c3) == (300, 0.0)
    for config in (chain, maze15, maze20, mr):
        assert (config.alpha, config.gamma, config.entropy, config.c1, config.c2) == (0.5, 0.99, 0.02, 2.0, 5.0)


def test_ablations_are_flags():
    base = get_preset("maze15")
    assert apply_ablation(base, "noabs").delta == 0.0
    assert apply_ablation(base, "no2hl").n_explore == 0
    assert apply_ablation(base, "random").conductor == "random"
    with pytest.raises(ValueError, match="ablation"):
        apply_ablation(base, "nocl")


@pytest.mark.parametrize(
    "changes, match",
    [
        ({"delta": -1}, "delta"),
        ({"success_threshold": 0}, "success_threshold"),
        ({"max_targets": 1000}, "max_targets"),
        ({"initial_targets": 100}, "initial_targets"),
        ({"goal_encoding": "pixels"}, "goal_encoding"),
        ({"alpha": 0}, "alpha"),
        ({"option_steps": 0}, "option_steps"),
        ({"decision_budget": {"base": 10, "speed": 2}}, "decision_budget"),
        ({"fixed_targets": (0, 1)}, "fixed_graph"),
        ({"no_such_parameter": 1}, "no_such_parameter"),
    ],
)
def test_bad_config_is_rejected_by_name(changes, match):
    with pytest.raises((ValueError, TypeError), match=match):
        HACLConfig().replace(**changes)


def _preset_folder(tmp_path, **files):
    import json
    import shutil

    from sb3_hacl.presets import PRESET_FORMAT

    shutil.copy(pathlib.Path(sb3_hacl.config.__file__).parent / "presets" / "groups.json", tmp_path / "groups.json")
    for name, presets in files.items():
        (tmp_path / f"{name}.json").write_text(json.dumps({"format": PRESET_FORMAT, "presets": presets}))
    return tmp_path


def test_the_presets_are_the_shipped_data_files_with_bases_and_groups():
    from sb3_hacl.presets import PAPER_PRESETS, TASK_PRESETS

    assert sorted(PAPER_PRESETS) == ["chain-paper", "maze15-paper", "maze20-paper", "montezuma-paper"]
    assert PRESETS["maze20-paper"] == PAPER_PRESETS["maze15-paper"].replace(n_explore=3)
    plan = PRESETS["maze15-plan"]
    assert plan.planning and plan.seed_episodes == 5 and plan.conductor_lr == 0.5  # groups "ours", then "planning"
    assert PRESETS["pointmaze"] == plan.replace(delta=1.0, option_steps=100)
    assert TASK_PRESETS["HACL/Maze15-v0"] == "maze15" and TASK_PRESETS["ALE/MontezumaRevenge-v5"] == "montezuma"


def test_a_preset_file_that_is_wrong_is_refused_naming_it(tmp_path):
    from sb3_hacl.presets import load_presets

    presets, _, files = load_presets(_preset_folder(tmp_path, mine={"a": {"fields": {"delta": 3.0}}, "b": {"base": "a"}}))
    assert presets["b"].delta == 3.0 and files["b"] == "mine.json"
    cases = {
        "unknown base 'nope'": {"x": {"base": "nope"}},
        "unknown group 'nope'": {"x": {"groups": ["nope"]}},
        "form a cycle": {"x": {"base": "y"}, "y": {"base": "x"}},
        "unknown HACL parameter": {"x": {"fields": {"detla": 1.0}}},
    }
    for i, (message, presets) in enumerate(cases.items()):
        folder = tmp_path / str(i)
        folder.mkdir()
        with pytest.raises((ValueError, TypeError), match=message):
            load_presets(_preset_folder(folder, bad=presets))
    twice = tmp_path / "twice"
    twice.mkdir()
    with pytest.raises(ValueError, match=r"preset file two.json: preset 'a' is defined in one.json already"):
        load_presets(_preset_folder(twice, one={"a": {}}, two={"a": {}}))
    (twice / "two.json").write_text("{}")
    with pytest.raises(ValueError, match=r"preset file two\.json: not a sb3-hacl/presets file"):
        load_presets(twice)
