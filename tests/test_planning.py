"""The graph planner (config.planning): shortest paths on the state graph, rewards as destinations, probes."""

import numpy as np
import pytest

import sb3_hacl  # noqa: F401
from sb3_hacl import StateGraph
from sb3_hacl.agent import HierarchicalAgent, OptionStates
from sb3_hacl.config import HACLConfig
from sb3_hacl.envs import GridMazeEnv
from sb3_hacl.envs.maze import RIGHT
from sb3_hacl.high_level import EXPLOIT, EXPLORE, HighLevel
from sb3_hacl.options import PROBE, OptionState, advance, decide
from sb3_hacl.wrappers import AgentPositionWrapper, GraphRecorder, HACLOptionWrapper

CORRIDOR = """
#########
#S.....G#
#########
"""


def chain_graph(n, extra_edges=()):
    """Macro-states at x = 0, 2, 4, ... linked in a line, plus ``extra_edges``."""
    graph = StateGraph(1.0, max_macros=32)
    graph.update(np.array([[2.0 * i, 0.0] for i in range(n)]))
    for a, b in extra_edges:
        graph.update(np.array([graph.position_of(a), graph.position_of(b)]))
    return graph


def planning_learner(graph, targets, **overrides):
    overrides = {"planning": True, **overrides}
    config = HACLConfig(delta=1.0, max_macros=32, max_targets=8, initial_targets=len(targets), seed_episodes=0, **overrides)
    learner = HighLevel(config, graph)
    learner.targets.targets = list(targets)
    return learner


def test_hops_are_breadth_first_distances_and_follow_graph_changes():
    graph = chain_graph(5)
    assert graph.hops_to(4).tolist() == [4, 3, 2, 1, 0]
    graph.update(np.array([graph.position_of(0), graph.position_of(4)]))  # a shortcut 0 - 4
    assert graph.hops_to(4).tolist() == [1, 2, 2, 1, 0]
    lonely = chain_graph(3)
    lonely.update(np.array([[50.0, 0.0]]))  # a macro-state without transitions
    assert lonely.hops_to(0).tolist() == [0, 1, 2, -1]
    with pytest.raises(IndexError, match="out of range"):
        lonely.hops_to(9)


def test_the_next_subgoal_is_the_first_target_on_the_path_or_the_destination():
    graph = chain_graph(6)
    learner = planning_learner(graph, [0, 2, 5])
    assert learner.next_on_path(0, 5) == 2  # 1 is no target: skipped
    assert learner.next_on_path(2, 5) == 5
    assert learner.next_on_path(3, 0) == 2
    assert learner.next_on_path(4, 4) == 4  # already there: the destination itself
    graph.update(np.array([[99.0, 0.0]]))
    assert learner.next_on_path(0, 6) == -1  # no path: the conductor decides


def test_hc_exploit_plans_to_the_best_reward_and_hc_explore_to_its_target():
    learner = planning_learner(chain_graph(6), [0, 2, 4, 5])
    rng = np.random.default_rng(0)
    state = OptionState(previous=learner.config.max_targets)
    decide(learner, EXPLOIT, state, rng, deterministic=True, nearest=0)
    assert not state.planned  # no reward seen yet: at evaluation the conductor decides
    learner.best_reward, learner.best_reward_position = 1.0, (10.2, 0.0)  # nearest macro-state: 5
    decide(learner, EXPLOIT, state, rng, deterministic=True, nearest=0)
    assert (state.planned, state.subgoal_macro, state.subgoal) == (True, 2, 1)
    explore = OptionState(previous=learner.config.max_targets, target=2)  # target slot 2: macro 4
    decide(learner, EXPLORE, explore, rng, deterministic=False, nearest=5)
    assert (explore.subgoal_macro, explore.subgoal) == (4, 2)


