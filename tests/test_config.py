"""HACLConfig: the presets follow Table B.4, ablations are flags, bad values are refused by name."""

import math

import pytest

import sb3_hacl  # noqa: F401
from sb3_hacl.config import PRESETS, HACLConfig, apply_ablation, get_preset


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
