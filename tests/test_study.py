"""The per-target study of a run's cumulative tallies (sb3_hacl_bench.study)."""

import json

import numpy as np
import pytest

from sb3_hacl_bench.study import plot_study, study_markdown, study_rows, target_windows


def _run():
    # target 3 learned then unlearned; target 7 joins at the second point and is learned
    curve = [
        {"frames": 100, "tallies": {"3": [10, 2]}},
        {"frames": 200, "tallies": {"3": [20, 11], "7": [4, 0]}},
        {"frames": 300, "tallies": {"3": [30, 12], "7": [14, 8]}},
    ]
    return {
        "method": "hacl",
        "seed": 1,
        "curve": curve,
        "macro_positions": [[1.0, 0.0, 0.0]] * 3 + [[1.0, 76.0, 148.5]] + [[0.0, 0.0, 0.0]] * 3 + [[2.0, 5.0, 6.0]],
        "history": [
            {"stage": 0, "frames": 90, "reason": "initial", "added": [3]},
            {"stage": 1, "frames": 150, "reason": "success", "added": [7]},
        ],
    }


def test_window_tallies_are_the_differences_of_the_cumulative_ones():
    windows = target_windows(_run()["curve"])
    assert windows.targets == [3, 7]
    assert windows.frames.tolist() == [100, 200, 300]
    assert windows.attempts.tolist() == [[10, 10, 10], [0, 4, 10]]
    assert windows.reached.tolist() == [[2, 9, 1], [0, 0, 8]]
    rates = windows.rates(min_attempts=5)
    np.testing.assert_allclose(rates, [[0.2, 0.9, 0.1], [np.nan, np.nan, 0.8]])


def test_rows_name_the_target_its_place_and_whether_it_was_unlearned():
    first, second = study_rows(_run(), min_attempts=5)
    assert first == {
        "target": 3,
        "position": "(1, 76, 148.5)",
        "first_attempted": 100,
        "attempts": 30,
        "reached": 12,
        "rate": 0.4,
        "best_window": 0.9,
        "last_window": pytest.approx(0.1),
        "unlearned": True,
    }
    assert second["first_attempted"] == 200 and second["best_window"] == second["last_window"] == 0.8
    assert not second["unlearned"] and second["position"] == "(2, 5, 6)"
    # with a higher floor, target 7's 4-attempt window still does not count, and 3's rates are unchanged
    assert study_rows(_run(), min_attempts=10)[0]["best_window"] == 0.9


def test_the_markdown_and_the_heat_map(tmp_path):
    text = study_markdown(_run())
    assert "| 3 | (1, 76, 148.5) | 100 | 30 | 12 | 0.40 | 0.90 | 0.10 | yes |" in text
    assert "| 1 | 150 | success | 7 |" in text
    path = tmp_path / "study.png"
    plot_study(_run(), str(path))
    assert path.stat().st_size > 5_000
    with pytest.raises(ValueError, match="no target"):
        plot_study({"curve": [{"frames": 1, "tallies": {}}]}, str(tmp_path / "none.png"))


def test_curves_without_cumulative_tallies_are_refused():
    with pytest.raises(ValueError, match=r"curve point 1 .*no 'tallies'"):
        target_windows([{"frames": 1, "tallies": {}}, {"frames": 2, "key": 0.0}])
    with pytest.raises(ValueError, match="target 3 falls at curve point 1"):
        target_windows([{"frames": 1, "tallies": {"3": [5, 2]}}, {"frames": 2, "tallies": {"3": [4, 2]}}])


def test_the_montezuma_cli_studies_a_run_file(tmp_path, capsys):
    pytest.importorskip("ale_py")
    pytest.importorskip("cv2")
    from sb3_hacl_bench import montezuma

    path = tmp_path / "seed1.json"
    path.write_text(json.dumps(_run()))
    assert montezuma.main(["study", str(path), "--img", str(tmp_path / "s.png")]) == 0
    assert "| 7 | (2, 5, 6) | 200 |" in capsys.readouterr().out and (tmp_path / "s.png").exists()
    (tmp_path / "bad.json").write_text(json.dumps({"curve": [{"frames": 1}]}))
    with pytest.raises(SystemExit, match=r"bad\.json.*no 'tallies'"):
        montezuma.main(["study", str(tmp_path / "bad.json")])
    with pytest.raises(SystemExit, match="--min-attempts"):
        montezuma.main(["study", str(path), "--min-attempts", "0"])