def test_a_probe_follows_a_reached_frontier_target_and_ends_within_delta_or_its_steps():
    learner = planning_learner(chain_graph(4), [0, 1, 2, 3], probe_steps=3, probe_distance=2.0)
    rng = np.random.default_rng(1)
    state = OptionState(previous=learner.config.max_targets, probe_due=True)
    here = np.array([6.0, 0.0])
    decide(learner, EXPLORE, state, rng, deterministic=False, nearest=3, position=here)
    assert state.subgoal_macro == PROBE and state.subgoal is None and state.planned
    assert np.linalg.norm(state.probe - here) == pytest.approx(2.0)  # probe_distance * delta
    assert advance(learner, state, 3, 0.0, here) == (False, False)
    assert advance(learner, state, 3, 0.0, state.probe + np.array([0.6, 0.6])) == (True, False)  # within delta
    state.steps = 0
    for expected in [(False, False), (False, False), (False, True)]:  # given up after probe_steps
        assert advance(learner, state, 3, 0.0, here) == expected
    decide(learner, EXPLORE, state, rng, deterministic=False, nearest=3, position=here)
    assert state.subgoal_macro != PROBE  # one probe per arrival


def corridor_env(learner, role):
    env = GraphRecorder(AgentPositionWrapper(GridMazeEnv(layout=CORRIDOR, max_episode_steps=40)))
    return HACLOptionWrapper(env, learner.config, role=role, learner=learner, seed=0)


def corridor_learner():
    graph = StateGraph(1.0, max_macros=32)
    graph.update(np.array([[1.0, 1.0], [3.0, 1.0], [5.0, 1.0], [7.0, 1.0]]))
    graph.update(np.array([[1.0, 1.0], [2.0, 1.0], [3.0, 1.0], [4.0, 1.0], [5.0, 1.0], [6.0, 1.0], [7.0, 1.0]]))
    config = HACLConfig(
        delta=1.0, max_macros=32, max_targets=8, initial_targets=4, seed_episodes=0, planning=True, option_steps=10
    )
    learner = HighLevel(config, graph)
    learner.targets.initialize(graph)
    return learner


def test_the_wrapper_reports_planned_options_and_where_the_reward_was():
    learner = corridor_learner()
    env = corridor_env(learner, EXPLOIT)
    env.reset(seed=0)
    reports = []
    for _ in range(6):
        _, _, terminated, truncated, info = env.step(RIGHT)
        if "hacl" in info:
            reports.append(info["hacl"])
            learner.apply_option(0, info["hacl"])
        if terminated and env._needs_reset:
            break
        if terminated or truncated:
            env.reset()
    assert all(r.planned and r.action is None for r in reports)
    assert reports[-1].reward == 1.0 and reports[-1].reward_position == (7.0, 1.0)
    assert learner.best_reward_position == (7.0, 1.0) and learner.reward_macro() == 3
    assert all(c.updates == 0 for c in learner.conductors.values())  # the planner trains no conductor


def test_the_saved_agent_keeps_the_reward_and_plans_the_same(tmp_path):
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    learner = corridor_learner()
    learner.best_reward, learner.best_reward_position = 1.0, (7.0, 1.0)
    venv = DummyVecEnv([lambda: corridor_env(learner, EXPLOIT)])
    model = PPO("MultiInputPolicy" if learner.config.observation_layout == "dict" else "MlpPolicy", venv, n_steps=16)
    policy = HierarchicalAgent(model, learner, task_observation_space=GridMazeEnv(layout=CORRIDOR).observation_space)
    path = tmp_path / "agent.zip"
    policy.save(path)
    loaded = HierarchicalAgent.load(path)
    assert loaded.learner.best_reward_position == (7.0, 1.0) and loaded.learner.reward_macro() == 3
    observation = {"observation": 8 * 1 + 1, "agent_position": np.array([1.0, 1.0])}
    _, state = policy.predict(observation)
    _, loaded_state = loaded.predict(observation)
    # ExpandT made macro-states 0 and 2 the targets; the first of them on the way to the reward (3) is 2
    assert state.as_array().tolist() == loaded_state.as_array().tolist() == [[8, 1, 2, 1]]
    assert (state.previous.tolist(), state.subgoal.tolist(), state.subgoal_macro.tolist(), state.steps.tolist()) == (
        [8],
        [1],
        [2],
        [1],
    )
    # the option state goes on from where it was: as OptionStates, or as the (n_envs, 4) array earlier versions returned
    next_observation = {"observation": 8 * 1 + 2, "agent_position": np.array([2.0, 1.0])}
    action, carried = policy.predict(next_observation, state)
    legacy_action, legacy = policy.predict(next_observation, (state.as_array(),))
    assert action == legacy_action and carried.as_array().tolist() == legacy.as_array().tolist()
    assert carried.steps.tolist() == [2]  # one more step in the same option
    _, restarted = policy.predict(next_observation, state, episode_start=np.array([True]))
    assert restarted.steps.tolist() == [1]
    with pytest.raises(ValueError, match="state holds 2 envs' options, but the observation has 1 envs"):
        policy.predict(next_observation, OptionStates.initial(2, 8))


