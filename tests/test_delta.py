import itertools
import json
import math

import numpy as np
import pytest

from sb3_hacl import StateGraph
from sb3_hacl.analysis import false_transitions, full_curriculum
from sb3_hacl.cli import main, parse_delta
from sb3_hacl.envs import GridMazeEnv
from sb3_hacl.random_walk import collect_random_walks

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def graph_with(positions, edges, delta=0.5):
    positions = np.asarray(positions, dtype=float)
    return StateGraph.from_state_dict(
        {
            "format": StateGraph.FORMAT,
            "format_version": StateGraph.FORMAT_VERSION,
            "delta": delta,
            "clip_length": 0,
            "max_macros": 100,
            "position_dim": positions.shape[1],
            "positions": positions,
            "edges": np.array(edges, dtype=np.int64).reshape(-1, 2),
        }
    )


def test_false_transition_between_regions_without_a_free_step():
    # cells 0..5 on a line, a wall between 2 and 3: free steps 0-1, 1-2, 3-4, 4-5
    cells = np.arange(6, dtype=float)[:, None]
    steps = np.array([[0, 1], [1, 2], [3, 4], [4, 5]])
    graph = graph_with([[0.0], [5.0]], [(0, 1)])  # regions {0,1,2} and {3,4,5}
    assert false_transitions(graph, cells, steps).tolist() == [[0, 1]]
    steps_open = np.vstack([steps, [[2, 3]]])
    assert false_transitions(graph, cells, steps_open).tolist() == []


def test_strict_regions_drop_the_far_side_of_a_wall():
    # A 2-row corridor map: row 0 cells (0,0)..(3,0), row 1 cells (0,1)..(3,1); a wall between
    # the rows except at x = 3. Macro A at (0,0) covers (0,1) too (Euclidean), but (0,1) is not
    # connected to (0,0) inside A's region.
    cells = np.array([[x, y] for y in (0, 1) for x in range(4)], dtype=float)
    steps = np.array([[0, 1], [1, 2], [2, 3], [4, 5], [5, 6], [6, 7], [3, 7]])
    graph = graph_with([[0, 0], [2, 1]], [(0, 1)], delta=1.0)
    region, _ = graph.nearest(cells)
    assert region.tolist() == [0, 0, 1, 1, 0, 1, 1, 1]
    assert false_transitions(graph, cells, steps).tolist() == []  # (0,1)-(1,1) is a free step
    assert false_transitions(graph, cells, steps, connected_regions=True).tolist() == []  # (1,0)-(2,0)
    graph = graph_with([[0, 0], [2, 1], [3, 0]], [(0, 1)], delta=1.0)
    # (2,0) ties between B and C and goes to B, but is cut off from B's own cell; A's (0,1) is cut
    # off from A's. Every A-B contact runs through a detached cell: false only in the strict sense.
    assert false_transitions(graph, cells, steps).tolist() == []
    assert false_transitions(graph, cells, steps, connected_regions=True).tolist() == [[0, 1]]


def test_random_walks_count_every_step():
    env = GridMazeEnv(max_episode_steps=30)
    walks = collect_random_walks(env, 4, seed=0)
    assert len(walks.trajectories) == 4
    assert walks.frames == sum(len(t) - 1 for t in walks.trajectories) == 4 * 30
    again = collect_random_walks(GridMazeEnv(max_episode_steps=30), 4, seed=0)
    assert all(np.array_equal(a, b) for a, b in zip(walks.trajectories, again.trajectories, strict=True))


def test_full_curriculum_covers_the_graph():
    env = GridMazeEnv()
    graph = StateGraph(delta=math.sqrt(2))
    for trajectory in collect_random_walks(env, 20, seed=0).trajectories:
        graph.update(trajectory)
    stages = full_curriculum(graph, 6, 3)
    covered = set(stages[-1])
    for t in stages[-1]:
        covered |= set(graph.neighbours(t).tolist())
    assert covered == set(range(graph.n_macros))
    assert all(a == b[: len(a)] for a, b in itertools.pairwise(stages))


def test_delta_command_writes_one_png_per_delta_and_a_report(tmp_path, capsys):
    out = tmp_path / "delta"
    assert (
        main(["delta", "--env", "HACL/Maze15-v0", "--episodes", "8", "--deltas", "0", "sqrt(2)", "3", "--out", str(out)]) == 0
    )
    printed = capsys.readouterr().out
    report = json.loads((out / "delta_report.json").read_text())
    assert report["frames"] == 8 * 500 and report["n_episodes"] == 8
    rows = report["reports"]
    assert [r["delta"] for r in rows] == [0.0, math.sqrt(2), 3.0]
    assert rows[0]["n_macros"] > rows[1]["n_macros"] > rows[2]["n_macros"]
    for row in rows:
        assert (tmp_path / "delta" / row["image"].split("/")[-1]).read_bytes()[:8] == PNG_MAGIC
        assert row["false_transitions"] is not None
        assert f"{row['n_macros']:7d}" in printed
    assert "4000 frames" in printed


def test_delta_command_on_the_chain_has_ground_truth_too(tmp_path):
    assert (
        main(
            [
                "delta",
                "--env",
                "HACL/StochasticChain-v0",
                "--episodes",
                "50",
                "--deltas",
                "0",
                "--m1",
                "2",
                "--K",
                "1",
                "--out",
                str(tmp_path),
            ]
        )
        == 0
    )
    row = json.loads((tmp_path / "delta_report.json").read_text())["reports"][0]
    assert row["false_transitions"] == 0  # delta = 0 on a chain: every edge is a real step


def test_parse_delta():
    assert parse_delta("sqrt(2)") == math.sqrt(2)
    assert parse_delta("1.5") == 1.5
    for bad in ("-1", "nan", "sqrt(-1)", "two"):
        with pytest.raises(Exception, match="delta"):
            parse_delta(bad)


def test_cli_rejects_bad_arguments(capsys):
    with pytest.raises(SystemExit):
        main(["delta", "--episodes", "0"])
    assert "integer >= 1" in capsys.readouterr().err
