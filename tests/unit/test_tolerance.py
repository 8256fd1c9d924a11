"""Tolerance tables: e90 from trials (hand cases), its interval, margins, files."""
from __future__ import annotations

import math

import numpy as np
import pytest

from grasp_eval_core.errors import InputError
from grasp_eval_core.trials import TrialRow
from metrics_node import tolerance as tol


def test_e90_hand_case():
    # Sorted: 1 ok, 2 ok, ..., 9 ok, 10 fail, 11 fail, 12 fail, ...
    errors = list(range(1, 21))
    success = [True] * 9 + [False] * 11
    # Cumulative rates: k = 9 -> 9/9, k = 10 -> 9/10 = 0.9 (kept), k = 11 -> 9/11 < 0.9.
    assert tol.e90(errors, success) == (10.0, False)
    # An early failure does not end it: rate recovers to >= 0.9 later.
    errors = list(range(1, 11))
    success = [False] + [True] * 9
    assert tol.e90(errors, success) == (10.0, True)  # kept up to the largest error: a bound
    # Tied errors are admitted together: 1 ok, 2 ok, 2 fail gives 2/3 at 2, not 2/2.
    assert tol.e90([1.0, 2.0, 2.0], [True, True, False], level=0.9) == (1.0, False)
    assert tol.e90([1.0, 2.0], [False, False]) == (0.0, False)


def test_e90_interval_brackets_a_sharp_threshold():
    rng = np.random.default_rng(1)
    errors = rng.uniform(0, 40, 400)
    success = errors < 20.0
    v, bound = tol.e90(errors, success)
    lo, hi = tol.e90_interval(errors, success)
    assert not bound and lo <= v <= hi
    assert 18.0 < v < 24.0  # the cumulative rate falls under 0.9 a little past 20


def trial(obj_id, success, te_view, te, re, gripper="parallel", i=0):
    return TrialRow(estimator="e", dataset="ycbv", scene_id=1, im_id=i, obj_id=obj_id, gt_id=0,
                    gripper=gripper, score=1.0, visib_fract=1.0, gt_R=np.eye(3),
                    gt_t=np.array([0, 0, 700.0]), est_R=np.eye(3), est_t=np.array([0, 0, 700.0]),
                    success=success, te_view_mm=te_view, te_mm=te, re_deg=re)


def test_table_components_and_small_cells():
    rows = [trial(1, e < 10, e, e, e / 2, i=i) for i, e in enumerate(np.linspace(0, 20, 41))]
    rows += [trial(2, True, 1.0, 1.0, 1.0, i=i) for i in range(5)]  # too few: empty
    margins = {("ycbv", 1, "parallel"): {k: 0.01 for k in tol.MARGIN_KEYS} | {"offset_-y_m": 0.004}}
    table = tol.tolerance_table(rows, margins)
    assert [(r.obj_id, r.n_trials) for r in table] == [(1, 41), (2, 5)]
    a, b = table
    assert a.margin_x_mm == pytest.approx(10.0) and a.margin_y_mm == pytest.approx(4.0)
    assert a.margin_rx_deg == pytest.approx(math.degrees(0.01))
    assert a.e90_ray_mm == pytest.approx(10.5) and a.e90_rot_deg == pytest.approx(5.25)
    # Every trial is 0 mm across the ray, and together they succeed less than 90%.
    assert (a.e90_across_mm, a.e90_across_bound) == (0.0, False)
    assert math.isnan(b.e90_ray_mm) and math.isnan(b.margin_x_mm)


def test_margins_file_round_trip_and_errors(tmp_path):
    m = {("lmo", 5, "underactuated"): {k: 0.02 for k in tol.MARGIN_KEYS}}
    path = tol.write_margins(tmp_path / "margins.json", m)
    assert tol.read_margins(path) == m
    bad = tmp_path / "bad.json"
    bad.write_text('{"lmo 5 parallel": {"offset_+x_m": 0.01}}')
    with pytest.raises(InputError, match="bad.json: not a margins file: lmo 5 parallel: missing offset_-x_m"):
        tol.read_margins(bad)
    bad.write_text("[")
    with pytest.raises(InputError, match="bad.json:1: malformed JSON in margins file"):
        tol.read_margins(bad)


def test_csv_and_markdown(tmp_path):
    rows = [trial(1, e < 10, e, e, e, i=i) for i, e in enumerate(np.linspace(0, 20, 30))]
    table = tol.tolerance_table(rows)
    path = tol.write_tolerance_csv(tmp_path / "tolerance.csv", table)
    header = path.read_text().splitlines()[0].split(",")
    assert header[:4] == ["dataset", "obj_id", "gripper", "margin_x_mm"]
    assert "e90_ray_mm" in header and "e90_rot_hi" in header
    md = tol.markdown_tolerance(table)
    assert "## Tolerance" in md and "| ycbv | 1 | parallel |" in md


def test_markdown_says_never_when_no_error_level_keeps_90_percent():
    rows = [trial(1, i % 2 == 0, float(i), float(i), float(i), i=i) for i in range(30)]
    (row,) = tol.tolerance_table(rows)
    assert row.e90_ray_mm == 0.0 and not row.e90_ray_bound
    assert tol.markdown_tolerance([row]).count("| never 90% [") == 3