@pytest.mark.parametrize(
    "changes, match",
    [({"probe_steps": -1}, "probe_steps"), ({"probe_distance": 0.0}, "probe_distance"), ({"planning": 1}, "planning")],
)
def test_bad_planner_settings_are_refused_by_name(changes, match):
    with pytest.raises((ValueError, TypeError), match=match):
        HACLConfig(**changes)


def test_an_exploit_env_without_a_reward_explores_the_frontier_while_training():
    learner = planning_learner(chain_graph(6), [0, 2, 4, 5], sample_window=2)
    state = OptionState(previous=learner.config.max_targets)
    decide(learner, EXPLOIT, state, np.random.default_rng(0), deterministic=False, nearest=0, position=np.zeros(2))
    assert state.planned and state.target in (2, 3)  # one of the last sample_window targets


def test_count_sampling_draws_any_live_target_and_leaves_visited_ones():
    learner = planning_learner(chain_graph(6), [0, 2, 4, 5], target_sampling="count", sample_window=1)
    rng = np.random.default_rng(0)
    draws = np.bincount([learner.draw_explore_target(rng) for _ in range(4000)], minlength=4)
    assert np.all(draws > 800)  # every live slot, not only the last sample_window one
    learner.arrivals[:4] = [99, 99, 99, 0]
    draws = np.bincount([learner.draw_explore_target(rng) for _ in range(4000)], minlength=4)
    expected = np.array([0.1, 0.1, 0.1, 1.0]) / 1.3  # 1 / sqrt(1 + arrivals)
    assert np.allclose(draws / 4000, expected, atol=0.03)
    window = planning_learner(chain_graph(6), [0, 2, 4, 5], sample_window=1)
    assert {window.draw_explore_target(rng) for _ in range(50)} == {3}  # the paper's rule: the last n only


def test_count_after_reward_keeps_the_window_until_a_reward_then_draws_any_live_target():
    learner = planning_learner(chain_graph(6), [0, 2, 4, 5], target_sampling="count-after-reward", sample_window=1)
    rng = np.random.default_rng(0)
    assert {learner.draw_explore_target(rng) for _ in range(50)} == {3}  # the paper's window, before any reward
    learner.best_reward, learner.best_reward_position = 1.0, (5.0, 0.0)
    learner.arrivals[:4] = [99, 99, 99, 0]
    draws = np.bincount([learner.draw_explore_target(rng) for _ in range(4000)], minlength=4)
    expected = np.array([0.1, 0.1, 0.1, 1.0]) / 1.3  # 1 / sqrt(1 + arrivals), over every live slot
    assert np.allclose(draws / 4000, expected, atol=0.03)


def test_arrivals_are_counted_from_reports_and_saved_with_the_learner():
    from sb3_hacl.high_level import HighLevel as Learner
    from sb3_hacl.type_aliases import OptionReport

    learner = planning_learner(chain_graph(6), [0, 2, 4, 5], target_sampling="count")
    learner.targets.initialize(learner.graph)
    report = OptionReport(EXPLORE, 1, 2, 8, None, 4, 0.0, True, True, 3, True, True, 1, planned=True)
    learner.apply_option(0, report)
    assert learner.arrivals[1] == 1
    restored = Learner.from_state_dict(learner.state_dict())
    assert restored.arrivals.tolist() == learner.arrivals.tolist()
    with pytest.raises(ValueError, match="arrivals"):
        Learner.from_state_dict({**learner.state_dict(), "arrivals": [1, 2]})


