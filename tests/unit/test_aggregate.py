"""AUC of the cumulative failure curve and per-cell summaries."""
from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from metrics_node.aggregate import SUMMARY_COLUMNS, auc_failure, summarize, write_summary_csv
from grasp_eval_core.errors import InputError
from grasp_eval_core.trials import TrialRow


def trial(obj_id=5, gripper="parallel", success=True, estimator="est", dataset="ycbv",
          im_id=1, **metrics) -> TrialRow:
    return TrialRow(estimator=estimator, dataset=dataset, scene_id=48, im_id=im_id,
                    obj_id=obj_id, gt_id=0, gripper=gripper, score=1.0, visib_fract=0.9,
                    gt_R=np.eye(3), gt_t=np.array([0.0, 0.0, 700.0]), est_R=np.eye(3),
                    est_t=np.array([0.0, 0.0, 700.0]), success=success, **metrics)


def test_auc_all_successes_is_zero():
    assert auc_failure([3.0, 1.0, 2.0], [1, 1, 1]) == 0.0


@pytest.mark.parametrize("n", [1, 2, 5, 40])
def test_auc_all_failures_is_100_n_minus_1_over_n(n):
    # y_k = 1 for every k, x runs from 100/n to 100: a rectangle of width 100 (n-1)/n.
    assert auc_failure(np.arange(n, dtype=float), [0] * n) == pytest.approx(100.0 * (n - 1) / n)


def test_auc_hand_case():
    # Sorted by metric: fail (0.1), success (0.2), fail (0.3), success (0.4).
    # y = 1, 1/2, 2/3, 1/2 at x = 25, 50, 75, 100.
    # Area = 25 * ((1 + 1/2) + (1/2 + 2/3) + (2/3 + 1/2)) / 2 = 25 * 23/12.
    auc = auc_failure([0.3, 0.1, 0.4, 0.2], [False, False, True, True])
    assert auc == pytest.approx(25.0 * 23.0 / 12.0)


def test_auc_rewards_a_predictive_metric():
    # Failures at high error: the curve stays 0 until the failures are admitted.
    good = auc_failure([1, 2, 3, 4], [1, 1, 0, 0])
    bad = auc_failure([4, 3, 2, 1], [1, 1, 0, 0])
    assert good == pytest.approx(25.0 * (0 + 0 + 1 / 3 + 1 / 3 + 1 / 2) / 2)
    assert bad > good


def test_auc_ties_keep_input_order():
    assert auc_failure([1.0, 1.0], [0, 1]) == pytest.approx(50.0 * (1 + 0.5) / 2)
    assert auc_failure([1.0, 1.0], [1, 0]) == pytest.approx(50.0 * (0 + 0.5) / 2)


def test_auc_drops_unknown_pairs_and_checks_lengths():
    assert auc_failure([np.nan, 1.0, 2.0], [0, 1, 0]) == auc_failure([1.0, 2.0], [1, 0])
    assert auc_failure([1.0, 2.0, 5.0], [1, None, 0]) == auc_failure([1.0, 5.0], [1, 0])
    assert math.isnan(auc_failure([np.nan], [1]))
    assert math.isnan(auc_failure([], []))
    with pytest.raises(InputError, match="2 metric values but 3 outcomes"):
        auc_failure([1.0, 2.0], [1, 0, 1])


def test_summarize_cell_statistics():
    te = np.arange(1.0, 11.0)
    rows = [trial(im_id=i, success=(i % 2 == 0), te_mm=float(v), re_deg=float(2 * v),
                  add_s_mm=float(v), mssd_mm=float(v + 1), mspd_px=None if i == 0 else 3.0)
            for i, v in enumerate(te)]
    rows.append(trial(im_id=99, success=None, te_mm=None))  # not simulated, no metrics
    (s,) = summarize(rows)
    assert (s.estimator, s.dataset, s.obj_id, s.gripper, s.n) == ("est", "ycbv", 5, "parallel", 11)
    assert s.te_med_mm == pytest.approx(5.5)
    assert s.re_med_deg == pytest.approx(11.0)
    assert s.te_p90_mm == pytest.approx(9.1)  # numpy linear: 9 + 0.1 * (10 - 9)
    assert s.mssd_med_mm == pytest.approx(6.5)
    assert s.mspd_med_px == 3.0
    assert s.success_rate == pytest.approx(0.5) and s.n_no_outcome == 1
    expected = auc_failure(te, [i % 2 == 0 for i in range(10)])
    assert s.auc_te == pytest.approx(expected) and s.auc_add_s == pytest.approx(expected)


def test_summarize_groups_and_orders_cells():
    rows = [trial(obj_id=8, gripper="underactuated", te_mm=1.0),
            trial(obj_id=8, gripper="parallel", te_mm=1.0, success=False),
            trial(obj_id=2, gripper="underactuated", te_mm=1.0),
            trial(obj_id=2, estimator="other", te_mm=4.0),
            trial(obj_id=1, dataset="lmo", te_mm=2.0)]
    keys = [(s.dataset, s.estimator, s.obj_id, s.gripper) for s in summarize(rows)]
    assert keys == [("ycbv", "est", 2, "underactuated"), ("ycbv", "est", 8, "parallel"),
                    ("ycbv", "est", 8, "underactuated"), ("ycbv", "other", 2, "parallel"),
                    ("lmo", "est", 1, "parallel")]


def test_cell_without_values_gives_nan_not_zero():
    (s,) = summarize([trial(success=None), trial(success=None, im_id=2)])
    assert s.n == 2 and s.n_no_outcome == 2
    assert math.isnan(s.success_rate) and math.isnan(s.te_med_mm) and math.isnan(s.auc_re)


def test_write_summary_csv(tmp_path):
    rows = [trial(te_mm=1.25, re_deg=0.1, success=True), trial(te_mm=2.5, success=False, im_id=2)]
    path = write_summary_csv(tmp_path / "out" / "summary.csv", summarize(rows))
    with path.open() as f:
        table = list(csv.DictReader(f))
    assert tuple(table[0]) == SUMMARY_COLUMNS
    assert SUMMARY_COLUMNS[:16] == ("estimator", "dataset", "obj_id", "gripper", "n", "re_med_deg",
                                    "te_med_mm", "te_p90_mm", "add_s_med_mm", "mssd_med_mm",
                                    "mspd_med_px", "success_rate", "auc_re", "auc_te",
                                    "auc_add_s", "auc_mssd")
    assert float(table[0]["te_med_mm"]) == 1.875 and table[0]["mssd_med_mm"] == ""
    assert float(table[0]["auc_te"]) == pytest.approx(50.0 * (0 + 0.5) / 2)
