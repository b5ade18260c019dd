"""The worked example of a user's own env (examples/warehouse) runs end to end on a tiny budget."""

import json
import os
import subprocess
import sys

import pytest

EXAMPLE = os.path.join(os.path.dirname(__file__), "..", "examples", "warehouse", "run_example.py")


@pytest.fixture(scope="module")
def example_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("warehouse")
    command = [sys.executable, EXAMPLE, "--frames", "6000", "--out", str(out), "--delta-episodes", "10"]
    environment = {**os.environ, "OMP_NUM_THREADS": "1"}
    completed = subprocess.run(command, capture_output=True, text=True, timeout=600, env=environment)
    assert completed.returncode == 0, completed.stderr[-3000:]
    return out


def test_the_example_chooses_delta_trains_resumes_and_evaluates(example_run):
    result = json.loads((example_run / "result.json").read_text())
    assert [report["delta"] for report in result["delta_report"]] == [1.0, 2**0.5, 2.0]
    assert all(report["n_macros"] >= 1 for report in result["delta_report"])
    # the first piece stopped near half the frames; the resumed run went on to the whole budget
    assert 3000 <= result["frames_first_piece"] < result["frames"] and result["frames"] >= 6000
    assert result["shortest_path"] == 67
    # no HACL field was set by hand: auto chose them from the warehouse (cells one unit apart, 300-step shifts)
    assert result["auto"]["overrides"] == []
    assert result["auto"]["chosen"]["delta"] == 2**0.5 and result["auto"]["measurements"]["step_limit"] is None
    assert result["auto"]["measurements"]["episode_length"] == 300
    assert 0.0 <= result["mean_return"] <= 1.0 and result["greedy_episode_length"] >= 1
    for name in ("delta/delta_report.json", "delta/graph_delta_2.png", "checkpoint.zip", "agent.zip"):
        assert (example_run / name).stat().st_size > 0, name


def test_the_examples_env_is_found_by_its_adapter_not_by_sb3_hacl_knowing_it():
    sys.path.insert(0, os.path.dirname(EXAMPLE))
    try:
        import warehouse
    finally:
        sys.path.pop(0)
    import gymnasium as gym

    from sb3_hacl.positions import resolve_position_fn

    env = gym.make("Warehouse-v0")
    env.reset()
    assert resolve_position_fn(env) is warehouse.robot_position
    assert warehouse.robot_position(env).tolist() == [1.0, 1.0]
    assert not hasattr(env.unwrapped, "agent_position")