def test_in_the_rewards_macro_state_hc_exploit_aims_at_the_rewards_very_point():
    from sb3_hacl.options import REWARD, subgoal_point
    from sb3_hacl.wrappers.observation import GoalEncoder

    learner = planning_learner(chain_graph(4), [0, 1, 2, 3], goal_encoding="relative", goal_scale=1.0)
    learner.best_reward, learner.best_reward_position = 1.0, (6.7, 0.0)  # in macro-state 3 (x = 6)
    state = OptionState(previous=learner.config.max_targets)
    decide(learner, EXPLOIT, state, np.random.default_rng(0), deterministic=True, nearest=3, position=np.array([6.0, 0.0]))
    # the macro-state itself would be "reached" by staying put: a reward for never finishing
    assert state.subgoal_macro == REWARD and state.subgoal is None
    assert subgoal_point(learner, REWARD, None).tolist() == [6.7, 0.0]
    desired, _ = GoalEncoder("relative", 32, 2, 1.0).encode(learner, REWARD, np.array([6.0, 0.0]), 3)
    assert desired.tolist() == pytest.approx([0.7, 0.0])
    assert advance(learner, state, 3, 0.0, np.array([6.0, 0.0])) == (False, False)  # 0.7 away: more than delta / 2
    assert advance(learner, state, 3, 1.0, np.array([6.3, 0.0])) == (True, False)


def test_an_explorer_drawn_to_where_it_stands_probes_instead_of_a_free_subgoal():
    learner = planning_learner(chain_graph(4), [0, 1, 2, 3], sample_window=1)
    state = OptionState(previous=learner.config.max_targets)
    decide(learner, EXPLORE, state, np.random.default_rng(0), deterministic=False, nearest=3, position=np.array([6.0, 0.0]))
    assert state.target == 3 and state.subgoal_macro == PROBE


def test_a_goal_position_makes_the_planner_head_for_its_macro_state():
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    learner = corridor_learner()  # no reward seen: without a goal, the conductor would decide
    venv = DummyVecEnv([lambda: corridor_env(learner, EXPLOIT)])
    model = PPO("MultiInputPolicy" if learner.config.observation_layout == "dict" else "MlpPolicy", venv, n_steps=16)
    policy = HierarchicalAgent(model, learner, task_observation_space=GridMazeEnv(layout=CORRIDOR).observation_space)
    at_start = {"observation": 8 * 1 + 1, "agent_position": np.array([1.0, 1.0])}
    # targets are macro-states 0 and 2 (x = 1 and 5); macro-state 1 is x = 3, 3 is x = 7
    _, state = policy.predict(at_start, goal=np.array([3.0, 1.0]))
    assert state.subgoal_macro.tolist() == [1] and state.subgoal.tolist() == [-1]  # the destination, not a target
    _, state = policy.predict(at_start, goal=np.array([7.2, 0.9]))  # nearest macro-state 3: via the target at x = 5
    assert state.subgoal_macro.tolist() == [2] and state.subgoal.tolist() == [learner.slot_of(2)]
    _, state = policy.predict(at_start, goal=np.array([[3.0, 1.0], [7.0, 1.0]])[:1])
    assert state.subgoal_macro.tolist() == [1]
    with pytest.raises(ValueError, match="goal must be a finite position of dimension 2"):
        policy.predict(at_start, goal=np.array([1.0, 2.0, 3.0]))
    policy.goal_hops = "macro"  # the very next macro-state on the path (x = 3, not a target), not the target at x = 5
    _, state = policy.predict(at_start, goal=np.array([7.0, 1.0]))
    assert state.subgoal_macro.tolist() == [1] and learner.graph.position_of(1).tolist() == [3.0, 1.0]
    policy.goal_hops = "nearest"
    with pytest.raises(ValueError, match="goal_hops must be 'target' or 'macro'"):
        policy.predict(at_start, goal=np.array([7.0, 1.0]))


