"""The conductors (Eqs. 3-5) and how the learner trains them: A2C steps by hand, bootstraps, per-role queues, expansion."""

import dataclasses
import math

import numpy as np
import pytest
from conftest import corridor_learner

import sb3_hacl  # noqa: F401
from sb3_hacl.conductor import Decision, RandomConductor, TabularConductor
from sb3_hacl.high_level import EXPLOIT, EXPLORE, HighLevel
from sb3_hacl.type_aliases import OptionReport


def test_a2c_update_matches_a_hand_computation():
    conductor = TabularConductor(max_targets=3, n_target_contexts=1, learning_rate=0.5, gamma=0.9, entropy=0.0)
    conductor.update([Decision(0, 3, 1, 2, 1.0), Decision(0, 1, 0, 2, 2.0)], bootstrap=0.0)
    # second decision first: R = 2, V = 0 -> advantage 2, probs (0.5, 0.5)
    assert conductor.logits[0, 1, :2].tolist() == pytest.approx([0.5 * 2 * 0.5, -0.5 * 2 * 0.5])
    assert conductor.values[0, 1] == pytest.approx(1.0)
    # first: R = 1 + 0.9 * 2 = 2.8
    assert conductor.logits[0, 3, :2].tolist() == pytest.approx([-0.5 * 2.8 * 0.5, 0.5 * 2.8 * 0.5])
    assert conductor.logits[0, 3, 2] == 0.0  # a masked slot is untouched
    assert conductor.values[0, 3] == pytest.approx(1.4)


def test_entropy_pulls_towards_uniform_and_greedy_acts_on_live_slots():
    conductor = TabularConductor(max_targets=4, n_target_contexts=1, learning_rate=1.0, gamma=0.9, entropy=1.0)
    conductor.logits[0, 0, :3] = [2.0, 0.0, 0.0]
    conductor.values[0, 0] = 0.0
    conductor.update([Decision(0, 0, 1, 3, 0.0)])  # zero advantage: only the entropy term acts
    assert conductor.logits[0, 0, 0] < 2.0
    conductor.logits[0, 0, 3] = 50.0  # not live
    assert conductor.act(0, 0, 3, np.random.default_rng(0), deterministic=True) == 0
    draws = {conductor.act(0, 0, 3, np.random.default_rng(s)) for s in range(100)}
    assert draws <= {0, 1, 2}
    assert {RandomConductor(4, 1, 1.0, 0.9, 0.0).act(0, 0, 3, np.random.default_rng(s)) for s in range(60)} == {0, 1, 2}


def test_learner_expands_on_successful_explore_episodes():
    learner = corridor_learner(n_explore=1, success_window=2, success_threshold=0.5)
    graph = learner.graph
    graph.update(np.array([[7.0, 1.0], [9.0, 1.0], [11.0, 1.0]]))  # more macro-states beyond
    report = OptionReport(
        role=EXPLORE,
        target=3,
        target_macro=3,
        previous=8,
        action=3,
        n_live=4,
        extrinsic=0.0,
        reached=True,
        target_reached=True,
        steps=5,
        hl_end=True,
        hl_terminal=True,
        next_previous=3,
    )
    assert learner.apply_option(0, report) == ()
    assert learner.apply_option(0, report, frames=99) == (5,)
    assert learner.targets.history[-1].frames == 99
    assert learner.conductors[EXPLORE].updates == 2


@pytest.mark.parametrize("terminal", [True, False])
def test_the_conductor_bootstraps_from_the_next_state_only_if_the_high_level_episode_goes_on(terminal):
    import copy

    learner = corridor_learner(n_explore=0)
    conductor = learner.conductors[EXPLOIT]
    conductor.values[:] = 5.0  # a value the update would carry over if it bootstrapped
    expected = copy.deepcopy(conductor)
    start = learner.config.max_targets
    report = OptionReport(
        role=EXPLOIT,
        target=0,
        target_macro=0,
        previous=start,
        action=1,
        n_live=len(learner.targets),
        extrinsic=1.0,
        reached=True,
        target_reached=False,
        steps=3,
        hl_end=True,
        hl_terminal=terminal,
        next_previous=1,
    )
    learner.apply_option(0, report)
    bootstrap = 0.0 if terminal else expected.value(0, 1)
    expected.update([Decision(0, start, 1, len(learner.targets), 1.0)], bootstrap)
    assert np.array_equal(conductor.values, expected.values) and np.array_equal(conductor.logits, expected.logits)


