"""The executor's observation layouts: flat is the Dict in sorted key order, auto picks by the space."""

import numpy as np
import pytest
from conftest import corridor_learner

import sb3_hacl  # noqa: F401
from sb3_hacl.config import HACLConfig


def test_flat_layout_is_the_dict_in_sorted_key_order_and_its_fast_path_agrees():
    from gymnasium import spaces as gym_spaces

    from sb3_hacl.wrappers.observation import ExecutorObservation, GoalEncoder

    learner = corridor_learner(goal_encoding="relative", goal_scale=0.5)
    encoder = GoalEncoder("relative", 16, 2, 0.5)
    goal_spaces = encoder.spaces()
    position = np.array([2.0, 1.0])
    for task_space, observations in (
        (gym_spaces.Discrete(7), range(7)),
        (gym_spaces.Box(-2.0, 2.0, (3,), dtype=np.float32), [np.array([0.5, -1.0, 2.0], np.float32)]),
    ):
        flat = ExecutorObservation("flat", task_space, goal_spaces)
        as_dict = ExecutorObservation("dict", task_space, goal_spaces)
        # CombinedExtractor concatenates the Dict space's keys in their (sorted) order
        assert list(as_dict.space.spaces) == ["achieved_goal", "desired_goal", "observation"]
        for observation in observations:
            fast = flat.build(observation, encoder, learner, 1, position, 0)
            keyed = as_dict.build(observation, encoder, learner, 1, position, 0)
            expected = np.concatenate(
                [keyed["achieved_goal"], keyed["desired_goal"], gym_spaces.flatten(task_space, observation)]
            ).astype(np.float32)
            assert fast.dtype == np.float32 and np.array_equal(fast, expected)
            assert np.array_equal(flat.make(observation, keyed["desired_goal"], keyed["achieved_goal"]), expected)
            assert flat.space.contains(fast)
    assert keyed["desired_goal"].tolist() == [0.5, 0.0]  # (macro at x = 3) - (agent at x = 2), times 0.5


def test_auto_layout_is_flat_for_vectors_and_dict_for_images():
    from gymnasium import spaces as gym_spaces

    from sb3_hacl.wrappers.observation import resolve_observation_layout

    assert resolve_observation_layout("auto", gym_spaces.Discrete(5)) == "flat"
    assert resolve_observation_layout("auto", gym_spaces.MultiDiscrete([2, 3])) == "flat"
    assert resolve_observation_layout("auto", gym_spaces.Box(0, 1, (4,))) == "flat"
    assert resolve_observation_layout("auto", gym_spaces.Box(0, 255, (84, 84, 1), dtype=np.uint8)) == "dict"
    assert resolve_observation_layout("dict", gym_spaces.Discrete(5)) == "dict"
    with pytest.raises(ValueError, match="observation_layout"):
        HACLConfig(observation_layout="flattened")


def test_the_absolute_encoding_gives_positions_that_her_can_relabel():
    from sb3_hacl.wrappers.observation import GoalEncoder

    learner = corridor_learner(goal_encoding="absolute", goal_scale=0.5)  # macro-states at x = 1, 3, 5, 7
    encoder = GoalEncoder("absolute", 16, 2, 0.5)
    desired, achieved = encoder.encode(learner, 2, np.array([2.0, 1.0]), 0)
    assert desired.tolist() == [2.5, 0.5] and achieved.tolist() == [1.0, 0.5]  # (5, 1) and (2, 1), times 0.5
    # a later achieved goal is a valid desired one: reached where the nearest macro-states agree
    later = np.array([[2.6, 0.5], [1.4, 0.5]])
    assert encoder.reached(learner, later, np.stack([desired, desired])).tolist() == [True, False]
    # the origin is a position like any other, not "no goal"
    learner.graph.update(np.array([[0.0, 0.0]]))
    assert encoder.reached(learner, np.zeros((1, 2)), np.zeros((1, 2))).tolist() == [True]
    with pytest.raises(ValueError, match="absolute"):
        GoalEncoder("polar", 16, 2, 0.5)


def test_a_dict_task_observation_is_flattened_inside_the_dict_layout():
    from gymnasium import spaces as gym_spaces

    from sb3_hacl.wrappers.observation import ExecutorObservation, GoalEncoder

    task_space = gym_spaces.Dict({"a": gym_spaces.Box(-1.0, 1.0, (2,)), "b": gym_spaces.Box(-1.0, 1.0, (3,))})
    encoder = GoalEncoder("absolute", 16, 2, 1.0)
    layout = ExecutorObservation("dict", task_space, encoder.spaces())
    assert layout.space["observation"] == gym_spaces.flatten_space(task_space)  # SB3 takes no Dict in a Dict
    observation = {"a": np.array([0.1, 0.2], np.float32), "b": np.array([0.3, 0.4, 0.5], np.float32)}
    built = layout.build(observation, encoder, corridor_learner(goal_encoding="absolute"), 1, np.array([2.0, 1.0]), 0)
    assert built["observation"].tolist() == pytest.approx([0.1, 0.2, 0.3, 0.4, 0.5])
    batch = np.empty(2, dtype=object)
    batch[0], batch[1] = observation, observation
    made = layout.make_batch(batch, np.zeros((2, 2)), np.zeros((2, 2)))
    assert made["observation"].shape == (2, 5)


def test_goal_clip_gives_a_far_subgoal_in_its_direction_at_the_clip_distance():
    from sb3_hacl.wrappers.observation import GoalEncoder

    learner = corridor_learner(goal_encoding="relative", goal_scale=0.5)  # macro-states at x = 1, 3, 5, 7 (y = 1)
    clipped = GoalEncoder("relative", 16, 2, 0.5, clip=2.0)
    plain = GoalEncoder("relative", 16, 2, 0.5)
    agent = np.array([1.0, 1.0])
    far, _ = clipped.encode(learner, 3, agent, 0)  # (7, 1) - (1, 1) = (6, 0): longer than 2
    assert far.tolist() == [1.0, 0.0]  # (2, 0) times 0.5
    assert plain.encode(learner, 3, agent, 0)[0].tolist() == [3.0, 0.0]
    near, _ = clipped.encode(learner, 1, np.array([2.0, 1.0]), 0)  # (3, 1) - (2, 1): within the clip, unchanged
    assert near.tolist() == plain.encode(learner, 1, np.array([2.0, 1.0]), 0)[0].tolist() == [0.5, 0.0]
    diagonal, _ = clipped.encode(learner, 3, np.array([4.0, 5.0]), 0)  # (3, -4): length 5, clipped to 2
    assert diagonal.tolist() == pytest.approx([0.6, -0.8])  # (1.2, -1.6) times 0.5
    with pytest.raises(ValueError, match=r"goal_clip=2\.0 needs goal_encoding='relative'"):
        GoalEncoder("absolute", 16, 2, 0.5, clip=2.0)
    with pytest.raises(ValueError, match="goal_clip=3 needs goal_encoding='relative'"):
        HACLConfig(goal_encoding="onehot", goal_clip=3)
    with pytest.raises(ValueError, match="goal_clip"):
        HACLConfig(goal_encoding="relative", goal_clip=-1.0)