def test_in_the_goals_macro_state_the_last_option_aims_at_the_goal_point_itself():
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    from sb3_hacl.options import GOAL

    learner = corridor_learner()
    venv = DummyVecEnv([lambda: corridor_env(learner, EXPLOIT)])
    model = PPO("MultiInputPolicy" if learner.config.observation_layout == "dict" else "MlpPolicy", venv, n_steps=16)
    policy = HierarchicalAgent(model, learner, task_observation_space=GridMazeEnv(layout=CORRIDOR).observation_space)
    goal = np.array([1.4, 1.0])  # in macro-state 0 (x = 1), where the agent starts
    at_start = {"observation": 8 * 1 + 1, "agent_position": np.array([1.0, 1.0])}
    _, state = policy.predict(at_start, goal=goal)
    assert state.subgoal_macro.tolist() == [GOAL] and state.subgoal.tolist() == [-1]
    desired, _ = policy.encoder.encode(learner, GOAL, np.array([1.0, 1.0]), 0, probe=goal)
    scale = learner.config.goal_scale
    assert desired.tolist() == pytest.approx([0.4 * scale, 0.0], abs=1e-6)  # the offset to the point, not to x = 1
    far = {"observation": 8 * 1 + 1, "agent_position": np.array([0.8, 1.0])}  # 0.6 away: more than delta / 2
    _, state = policy.predict(far, state, goal=goal)
    assert state.subgoal_macro.tolist() == [GOAL] and state.steps.tolist() == [2]  # the same option goes on
    near = {"observation": 8 * 1 + 1, "agent_position": np.array([1.3, 1.0])}  # within delta / 2: reached
    _, state = policy.predict(near, state, goal=goal)
    assert state.subgoal_macro.tolist() == [GOAL] and state.steps.tolist() == [1]  # ended; a new one from step 0
    policy.goal_approach = False  # stop at the macro-state, as before
    _, state = policy.predict(at_start, goal=goal)
    assert state.subgoal_macro.tolist() == [0]


def test_with_a_goal_a_long_greedy_option_samples_the_executor_instead():
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    learner = corridor_learner()
    venv = DummyVecEnv([lambda: corridor_env(learner, EXPLOIT)])
    model = PPO("MultiInputPolicy" if learner.config.observation_layout == "dict" else "MlpPolicy", venv, n_steps=16)
    policy = HierarchicalAgent(model, learner, task_observation_space=GridMazeEnv(layout=CORRIDOR).observation_space)
    assert policy.unstick_steps == learner.config.option_steps // 4
    # a stand-in executor: action 0 when greedy, 1 when sampled
    policy.executor.predict = lambda obs, deterministic=True: (np.array([0 if deterministic else 1]), None)
    at_start = {"observation": 8 * 1 + 1, "agent_position": np.array([1.0, 1.0])}
    goal = np.array([7.0, 1.0])
    policy.unstick_steps = 2
    actions, state = [], None
    for _ in range(5):  # the agent does not move: the option's steps grow
        action, state = policy.predict(at_start, state, goal=goal)
        actions.append(int(action))
    assert actions == [0, 0, 1, 1, 1]  # sampled once the option has run more than 2 steps
    action, _ = policy.predict(at_start, state)  # no goal: the task's policy stays greedy
    assert int(action) == 0
    policy.unstick_steps = None
    action, _ = policy.predict(at_start, state, goal=goal)
    assert int(action) == 0


def test_a_learner_loads_another_ones_state_in_place_and_refuses_another_shape():
    from sb3_hacl.config import HACLConfig
    from sb3_hacl.high_level import HighLevel as Learner

    learner = planning_learner(chain_graph(6), [0, 2, 4, 5], target_sampling="count")
    learner.targets.initialize(learner.graph)
    learner.best_reward, learner.best_reward_position = 2.0, (5.0, 0.0)
    other = Learner(learner.config)
    other.load_state_dict(learner.state_dict())
    assert other.fingerprint() == learner.fingerprint() and other.best_reward_position == (5.0, 0.0)
    assert other.state_dict()["statistics"] == learner.state_dict()["statistics"]
    narrow = Learner(HACLConfig(max_targets=learner.config.max_targets + 1))
    with pytest.raises(ValueError, match="max_targets"):
        narrow.load_state_dict(learner.state_dict())


