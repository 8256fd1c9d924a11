"""`./grasp-eval demo` (what `make demo` runs), small: it makes the dataset once, writes the
synthetic estimators, runs the whole graph and leaves a report and a bag; a second run
re-uses the dataset."""
from __future__ import annotations

import csv
import subprocess
from pathlib import Path

import pytest

from conftest import REPO_ROOT
from grasp_eval_core.trials import read_trials

pytestmark = pytest.mark.ros


def test_demo_end_to_end_and_dataset_reused(tmp_path: Path) -> None:
    # --no-margins: measuring the margins of the demo's seven grasps is most of a cold demo's
    # time; test_graph measures them for one object and checks they reach the table.
    cmd = [str(REPO_ROOT / "grasp-eval"), "demo", "--out", str(tmp_path / "out"), "--scenes", "1",
           "--bags-dir", str(tmp_path / "bags"), "--gripper", "parallel", "--quiet", "--no-margins"]
    first = subprocess.run(cmd + ["--bag", "d1"], capture_output=True, text=True, timeout=400)
    assert first.returncode == 0, first.stderr[-3000:]
    assert "making the demo dataset" in first.stderr
    assert "Success Rate (Parallel)" in first.stdout
    rows = read_trials(tmp_path / "bags" / "d1" / "trials.csv")
    assert {r.estimator for r in rows} == {"refinedpose", "densepose", "keypointpose"}
    assert all(r.gripper == "parallel" and r.success is not None for r in rows)
    # Paper-like errors: most of the translation error lies along the viewing ray.
    shares = sorted(r.te_view_mm / r.te_mm for r in rows if r.te_mm)
    assert shares[len(shares) // 2] > 0.8
    for name in ("summary.csv", "tables.md", "tables.tex", "failure_curves_by_gripper.png"):
        assert (tmp_path / "out" / "report" / name).exists()
    assert (tmp_path / "bags" / "d1" / "metadata.yaml").exists()
    # The report says which kind of reference grasp each cell used (the study's: hand-made).
    tables = (tmp_path / "out" / "report" / "tables.md").read_text()
    assert "## Reference grasps" in tables and "| ycbv | 5 | parallel | hand-made |" in tables
    _check_leaderboard_and_tolerance(tmp_path / "out" / "report", tmp_path / "bags" / "d1", rows)

    second = subprocess.run(cmd + ["--bag", "d2"],
                            capture_output=True, text=True, timeout=400)
    assert second.returncode == 0, second.stderr[-3000:]
    assert "making the demo dataset" not in second.stderr
    again = {r.id: r.success for r in read_trials(tmp_path / "bags" / "d2" / "trials.csv")}
    assert again == {r.id: r.success for r in rows}  # deterministic end to end


def _check_leaderboard_and_tolerance(report: Path, run_dir: Path, rows: list) -> None:
    """The run placed among the shipped estimators (ranks that follow the values, AR beside
    the success rate), the same table on its topic in the bag, and the tolerance table (its
    margin columns empty: not measured)."""
    from grasp_eval_ros.bag import read_messages

    board = list(csv.DictReader((report / "leaderboard.csv").open()))
    mine = {r["estimator"] for r in board if r["source"] == "run"}
    assert mine == {"refinedpose", "densepose", "keypointpose"}
    assert {"zebrapose", "gdrnpp"} <= {r["estimator"] for r in board if r["source"] == "reference"}
    assert {r["dataset"] for r in board} == {"ycbv"} and {r["gripper"] for r in board} == {"parallel"}
    for key, rank in (("success_rate", "rank_success"), ("ar", "rank_ar")):
        by_rank = sorted(board, key=lambda r: int(r[rank]))
        values = [float(r[key]) for r in by_rank]
        assert values == sorted(values, reverse=True), (key, by_rank)
        assert all(0.0 <= v <= 1.0 for v in values)
    own = [r for r in board if r["source"] == "run"]
    expected = sum(bool(r.success) for r in rows if r.estimator == "refinedpose") / sum(
        r.estimator == "refinedpose" for r in rows)
    assert float(next(r for r in own if r["estimator"] == "refinedpose")["success_rate"]) == \
        pytest.approx(expected, abs=1e-4)
    assert (report / "leaderboard.png").exists() and (report / "tolerance_parallel.png").exists()
    tables = (report / "tables.md").read_text()
    assert "## Leaderboard: grasp success and BOP recall" in tables and "## Tolerance" in tables

    tolerance = list(csv.DictReader((report / "tolerance.csv").open()))
    assert {int(t["obj_id"]) for t in tolerance} == {r.obj_id for r in rows}
    assert all(t["margin_x_mm"] == "" and t["margin_rz_deg"] == "" for t in tolerance)
    assert all(bool(t["e90_ray_mm"]) == (int(t["n_trials"]) >= 20) for t in tolerance)

    [(_, msgtype, _, msg)] = list(read_messages(run_dir, ["/grasp_eval/leaderboard"]))
    assert msgtype == "grasp_eval_msgs/msg/Leaderboard"
    assert sorted(r.estimator for r in msg.rows) == sorted(r["estimator"] for r in board)
    assert [r.rank_success for r in msg.rows] == [int(r["rank_success"]) for r in board]
