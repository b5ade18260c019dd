"""HC-exploit's model of the options (``config.exploit_model``): its counts, value iteration by hand, its use."""

import json

import numpy as np
import pytest
from conftest import corridor_learner

import sb3_hacl  # noqa: F401
from sb3_hacl.high_level import EXPLOIT, EXPLORE, MODEL_GREEDY_SHARE, MODEL_REFRESH, HighLevel
from sb3_hacl.option_model import OptionModel
from sb3_hacl.type_aliases import OptionReport


def _detour_model(gamma=0.9):
    """From START, slot 0 is reached for sure and pays nothing; from slot 0, slot 1 ends the episode with 10.
    Straight from START, slot 1 ends it with 1."""
    model = OptionModel(max_targets=3, gamma=gamma)
    start = model.start
    for _ in range(4):
        model.record(start, 0, reached=True, extrinsic=0.0, terminal=False)
        model.record(0, 1, reached=True, extrinsic=10.0, terminal=True)
        model.record(start, 1, reached=True, extrinsic=1.0, terminal=True)
    return model


def test_value_iteration_matches_a_hand_computation():
    q = _detour_model().q_values(n_live=2)
    # rows: slot 0, slot 1, START (the last); a pair never seen is -inf
    assert q[0].tolist() == [-np.inf, pytest.approx(10.0)]
    assert np.all(np.isneginf(q[1]))
    assert q[2].tolist() == [pytest.approx(0.9 * 10.0), pytest.approx(1.0)]  # the detour beats the direct 1


def test_an_option_that_fails_leaves_the_context_and_a_terminal_one_ends_the_value():
    model = OptionModel(max_targets=2, gamma=0.5)
    start = model.start
    model.record(start, 0, reached=True, extrinsic=0.0, terminal=False)
    model.record(start, 0, reached=False, extrinsic=0.0, terminal=False)  # half the time it stays at START
    model.record(0, 1, reached=False, extrinsic=4.0, terminal=True)
    q = model.q_values(n_live=2)
    assert q[0, 1] == pytest.approx(4.0)  # terminal: no future, reached or not
    # Q(START, 0) = 0.5 * (0.5 * V(0) + 0.5 * V(START)) with V(START) = Q(START, 0): Q = 0.25 * 4 / (1 - 0.25)
    assert q[2, 0] == pytest.approx(1.0 / 0.75)


def test_greedy_logits_choose_the_best_subgoal_with_the_greedy_share():
    logits = _detour_model().greedy_logits(n_live=2, greedy_share=0.9)
    probs = np.exp(logits) / np.exp(logits).sum(axis=1, keepdims=True)
    assert probs[2].tolist() == pytest.approx([0.9, 0.1])  # START: the detour
    assert probs[0].tolist() == pytest.approx([0.1, 0.9])
    assert probs[1].tolist() == [0.5, 0.5]  # nothing seen from slot 1: uniform
    assert not OptionModel(3, 0.9).greedy_logits(n_live=1, greedy_share=0.9).any()  # one slot: nothing to choose


def test_the_models_state_round_trips_as_json_and_bad_tables_are_refused():
    model = _detour_model()
    state = json.loads(json.dumps(model.state_dict(n_live=2)))
    copy = OptionModel(max_targets=3, gamma=0.9)
    copy.load_state_dict(state)
    assert np.array_equal(copy.q_values(2), model.q_values(2)) and np.array_equal(copy.count, model.count)
    bad = [
        ({**state, "n_live": 4}, "n_live must be an integer in 0..3"),
        ({**state, "count": [[1.0]]}, "'count' table has shape (1, 1)"),
        ({**state, "count": [[-1.0, 0.0]] * 3}, "whole numbers >= 0"),
        ({**state, "reached": [[9.0, 9.0]] * 3}, "'reached' counts must lie between 0 and the option counts"),
        ({**state, "reward": [[float("nan"), 0.0]] * 3}, "NaN or infinite"),
        ({k: v for k, v in state.items() if k != "terminal"}, "'terminal' table is missing"),
    ]
    for broken, message in bad:
        with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
            OptionModel(max_targets=3, gamma=0.9).load_state_dict(broken)


def test_with_optimism_an_under_tried_pair_is_worth_the_best_reward_over_one_minus_gamma():
    model = OptionModel(max_targets=3, gamma=0.9, optimism=2)
    start = model.start
    model.record(start, 0, reached=False, extrinsic=0.5, terminal=True)  # counted once: not yet known
    q = model.q_values(n_live=2)
    assert model.best_reward == 0.5
    assert q[2].tolist() == pytest.approx([5.0, 5.0])  # 0.5 / (1 - 0.9), both pairs of START under-tried
    assert q[0].tolist() == pytest.approx([5.0, 5.0])  # a context never reached is worth V_opt too
    model.record(start, 0, reached=False, extrinsic=0.5, terminal=True)  # counted twice: known, 0.5 and the end
    q = model.q_values(n_live=2)
    assert q[2, 0] == pytest.approx(0.5) and q[2, 1] == pytest.approx(5.0)
    # training shares the greedy share between the optimistic pair and the known one; the
    # greedy policy (the largest logit) takes the known one
    logits = model.greedy_logits(2, 0.9)[2]
    assert np.argmax(logits) == 0 and logits[1] == pytest.approx(logits[0], abs=1e-2)  # two slots: half each
    plain = OptionModel(max_targets=3, gamma=0.9)
    plain.record(start, 0, reached=False, extrinsic=0.5, terminal=True)
    assert np.argmax(plain.greedy_logits(2, 0.9)[2]) == 0 and np.isneginf(plain.q_values(2)[2, 1])


