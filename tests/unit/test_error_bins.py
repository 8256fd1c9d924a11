"""Success against error, published and simulated (grasp_eval/error_bins.py): the bins and
the per-cell report."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from grasp_eval.error_bins import (ROTATION_BINS_DEG, axis_sensitivity, binned, fit_logistic, hand_errors,
                                   markdown, report, tolerances)
from grasp_eval_core.se3 import make_T


def test_binned_counts_each_pair_once_and_gives_both_rates() -> None:
    bins = binned([1.0, 3.0, 3.5, 20.0], [1, 1, 0, 0], [1, 1, 1, 1], ROTATION_BINS_DEG)
    assert [b["pairs"] for b in bins] == [1, 2, 0, 0, 1]
    assert bins[1]["published"] == pytest.approx(0.5) and bins[1]["simulated"] == 1.0
    assert math.isnan(bins[2]["published"])  # an empty bin has no rate
    assert (bins[0]["lo"], bins[0]["hi"]) == (0.0, 2.0)


def test_report_and_markdown_per_cell() -> None:
    rows = [{"obj_id": 5, "gripper": "parallel", "published": p, "sim": s, "re_deg": re, "te_mm": te}
            for p, s, re, te in [(1, 1, 1.0, 3.0), (0, 1, 10.0, 30.0), (0, 0, 10.0, 50.0)]]
    (cell,) = report(rows)["cells"]
    assert (cell["pairs"], cell["published"]) == (3, pytest.approx(1 / 3))
    assert cell["simulated"] == pytest.approx(2 / 3)
    text = markdown({"cells": [cell]})
    assert "**object 5, parallel** (3 pairs; published 0.333, simulated 0.667)" in text
    assert "| rotation error | 0-2 deg | 8-16 deg |" in text
    assert "| translation error | 0-5 mm | 20-40 mm | ≥40 mm |" in text
    # two-way: each error among the pairs whose other error is small (here only the first)
    assert [b["pairs"] for b in cell["translation_given_small_rotation"]] == [1, 0, 0, 0, 0]
    assert [b["pairs"] for b in cell["rotation_given_small_translation"]] == [1, 0, 0, 0, 0]
    assert "| translation error (re < 4 deg) | 0-5 mm |" in text


def _grasp() -> np.ndarray:
    """A hand base 0.1 m above the model origin, approaching along -z of the model, closing along x."""
    R = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # hand x, y, z in model axes
    return make_T(R, [0.0, 0.0, 0.1])


def test_hand_errors_are_the_grasp_centres_displacement_and_rotation_in_the_hand_frame() -> None:
    T_obj_hand, tcp = _grasp(), 0.1  # the grasp centre at the model origin
    T_gt = make_T(Rotation.from_euler("xyz", [10, -20, 30], degrees=True).as_matrix(), [0.1, 0.2, 0.7])
    # the estimate 4 mm off along model +x and 3 mm along +z: the hand follows it (eq. 4), 4 mm
    # along the model's +x (its +y, the closing axis) and 3 mm along the model's +z (its -z:
    # short of the grasp along the approach)
    off = make_T(np.eye(3), [0.004, 0.0, 0.003])
    e = hand_errors(T_gt, T_gt @ off, T_obj_hand, tcp)
    np.testing.assert_allclose(e, [0.0, 4.0, -3.0, 0.0, 0.0, 0.0], atol=1e-9)
    # a rotation about the grasp centre (the model origin) about the model's x, the hand's y:
    # no displacement of the centre, a rotation about the closing axis only
    turn = make_T(Rotation.from_euler("x", 5, degrees=True).as_matrix(), [0.0, 0.0, 0.0])
    e = hand_errors(T_gt, T_gt @ turn, T_obj_hand, tcp)
    np.testing.assert_allclose(e[:3], 0.0, atol=1e-9)
    np.testing.assert_allclose(np.abs(e[3:]), [0.0, 5.0, 0.0], atol=1e-9)


def test_the_logistic_model_finds_each_axis_tolerance_and_says_when_there_is_none() -> None:
    rng = np.random.default_rng(0)
    X = rng.uniform(0.0, 20.0, size=(4000, 2))
    # success iff the first feature is below 8 (noisy edge); the second one does not matter
    y = (X[:, 0] + rng.normal(0.0, 0.5, len(X)) < 8.0).astype(float)
    b0, w = fit_logistic(X, y, l2=1e-4)
    tol = tolerances(b0, w)
    assert tol[0] == pytest.approx(8.0, abs=0.5)
    assert tol[1] > 100.0 or tol[1] == math.inf
    assert tolerances(-1.0, np.array([-0.5, 0.2])) == [0.0, 0.0]  # fails even at zero error
    assert tolerances(2.0, np.array([-0.5, 0.2])) == [4.0, math.inf]


def test_axis_sensitivity_tells_a_fragile_published_cell_from_a_tolerant_simulated_one() -> None:
    rng = np.random.default_rng(1)
    E = rng.normal(0.0, 6.0, size=(600, 6))
    published = (np.abs(E[:, 2]) < 3.0).astype(int)  # theirs: 3 mm along the approach
    simulated = (np.abs(E[:, 2]) < 12.0).astype(int)  # ours: 12 mm
    ax = axis_sensitivity(E, published, simulated)
    assert ax["published"]["translation_mm"][2] == pytest.approx(3.0, abs=1.0)
    assert ax["simulated"]["translation_mm"][2] > 9.0
    rows = [{"obj_id": 5, "gripper": "parallel", "published": int(p), "sim": int(s), "re_deg": 1.0,
             "te_mm": 1.0, "estimator": "zebrapose", "index": k}
            for k, (p, s) in enumerate(zip(published, simulated))]
    errors = {("zebrapose", 5, "parallel", k): E[k] for k in range(len(E))}
    (cell,) = report(rows, errors)["cells"]
    assert cell["axes"]["published"]["translation_mm"][2] == pytest.approx(3.0, abs=1.0)
    assert "| object | gripper | along x (mm) |" in markdown({"cells": [cell]})
    assert "axes" not in report(rows[:10], errors)["cells"][0]  # too few pairs for a model
