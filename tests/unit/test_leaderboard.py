"""The leaderboard's pure core: BOP19 recall, pooling, like-for-like restriction, ranks,
disagreement lines, the reference file, and the fingerprint the shipped file records."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from grasp_eval_core.errors import InputError
from grasp_eval_core.trials import TrialRow
from metrics_node import leaderboard as lb


def trial(estimator="mine", obj_id=1, gripper="parallel", success=True, mssd_mm=None,
          mspd_px=None, im_id=1, dataset="lmo") -> TrialRow:
    return TrialRow(estimator=estimator, dataset=dataset, scene_id=2, im_id=im_id, obj_id=obj_id,
                    gt_id=0, gripper=gripper, score=1.0, visib_fract=0.9, gt_R=np.eye(3),
                    gt_t=np.array([0.0, 0.0, 700.0]), est_R=np.eye(3),
                    est_t=np.array([0.0, 0.0, 700.0]), success=success, mssd_mm=mssd_mm,
                    mspd_px=mspd_px)


def cell(estimator, obj_id, n, n_success, recall=0.5, gripper="parallel", dataset="lmo"):
    return lb.Cell(dataset, gripper, estimator, obj_id, n, n_success, n, recall * n, recall * n)


def test_recall_hand_computed():
    # Diameter 100 mm: thresholds 5, 10, ..., 50 mm. An MSSD of 12 mm is below 15..50: 8 of 10.
    assert lb.recall_mssd(12.0, 100.0) == pytest.approx(0.8)
    # Exactly at a threshold is not below it (BOP: error < threshold).
    assert lb.recall_mssd(10.0, 100.0) == pytest.approx(0.8)
    assert lb.recall_mssd(60.0, 100.0) == 0.0
    # MSPD 7 px at 640 px width: below 10..50: 9 of 10; at 1280 px thresholds double.
    assert lb.recall_mspd(7.0) == pytest.approx(0.9)
    assert lb.recall_mspd(7.0, 1280.0) == pytest.approx(1.0)
    assert lb.recall_mspd(99.0, 1280.0) == pytest.approx(0.1)


def test_cells_pool_recalls_and_skip_unknown_outcomes():
    rows = [trial(mssd_mm=12.0, mspd_px=7.0), trial(success=False, mssd_mm=60.0, mspd_px=7.0, im_id=2),
            trial(success=None, mssd_mm=1.0, mspd_px=1.0, im_id=3),
            trial(mssd_mm=None, mspd_px=7.0, im_id=4)]
    (c,) = lb.cells_from_trials(rows, {("lmo", 1): 100.0})
    assert (c.n, c.n_success, c.n_recall) == (3, 2, 2)
    assert c.sum_recall_mssd == pytest.approx(0.8 + 0.0)
    assert c.sum_recall_mspd == pytest.approx(0.9 + 0.9)
    # Without a diameter the pose pairs count for success only.
    (c,) = lb.cells_from_trials(rows, {})
    assert (c.n, c.n_recall) == (3, 0)


def test_leaderboard_restricts_reference_to_the_runs_objects():
    run = [cell("mine", 1, 10, 9, recall=0.2)]
    reference = [cell("zebrapose", 1, 10, 5, recall=0.9), cell("zebrapose", 5, 90, 90, recall=0.9),
                 cell("gdrnpp", 5, 50, 0), cell("gdrnpp", 1, 20, 12, recall=0.6),
                 cell("zebrapose", 1, 10, 0, gripper="underactuated")]
    board = lb.leaderboard(run, reference)
    assert [(r.estimator, r.source) for r in board] == [
        ("mine", "run"), ("gdrnpp", "reference"), ("zebrapose", "reference")]
    by = {r.estimator: r for r in board}
    # Object 5 is not in the run: neither reference keeps its trials.
    assert (by["zebrapose"].n_trials, by["zebrapose"].success_rate) == (10, 0.5)
    assert (by["gdrnpp"].n_trials, by["gdrnpp"].success_rate) == (20, 0.6)
    assert [by[e].rank_success for e in ("mine", "gdrnpp", "zebrapose")] == [1, 2, 3]
    assert [by[e].rank_ar for e in ("mine", "gdrnpp", "zebrapose")] == [3, 2, 1]
    assert by["mine"].ar == pytest.approx(0.2)
    assert all(r.gripper == "parallel" for r in board)  # the run has no underactuated trials


def test_pooling_weighs_by_pose_pairs():
    run = [cell("mine", 1, 10, 10, recall=1.0), cell("mine", 2, 30, 0, recall=0.0)]
    (row,) = lb.leaderboard(run, [])
    assert row.success_rate == pytest.approx(0.25)
    assert row.ar == pytest.approx(0.25)
    assert row.n_objects == 2


def test_competition_ranks_ties_and_nan():
    assert lb.competition_ranks([0.5, 0.9, 0.5, math.nan, 0.1]) == [2, 1, 2, None, 4]


def test_disagreement_line_only_when_orders_cross():
    agree = lb.leaderboard([cell("a", 1, 10, 9, recall=0.9)], [cell("b", 1, 10, 5, recall=0.4)])
    assert lb.disagreements(agree) == []
    cross = lb.leaderboard([cell("a", 1, 10, 9, recall=0.3)], [cell("b", 1, 10, 5, recall=0.4)])
    (line,) = lb.disagreements(cross)
    assert line == ("lmo parallel: the rankings disagree: by grasp success a > b; "
                    "by BOP recall (AR) b > a")
    tie = lb.leaderboard([cell("a", 1, 10, 5, recall=0.3)], [cell("b", 1, 10, 5, recall=0.4)])
    assert lb.disagreements(tie) == []


def test_reference_leaderboard_uses_common_objects():
    cells = [cell("x", 1, 10, 10), cell("x", 2, 10, 0), cell("y", 1, 10, 5)]
    board = lb.reference_leaderboard(cells)
    assert {r.estimator: (r.n_objects, r.success_rate) for r in board} == {"x": (1, 1.0), "y": (1, 0.5)}


def test_csv_and_markdown(tmp_path):
    board = lb.leaderboard([cell("a", 1, 10, 9, recall=0.3)], [cell("b", 1, 10, 5, recall=0.4)])
    path = lb.write_leaderboard_csv(tmp_path / "leaderboard.csv", board)
    lines = path.read_text().splitlines()
    assert lines[0].split(",")[:5] == ["dataset", "gripper", "estimator", "source", "n_objects"]
    assert {"success_rate", "rank_success", "ar_mssd", "ar_mspd", "ar", "rank_ar"} <= set(lines[0].split(","))
    assert lines[1].startswith("lmo,parallel,a,run,1,10,0.9000,1,")
    md = lb.markdown_leaderboard(board)
    assert "### lmo, parallel" in md and "the rankings disagree" in md


def test_reference_file_round_trip_and_bad_files(tmp_path):
    cells = [cell("x", 1, 10, 7, recall=0.25)]
    path = lb.write_reference(tmp_path / "ref.json", cells, "abc", {"command": "grasp-eval leaderboard"})
    ref = lb.read_reference(path)
    assert ref.cells == tuple(cells) and ref.fingerprint == "abc"
    with pytest.raises(InputError, match="no such leaderboard reference file"):
        lb.read_reference(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"columns": ["x"], "cells": [], "fingerprint": "", "made": {}}))
    with pytest.raises(InputError, match="bad.json.*columns"):
        lb.read_reference(bad)


def test_shipped_reference_matches_the_simulator():
    """The shipped results were simulated by the code as it is: a change to the simulator's
    parameters, the hands, the reference grasps or the trial code changes the fingerprint,
    and then the file must be rebuilt (``grasp-eval leaderboard --build``, README)."""
    from mujoco_grasp_sim.fingerprint import simulation_fingerprint

    ref = lb.read_reference()
    assert ref.fingerprint == simulation_fingerprint(), (
        "the simulator changed since data/leaderboard_reference.json was built: rebuild it")
    assert {c.estimator for c in ref.cells} >= {"zebrapose", "gdrnpp", "megapose"}
    assert {(c.dataset, c.gripper) for c in ref.cells} == {
        (d, g) for d in ("ycbv", "lmo") for g in ("parallel", "underactuated")}
    assert all(0 <= c.n_success <= c.n and c.n_recall <= c.n for c in ref.cells)


def test_fingerprint_ignores_comments_but_not_values(tmp_path):
    import shutil

    from mujoco_grasp_sim import fingerprint as fp

    root = tmp_path / "pkg"
    shutil.copytree(fp.PACKAGE_DIR, root, ignore=shutil.ignore_patterns("__pycache__"))
    before = fp.simulation_fingerprint(root)
    trial = root / "trial.py"
    trial.write_text("# a comment\n" + trial.read_text().replace('"""', '"""Docs. ', 1))
    sim = root / "sim.yaml"
    sim.write_text(sim.read_text() + "\n# another comment\n")
    assert fp.simulation_fingerprint(root) == before
    trial.write_text(trial.read_text() + "\nX_CHANGED = 1\n")
    assert fp.simulation_fingerprint(root) != before


def test_a_broken_reference_file_leaves_the_runs_rows(tmp_path, capsys):
    bad = tmp_path / "ref.json"
    bad.write_text("{")
    rows = [trial(mssd_mm=1.0, mspd_px=1.0)]
    board = lb.run_leaderboard(rows, reference=bad)
    assert [(r.estimator, r.source) for r in board] == [("mine", "run")]
    assert "ref.json: not a leaderboard reference file" in capsys.readouterr().err