def _saved_policy(learner, tmp_path, name="agent.zip"):
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    venv = DummyVecEnv([lambda: corridor_env(learner, EXPLOIT)])
    model = PPO("MultiInputPolicy" if learner.config.observation_layout == "dict" else "MlpPolicy", venv, n_steps=16)
    policy = HierarchicalAgent(model, learner, task_observation_space=GridMazeEnv(layout=CORRIDOR).observation_space)
    path = tmp_path / name
    policy.save(path)
    return path


def test_a_policy_file_keeps_the_conductors_live_block_only_and_loads_the_same_tables(tmp_path):
    import io
    import json
    import zipfile

    learner = corridor_learner()
    n_live = learner.n_live
    assert n_live >= 1
    rng = np.random.default_rng(0)
    for conductor in learner.conductors.values():
        logits, values = conductor.live_block(n_live)
        conductor.load_live_state_dict(
            {"n_live": n_live, "logits": rng.normal(size=logits.shape), "values": rng.normal(size=values.shape)}
        )
    path = _saved_policy(learner, tmp_path)
    with zipfile.ZipFile(path) as archive:
        meta = json.loads(archive.read("hacl.json"))
        stored = np.load(io.BytesIO(archive.read("tables.npz")))
        shapes = {key: stored[key].shape for key in stored.files}
    assert meta["conductor_block"]["n_live"] == n_live
    assert shapes["explore_logits"] == (n_live, n_live + 1, n_live) and shapes["exploit_values"] == (1, n_live + 1)
    loaded = HierarchicalAgent.load(path).learner
    for role, conductor in learner.conductors.items():
        np.testing.assert_array_equal(loaded.conductors[role].logits, conductor.logits)
        np.testing.assert_array_equal(loaded.conductors[role].values, conductor.values)
    # a non-zero entry outside the block (a hand-edited learner): the whole tables are stored, nothing is lost
    learner.conductors[EXPLOIT].logits[0, learner.config.max_targets - 1, learner.config.max_targets - 1] = 0.5
    whole = HierarchicalAgent.load(_saved_policy(learner, tmp_path, "whole.zip")).learner
    np.testing.assert_array_equal(whole.conductors[EXPLOIT].logits, learner.conductors[EXPLOIT].logits)


def test_a_policy_files_conductor_block_is_checked_before_use(tmp_path):
    import json
    import zipfile

    path = _saved_policy(corridor_learner(), tmp_path)
    with zipfile.ZipFile(path) as archive:
        members = {name: archive.read(name) for name in archive.namelist()}
    meta = json.loads(members["hacl.json"])
    for block, message in (
        ({"n_live": 10**6, "contexts": meta["conductor_block"]["contexts"]}, "conductor_block must be"),
        ({"n_live": True, "contexts": {}}, "conductor_block must be"),
        ({"n_live": meta["conductor_block"]["n_live"] + 1, "contexts": meta["conductor_block"]["contexts"]}, "live block"),
    ):
        edited = tmp_path / "edited.zip"
        with zipfile.ZipFile(edited, "w") as archive:
            for name, data in members.items():
                archive.writestr(name, json.dumps({**meta, "conductor_block": block}) if name == "hacl.json" else data)
        with pytest.raises(ValueError, match=message):
            HierarchicalAgent.load(edited)