def test_each_conductor_trains_only_on_its_own_roles_decisions():
    """An explore decision still pending when the same env reports an exploit episode's end stays with HC-explore."""
    learner = corridor_learner(n_explore=1)
    common = {"previous": 0, "extrinsic": 0.0, "reached": False, "target_reached": False, "steps": 1, "next_previous": 0}
    explore = OptionReport(
        role=EXPLORE, target=2, target_macro=2, action=1, n_live=3, hl_end=False, hl_terminal=False, **common
    )
    exploit = OptionReport(role=EXPLOIT, target=0, target_macro=0, action=0, n_live=3, hl_end=True, hl_terminal=True, **common)
    learner.apply_option(0, explore)
    learner.apply_option(0, exploit)
    assert learner.conductors[EXPLOIT].updates == 1 and learner.conductors[EXPLORE].updates == 0
    learner.apply_option(0, dataclasses.replace(explore, hl_end=True, hl_terminal=True))
    assert learner.conductors[EXPLORE].updates == 1  # both explore decisions, none of exploit's


def test_normalised_advantage_step_by_hand():
    conductor = TabularConductor(2, 1, learning_rate=0.5, gamma=0.9, entropy=0.0, normalize_advantage=True)
    conductor.update([Decision(0, 0, 0, 2, 10.0)])
    rms = math.sqrt(0.99 * 1.0 + 0.01 * 100.0)
    assert conductor.advantage_rms == pytest.approx(rms)
    assert conductor.logits[0, 0, :2].tolist() == pytest.approx([0.5 * (10 / rms) * 0.5, -0.5 * (10 / rms) * 0.5])
    assert conductor.values[0, 0] == pytest.approx(5.0)  # the critic learns on the raw return


def test_without_seeding_walks_the_executors_first_trajectory_seeds_the_target_set():
    from sb3_hacl import expand_targets
    from sb3_hacl.presets import get_preset

    walk = np.array([[1.0, 1.0], [2.0, 1.0], [3.0, 1.0], [4.0, 1.0], [5.0, 1.0]])
    learner = HighLevel(get_preset("maze15").replace(seed_episodes=0, initial_targets=2))
    assert not learner.ready
    learner.apply_trajectory(walk, clip_length=0)
    assert learner.ready and learner.targets.history[0].reason == "initial"
    assert learner.targets.targets == expand_targets(learner.graph, [], 2)
    seeded = HighLevel(get_preset("maze15"))  # seeding walks to come: the executor's steps only grow the graph
    seeded.apply_trajectory(walk, clip_length=0)
    assert seeded.graph.n_macros > 0 and not seeded.ready


def test_imitation_steps_towards_decisions_that_beat_the_critic_and_leaves_the_others():
    conductor = TabularConductor(max_targets=3, n_target_contexts=1, learning_rate=0.5, gamma=0.9, entropy=1.0)
    conductor.values[0, 1] = 5.0  # the second decision's R = 2 is below it: left alone
    assert conductor.imitate([Decision(0, 3, 1, 2, 1.0), Decision(0, 1, 0, 2, 2.0)]) == 1
    assert conductor.logits[0, 1].tolist() == [0.0, 0.0, 0.0] and conductor.values[0, 1] == 5.0
    # the first: R = 1 + 0.9 * 2 = 2.8 against V = 0; no entropy term even with entropy = 1
    assert conductor.logits[0, 3, :2].tolist() == pytest.approx([-0.5 * 2.8 * 0.5, 0.5 * 2.8 * 0.5])
    assert conductor.values[0, 3] == pytest.approx(1.4) and conductor.updates == 0


def _explorer_report(subgoal, extrinsic=0.0, episode_end=False, previous=8):
    return OptionReport(
        role=EXPLORE, target=3, target_macro=3, previous=previous, action=None, n_live=4, extrinsic=extrinsic,
        reached=True, target_reached=False, steps=4, hl_end=episode_end, hl_terminal=episode_end,
        next_previous=previous, planned=True, subgoal=subgoal, episode_end=episode_end,
    )  # fmt: skip


@pytest.mark.parametrize("imitation", [True, False])
def test_with_exploit_imitation_hc_exploit_learns_from_an_explorers_rewarded_episode(imitation):
    learner = corridor_learner(n_explore=1, exploit_imitation=imitation)
    exploit = learner.conductors[EXPLOIT]
    learner.apply_option(0, _explorer_report(3))
    assert not exploit.logits.any()  # nothing before the real episode ends
    learner.apply_option(0, _explorer_report(None, extrinsic=1.0))  # no slot (a probe): its reward joins the one before
    learner.apply_option(0, _explorer_report(0, extrinsic=2.0, episode_end=True, previous=3))
    if not imitation:
        assert not exploit.logits.any() and not exploit.values.any()
        return
    start = learner.config.max_targets
    assert exploit.values[0, 3] > 0 and exploit.values[0, start] > 0  # both decisions beat a zero critic
    assert np.argmax(exploit.logits[0, start, :4]) == 3 and np.argmax(exploit.logits[0, 3, :4]) == 0
    assert not learner._imitation  # the episode's decisions are gone with it