def test_with_optimism_and_no_reward_yet_the_least_counted_subgoal_is_tried_next():
    model = OptionModel(max_targets=4, gamma=0.9, optimism=3)
    start = model.start
    for subgoal in (0, 0, 1):
        model.record(start, subgoal, reached=True, extrinsic=0.0, terminal=False)

    # every value is 0 (no reward yet); the optimistic tie goes to the pair counted least: slot 2,
    # never tried; the known best is the lowest slot of those seen (0)
    def boosted(logits):
        return set(np.flatnonzero(logits > 0).tolist())

    logits = model.greedy_logits(3, 0.9)[3]
    assert boosted(logits) == {0, 2} and np.argmax(logits) == 0
    model.record(start, 2, reached=True, extrinsic=0.0, terminal=False)
    model.record(start, 2, reached=True, extrinsic=0.0, terminal=False)
    assert boosted(model.greedy_logits(3, 0.9)[3]) == {0, 1}  # now slot 1 (once) is counted least
    probs = np.exp(logits) / np.exp(logits).sum()
    assert probs[0] == pytest.approx(0.45, abs=1e-3) and probs[2] == pytest.approx(0.45, abs=1e-3)  # half the share each


def test_the_optimistic_models_best_reward_round_trips_and_is_checked():
    model = OptionModel(max_targets=3, gamma=0.9, optimism=2)
    model.record(model.start, 0, reached=True, extrinsic=3.0, terminal=False)
    state = json.loads(json.dumps(model.state_dict(n_live=2)))
    copy = OptionModel(max_targets=3, gamma=0.9, optimism=2)
    copy.load_state_dict(state)
    assert copy.best_reward == 3.0 and np.array_equal(copy.q_values(2), model.q_values(2))
    old = {k: v for k, v in state.items() if k != "best_reward"}  # a file of the first model: no best reward
    OptionModel(max_targets=3, gamma=0.9).load_state_dict(old)
    for bad in (-1.0, float("inf"), "3", True):
        with pytest.raises(ValueError, match="best_reward must be a finite number >= 0"):
            OptionModel(max_targets=3, gamma=0.9).load_state_dict({**state, "best_reward": bad})


def test_exploit_optimism_needs_the_model_and_a_whole_number():
    from sb3_hacl.config import HACLConfig

    with pytest.raises(ValueError, match="exploit_optimism=2 needs exploit_model=True"):
        HACLConfig(exploit_optimism=2)
    with pytest.raises((TypeError, ValueError), match="exploit_optimism"):
        HACLConfig(exploit_model=True, exploit_optimism=-1)
    learner = corridor_learner(n_explore=1, exploit_model=True, exploit_optimism=2)
    assert learner.option_model is not None and learner.option_model.optimism == 2


def _option(role, previous, subgoal, reached, extrinsic=0.0, terminated=False):
    return OptionReport(
        role=role, target=0, target_macro=3 if role == EXPLORE else -1, previous=previous, action=subgoal, n_live=4,
        extrinsic=extrinsic, reached=reached, target_reached=False, steps=3, hl_end=terminated, hl_terminal=terminated,
        next_previous=subgoal if reached else previous, subgoal=subgoal, episode_end=terminated, terminated=terminated,
    )  # fmt: skip


def test_hc_exploit_follows_the_model_of_the_explorers_options_and_its_actor_critic_is_left():
    learner = corridor_learner(n_explore=1, exploit_model=True)
    start = learner.config.max_targets
    # explorers only: from START to slot 2, then slot 3 pays 5 and ends the episode; slot 1 pays nothing
    for _ in range(MODEL_REFRESH // 2):
        learner.apply_option(0, _option(EXPLORE, start, 2, True))
        learner.apply_option(0, _option(EXPLORE, 2, 3, True, extrinsic=5.0, terminated=True))
    exploit = learner.conductors[EXPLOIT]
    assert learner.option_model.count[start, 2] == MODEL_REFRESH // 2
    rng = np.random.default_rng(0)
    assert exploit.act(0, start, 4, rng, deterministic=True) == 2 and exploit.act(0, 2, 4, rng, deterministic=True) == 3
    assert exploit.probabilities(0, start, 4)[2] == pytest.approx(MODEL_GREEDY_SHARE)
    assert exploit.values[0, 2] == pytest.approx(5.0)
    before = exploit.logits.copy()
    learner.apply_option(1, _option(EXPLOIT, start, 1, True, terminated=True))  # an exploiter's option: counted, no A2C step
    assert np.array_equal(exploit.logits, before) and learner.option_model.count[start, 1] == 1


def test_without_the_flag_there_is_no_model_and_hc_exploit_learns_by_its_actor_critic():
    learner = corridor_learner(n_explore=1)
    assert learner.option_model is None
    start = learner.config.max_targets
    learner.apply_option(1, _option(EXPLOIT, start, 1, True, extrinsic=1.0, terminated=True))
    assert learner.conductors[EXPLOIT].logits[0, start, 1] > 0


def test_the_model_is_saved_with_the_learner_and_refused_where_the_config_has_none():
    learner = corridor_learner(n_explore=1, exploit_model=True)
    start = learner.config.max_targets
    learner.apply_option(0, _option(EXPLORE, start, 2, True))
    state = json.loads(json.dumps(learner.state_dict()["statistics"]))
    copy = corridor_learner(n_explore=1, exploit_model=True)
    copy._load_statistics_state_dict(state)
    assert np.array_equal(copy.option_model.count, learner.option_model.count) and copy._model_records == 1
    with pytest.raises(ValueError, match="option model, but its config's exploit_model is off"):
        corridor_learner(n_explore=1)._load_statistics_state_dict(state)
    restored = HighLevel.from_state_dict(learner.state_dict())
    assert np.array_equal(restored.option_model.count, learner.option_model.count)