def test_probes_widen_while_the_graph_stands_still_and_narrow_when_it_grows():
    from sb3_hacl.options import _point_subgoal, _start_probe
    from sb3_hacl.type_aliases import OptionReport

    learner = planning_learner(chain_graph(6), [0, 2, 4, 5], probe_widening=3, probe_steps=10, probe_distance=2.0)
    learner.targets.initialize(learner.graph)
    arrival = OptionReport(EXPLORE, 1, 2, 8, None, 4, 0.0, True, True, 3, True, True, 1, planned=True)
    scales = []
    for _ in range(12):
        learner.apply_option(0, arrival)
        scales.append(learner.probe_scale)
    assert scales == [1, 1, 2, 2, 2, 4, 4, 4, 8, 8, 8, 8]  # doubles every 3 arrivals, at most 8x
    state = OptionState(previous=8)
    assert _start_probe(learner, state, np.random.default_rng(0), np.array([0.0, 0.0]))
    assert np.linalg.norm(state.probe) == pytest.approx(2.0 * 1.0 * 8)  # probe_distance * delta * scale
    assert _point_subgoal(learner, state)[2] == 80  # and 8x the steps
    saved = learner.state_dict()["statistics"]
    assert (saved["probe_scale"], saved["arrivals_since_growth"]) == (8, 12)
    assert learner.apply_trajectory(np.array([[40.0, 0.0], [42.0, 0.0]]), 0) > 0  # the graph grows
    assert learner.probe_scale == 1
    restored = HighLevel(learner.config)
    restored.load_state_dict({**learner.state_dict(), "statistics": saved})
    assert restored.probe_scale == 8
    with pytest.raises(ValueError, match="probe scale"):
        restored.load_state_dict({**learner.state_dict(), "statistics": {**saved, "probe_scale": 3}})
    off = planning_learner(chain_graph(6), [0, 2, 4, 5])
    off.targets.initialize(off.graph)
    for _ in range(50):
        off.apply_option(0, arrival)
    assert off.probe_scale == 1  # off by default: the committed runs are unchanged
    with pytest.raises(ValueError, match="probe_widening"):
        HACLConfig(probe_widening=-1)


def _arrive(learner):
    """One HC-explore high-level episode that reached the newest target (the window is the last one)."""
    from sb3_hacl.type_aliases import OptionReport

    slot = learner.explore_slots()[-1]
    macro = learner.targets.targets[slot]
    report = OptionReport(EXPLORE, slot, macro, 8, None, learner.n_live, 0.0, True, True, 3, True, True, slot, planned=True)
    return learner.apply_option(0, report)


def test_stall_draw_sends_hc_explore_to_any_target_once_the_curriculum_is_frozen_until_the_graph_grows():
    def learner_with(**overrides):
        config = HACLConfig(
            delta=1.0, max_macros=32, max_targets=8, initial_targets=2, expand_count=2, sample_window=1,
            success_window=4, seed_episodes=0, planning=True, **overrides,
        )  # fmt: skip
        learner = HighLevel(config, chain_graph(6))
        learner.targets.initialize(learner.graph)
        return learner

    learner = learner_with(stall_draw=10)
    added = [_arrive(learner) for _ in range(8)]
    assert learner.targets.targets == [0, 2, 4] and added[3] == (4,)  # 0, 2, 4 and their neighbours cover 0..5
    assert learner.targets.saturated and not learner.stalled  # the rule held, nothing to add; 8 arrivals < 10
    rng = np.random.default_rng(0)
    assert {learner.draw_explore_target(rng) for _ in range(50)} == {2}  # still the window: the newest target
    for _ in range(2):
        _arrive(learner)
    assert learner.stalled
    draws = np.bincount([learner.draw_explore_target(rng) for _ in range(3000)], minlength=3)
    assert learner.arrivals[:3].tolist() == [0, 4, 6]  # slot 1 was the newest for 4 arrivals, slot 2 since
    weights = 1.0 / np.sqrt(1.0 + learner.arrivals[:3])  # the never-reached slot 0 most of all
    np.testing.assert_allclose(draws / draws.sum(), weights / weights.sum(), atol=0.03)
    replica = HighLevel(learner.config)
    replica.load_live_state_dict(learner.live_state_dict())
    assert replica.stalled  # the envs' replicas draw by it
    restored = HighLevel(learner.config)
    restored.load_state_dict(learner.state_dict())
    assert restored.stalled and restored.targets.saturated
    assert learner.apply_trajectory(np.array([[10.0, 0.0], [12.0, 0.0]]), 0) > 0  # the graph grows
    assert not learner.stalled and {learner.draw_explore_target(rng) for _ in range(50)} == {2}
    assert _arrive(learner) == (6,)  # and Algorithm 2 has the new macro-state to add
    assert not learner.targets.saturated
    off = learner_with()
    for _ in range(40):
        _arrive(off)
    assert off.targets.saturated and not off.stalled  # off by default: the committed runs are unchanged
    with pytest.raises(ValueError, match="stall_draw"):
        HACLConfig(stall_draw=-1)
    with pytest.raises(ValueError, match="stall flag"):
        restored.load_state_dict({**learner.state_dict(), "statistics": {**learner.state_dict()["statistics"], "stalled": 1}})


