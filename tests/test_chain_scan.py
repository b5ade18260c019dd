"""``scripts/chain_scan.py``, run as a user runs it: on a saved chain agent, its check agrees with the
exact check, and its executor scan agrees with the agent's own greedy actions."""

import json
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
from conftest import tiny_ppo

from sb3_hacl import HACL
from sb3_hacl.agent import HierarchicalAgent
from sb3_hacl.envs.chain import RIGHT
from sb3_hacl.evaluation import is_solved
from sb3_hacl.presets import get_preset

SCRIPT = Path(__file__).resolve().parent.parent / "scripts" / "chain_scan.py"


def test_chain_scan_reports_the_check_and_the_executors_wrong_pairs(tmp_path):
    config = get_preset("chain").replace(n_explore=1, seed_episodes=2, goal_scale=0.5)
    chain = {"n_states": 6}
    agent = HACL("HACL/StochasticChain-v0", config=config, n_envs=2, seed=0, env_kwargs=chain, algo_kwargs=tiny_ppo(2))
    agent.learn(agent.seed_graph() + 600)
    path = tmp_path / "agent.zip"
    agent.save(str(path))
    agent.close()
    out = tmp_path / "scan.json"
    command = [sys.executable, str(SCRIPT), str(path), "--n-states", "6", "--out", str(out)]
    done = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "optimal:" in done.stdout and "HC-exploit's greedy subgoal" in done.stdout
    scan = json.loads(out.read_text())
    policy = HierarchicalAgent.load(path)
    assert scan["optimal"] == is_solved(policy, gym.make("HACL/StochasticChain-v0", n_states=6)).optimal
    assert (scan["deviation"] is None) == scan["optimal"]
    # every listed pair is one where the greedy executor acts away from its subgoal, and only those
    learner = policy.learner
    targets = learner.targets.targets
    step = policy.step_fn(lambda s: {"observation": s, "agent_position": np.array([float(s)])})
    wrong = []
    for slot, macro in enumerate(targets):
        goal = round(float(learner.graph.position_of(macro)[0]))
        for state in range(1, 6):
            if goal != state:
                action, _ = step(state, (learner.config.max_targets, slot, macro, 1))
                if (int(action) == RIGHT) != (goal > state):
                    wrong.append([state, goal])
    assert sorted(scan["executor_wrong"]) == sorted(wrong)
    assert set(scan["exploit_plan"]) == {f"s{s}" for s in scan["graph_states"]} | {"START"}


def _walk_reach(state: int, steps: int, *extra: str) -> str:
    script = SCRIPT.parent / "chain_walk_reach.py"
    args = [sys.executable, str(script), "--state", str(state), "--steps", str(steps), *extra]
    return subprocess.run(args, capture_output=True, text=True, check=True).stdout


def test_chain_walk_reach_runs_as_documented_and_matches_the_walk_without_a_limit():
    assert _walk_reach(59, 500).startswith("state 59 within 500 steps: 0.0022")
    assert _walk_reach(10, 20_000).startswith("state 10 within 20000 steps: 0.1000")  # gambler's ruin: 1/k
    assert _walk_reach(3, 2).startswith("state 3 within 2 steps: 0.2500")  # RIGHT, RIGHT


def test_chain_walk_reach_home_leaves_the_way_back_its_steps():
    assert _walk_reach(3, 5, "--home").startswith("state 3 and back to s0 within 5 steps: 0.25000")  # R, R, L, L, L
    assert _walk_reach(3, 4, "--home").startswith("state 3 and back to s0 within 4 steps: 0.00000")  # no time home
    assert _walk_reach(3, 3, "--home").startswith("state 3 and back to s0 within 3 steps: 0.00000")
    assert _walk_reach(59, 500, "--home").startswith("state 59 and back to s0 within 500 steps: 0.00146")
