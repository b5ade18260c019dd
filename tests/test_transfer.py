"""A trained agent's knowledge reused: warm starts on a moved goal, and the moved-goal task."""

import numpy as np
import pytest
import torch
from conftest import small_hacl

from sb3_hacl.envs.maze_layout import parse_layout
from sb3_hacl_bench.tasks import MOVED_GOAL, TASKS, moved_goal_layout, task_supports


@pytest.fixture(scope="module")
def trained():
    agent = small_hacl(n_envs=2)
    agent.learn(agent.seed_graph() + 1500)
    agent.learner.best_reward, agent.learner.best_reward_position = 1.0, (8.0, 5.0)
    yield agent
    agent.close()


def test_transfer_takes_the_graph_targets_conductors_and_executor_and_forgets_the_reward(trained):
    moved = small_hacl(n_envs=2, seed=3)
    moved.transfer_from(trained.policy(), keep_curriculum=True, keep_executor=True)
    assert moved.frames == 0 and moved.learner.seed_frames == 0
    assert moved.learner.graph == trained.learner.graph
    assert moved.learner.targets.targets == trained.learner.targets.targets
    for role, conductor in trained.learner.conductors.items():
        assert np.array_equal(moved.learner.conductors[role].logits, conductor.logits)
    assert all(
        torch.equal(a, b) for a, b in zip(moved.model.policy.parameters(), trained.model.policy.parameters(), strict=True)
    )
    assert moved.learner.best_reward_position is None and moved.learner.reward_macro() < 0
    moved.learn(2_000)  # trains on without seeding again
    assert moved.learner.seed_frames == 0 and moved.frames >= 2_000
    moved.close()
    kept = small_hacl(n_envs=2).transfer_from(trained.policy(), keep_reward=True, keep_curriculum=True)
    assert kept.learner.best_reward_position == (8.0, 5.0)
    kept.close()


def test_transfer_is_refused_after_training_or_across_spaces(trained):
    late = small_hacl(n_envs=2)
    late.learn(late.seed_graph() + 300)
    with pytest.raises(ValueError, match="transfer before the first learn"):
        late.transfer_from(trained.policy())
    late.close()
    other = small_hacl(env="HACL/Maze20-v0", n_envs=2)
    with pytest.raises(ValueError, match=r"observation space Box\(shape=\(229,\).*this run's Box\(shape=\(404,\)"):
        other.transfer_from(trained.policy())
    other.close()


def test_the_moved_goal_task_is_maze15_with_only_its_goal_moved():
    moved, original = parse_layout(moved_goal_layout()), parse_layout(moved_goal_layout(goal=(5, 8)))
    assert moved.goal == MOVED_GOAL and original.goal == (5, 8)
    assert np.array_equal(moved.walls, original.walls) and moved.start == original.start
    assert moved.shortest_path_length() == 36 and original.shortest_path_length() == 73
    with pytest.raises(ValueError, match="not a free cell"):
        moved_goal_layout(goal=(0, 0))
    assert task_supports("maze15-moved", "hacl-warm") is None
    assert "no source task" in task_supports("maze15", "hacl-warm")
    assert TASKS["maze15-moved"].source == "maze15"


def test_transfer_of_the_map_only_starts_a_new_curriculum(trained):
    fresh = small_hacl(n_envs=2, seed=3)
    fresh.transfer_from(trained.policy(), keep_executor=True)
    assert fresh.learner.graph == trained.learner.graph and fresh.frames == 0
    assert len(fresh.learner.targets) == fresh.config.initial_targets  # ExpandT(m1) on the whole graph
    assert fresh.learner.targets.stage == 0
    assert all(conductor.updates == 0 for conductor in fresh.learner.conductors.values())
    pairs = zip(fresh.model.policy.parameters(), trained.model.policy.parameters(), strict=True)
    assert all(torch.equal(a, b) for a, b in pairs)
    fresh.learn(1_000)
    assert fresh.learner.seed_frames == 0
    fresh.close()


def test_transfer_of_the_graph_only_keeps_this_runs_executor(trained):
    fresh = small_hacl(n_envs=2, seed=3)
    before = [p.detach().clone() for p in fresh.model.policy.parameters()]
    fresh.transfer_from(trained.policy())  # the default: the graph only
    assert fresh.learner.graph == trained.learner.graph
    assert all(torch.equal(a, b) for a, b in zip(before, fresh.model.policy.parameters(), strict=True))
    fresh.close()