def test_stall_fill_makes_the_frontier_a_target_only_while_the_curriculum_is_frozen():
    def learner_with(**overrides):
        config = HACLConfig(
            delta=1.0, max_macros=32, max_targets=8, initial_targets=2, expand_count=1, sample_window=1,
            success_window=4, seed_episodes=0, planning=True, stall_draw=10, **overrides,
        )  # fmt: skip
        learner = HighLevel(config, chain_graph(6))
        learner.targets.initialize(learner.graph)
        return learner

    learner = learner_with(stall_fill=True)
    for _ in range(9):
        _arrive(learner)
    # Algorithm 2's targets and their neighbours cover 0..5; not stalled until 10 arrivals, so nothing is filled
    assert learner.targets.targets == [0, 2, 4] and learner.targets.saturated and not learner.stalled
    assert _arrive(learner) == () and learner.stalled
    assert _arrive(learner) == (5,)  # frozen: the newest macro-state, the chain's far end, becomes a target
    assert not learner.targets.saturated and not learner.stalled  # HC-explore's window holds the new target
    added = [_arrive(learner) for _ in range(10)]
    assert learner.targets.targets == [0, 2, 4, 5, 3, 1] and (3,) in added  # each frozen stage takes the next newest
    plain = learner_with()
    for _ in range(21):
        _arrive(plain)
    assert plain.targets.targets == [0, 2, 4] and plain.stalled  # stall_draw alone: the frontier stays a neighbour
    with pytest.raises(ValueError, match="stall_fill=True needs stall_draw"):
        HACLConfig(stall_fill=True)
    with pytest.raises(TypeError, match="stall_fill"):
        HACLConfig(stall_draw=10, stall_fill="yes")


def test_aim_at_target_sends_hc_explore_to_its_target_and_leaves_hc_exploit_to_its_conductor():
    learner = planning_learner(chain_graph(6), [0, 2, 4, 5], planning=False, aim_at_target=True)
    rng = np.random.default_rng(0)
    explore = OptionState(previous=learner.config.max_targets, target=3)  # target slot 3: macro 5
    decide(learner, EXPLORE, explore, rng, deterministic=False, nearest=1, position=np.array([2.0, 0.0]))
    assert (explore.planned, explore.subgoal_macro, explore.subgoal) == (True, 5, 3)  # the target itself
    learner.best_reward, learner.best_reward_position = 1.0, (10.2, 0.0)
    exploit = OptionState(previous=learner.config.max_targets)
    for _ in range(20):  # the conductor's choices, whatever they are, never the aim
        decide(learner, EXPLOIT, exploit, rng, deterministic=False, nearest=0, position=np.array([0.0, 0.0]))
        assert not exploit.planned and exploit.subgoal == learner.slot_of(exploit.subgoal_macro)
    without = planning_learner(chain_graph(6), [0, 2, 4, 5], planning=False)
    plain = OptionState(previous=without.config.max_targets, target=3)
    decide(without, EXPLORE, plain, rng, deterministic=False, nearest=1, position=np.array([2.0, 0.0]))
    assert not plain.planned  # off: HC-explore's conductor, as in the paper


def test_an_aiming_explorer_asks_its_conductor_on_its_target_or_without_a_way_there():
    graph = chain_graph(6)
    graph.update(np.array([[99.0, 0.0]]))  # macro 6: no transition joins it
    learner = planning_learner(graph, [0, 2, 5, 6], planning=False, aim_at_target=True)
    rng = np.random.default_rng(0)
    for target, nearest in ((2, 5), (3, 1)):  # on its target; no way to it
        state = OptionState(previous=learner.config.max_targets, target=target)
        decide(learner, EXPLORE, state, rng, deterministic=False, nearest=nearest, position=graph.position_of(nearest))
        assert not state.planned and state.subgoal_macro == learner.macro_of_slot(state.subgoal), (target, nearest)
