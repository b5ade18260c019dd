"""`sb3-hacl plot`: a run's curves, its targets' success on the graph, its curriculum; and the tallies behind them."""

import io
import json
import os
import struct

import numpy as np
import pytest
from test_run_folder import QUICK

from sb3_hacl import StateGraph
from sb3_hacl.agent import HierarchicalAgent
from sb3_hacl.cli import main
from sb3_hacl.cli.plot import plot_run, read_metrics
from sb3_hacl.curriculum import TargetSet
from sb3_hacl.plotting import figure_array, plot_target_success


def _png_size(path):
    with open(path, "rb") as stream:
        head = stream.read(24)
    assert head[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    return struct.unpack(">II", head[16:24])


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    assert main([*QUICK, "--out", str(out), "--timesteps", "12000"]) == 0
    return out


def test_plot_writes_the_three_pictures_of_a_finished_run(run_dir, capsys):
    assert main(["plot", str(run_dir)]) == 0
    written = json.loads(capsys.readouterr().out)["written"]
    assert sorted(os.path.basename(path) for path in written) == ["curriculum.png", "curves.png", "targets.png"]
    for path in written:
        width, height = _png_size(path)
        assert width > 500 and height > 400


def test_the_saved_agent_carries_each_targets_attempts(run_dir):
    learner, metadata = HierarchicalAgent.load_learner(str(run_dir / "agent.zip"))
    assert metadata["env_id"] == "HACL/Maze15-v0"
    rates = learner.targets.target_success_rates()
    assert rates, "12k frames of HC-explore attempt some targets"
    assert all(0.0 <= rate <= 1.0 for rate in rates.values())
    attempts = sum(tally[0] for tally in learner.targets.tallies.values())
    assert attempts >= len(rates)


def test_plot_reads_a_checkpoint_while_the_run_goes_on(run_dir, tmp_path):
    (tmp_path / "run").mkdir()
    os.link(run_dir / "checkpoint.zip", tmp_path / "run" / "checkpoint.zip")
    written = plot_run(str(tmp_path / "run"), str(tmp_path / "plots"))
    assert sorted(os.path.basename(path) for path in written) == ["curriculum.png", "targets.png"]  # no metrics.csv


def test_plot_names_what_a_folder_lacks(tmp_path, capsys):
    assert main(["plot", str(tmp_path / "nothing")]) == 1
    assert "no such run folder" in capsys.readouterr().err
    assert main(["plot", str(tmp_path)]) == 1
    assert "neither agent.zip nor checkpoint.zip" in capsys.readouterr().err
    (tmp_path / "metrics.csv").write_text("a,b\n1\n")
    with pytest.raises(ValueError, match="line 2 has 1 fields"):
        read_metrics(str(tmp_path / "metrics.csv"))


def test_tallies_count_every_attempt_and_survive_a_state_round_trip():
    graph = StateGraph(1.0)
    graph.update(np.arange(10, dtype=float)[:, None])
    targets = TargetSet(initial_size=3, expand_count=1, sample_window=3, success_threshold=0.9)
    targets.initialize(graph)
    first = targets.targets[0]
    for reached in (True, False, False, True):
        targets.record_attempt(first, reached)
    assert targets.tallies[first] == [4, 2] and targets.target_success_rates() == {first: 0.5}
    state = targets.state_dict()
    again = TargetSet(initial_size=3, expand_count=1, sample_window=3, success_threshold=0.9)
    again.load_state_dict(json.loads(json.dumps(state)))
    assert again.tallies == {first: [4, 2]}
    del state["tallies"]  # a file written before the tallies existed
    again.load_state_dict(state)
    assert again.tallies == {}


def test_the_target_colours_follow_the_success_rates():
    graph = StateGraph(1.0)
    graph.update(np.array([[0.0, 0.0], [3.0, 0.0], [6.0, 0.0]]))

    def picture(rates):
        return figure_array(lambda stream: plot_target_success(graph, rates, stream, targets=[0, 1, 2]))

    low, high = picture({0: 0.0, 1: 0.0, 2: 0.0}), picture({0: 1.0, 1: 1.0, 2: 1.0})
    assert low.shape == high.shape and low.dtype == np.uint8
    red = lambda image: int(((image[..., 0] > 150) & (image[..., 1] < 80)).sum())  # noqa: E731
    assert red(low) > red(high) + 50


def test_stage_changes_put_the_pictures_in_tensorboard(tmp_path):
    pytest.importorskip("tensorboard")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    out = tmp_path / "run"
    assert main([*QUICK, "--out", str(out), "--timesteps", "12000", "--tensorboard-log", str(tmp_path / "tb")]) == 0
    [folder] = [root for root, _, files in os.walk(tmp_path / "tb") if any(f.startswith("events") for f in files)]
    events = EventAccumulator(folder, size_guidance={"images": 0})
    events.Reload()
    assert {"hacl/targets", "hacl/curriculum"} <= set(events.Tags()["images"])
    assert io.BytesIO(events.Images("hacl/targets")[0].encoded_image_string).read(8) == b"\x89PNG\r\n\x1a\n"
