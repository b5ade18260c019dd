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
