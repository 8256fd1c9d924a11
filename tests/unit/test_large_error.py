"""The large-error target's pure parts (grasp_eval/large_error.py): the paper's rows as
shipped, errors drawn with a row's statistics (median and 90th percentile of the
translation error, its share along the camera ray, the symmetry-aware median rotation
error), the Wilson interval and the per-cell report."""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from grasp_eval.large_error import (PaperRow, baselines, cell_report, load_rows, log_sd_from_quantiles, ray_shares,
                                    rotation_errors, translation_errors, wilson)
from grasp_eval_core.errors import InputError
from metrics_node.pose_error import rotation_error_deg


def test_the_shipped_rows_are_the_papers_estimators_with_sane_values() -> None:
    rows = load_rows()
    assert {(r.estimator, r.dataset) for r in rows} == {("dope", "ycbv"), ("ncf", "ycbv"),
                                                         ("epos", "ycbv"), ("epos", "lmo")}
    assert len([r for r in rows if r.estimator == "dope"]) == 6  # no bleach (paper, Sec. IV)
    assert {r.role for r in rows if r.estimator == "epos"} == {"check"}
    for r in rows:
        assert 0 < r.te_median_mm < r.te_p90_mm and r.re_median_deg > 0
        assert set(r.success) == {"parallel", "underactuated"}
        assert all(v is None or 0.0 <= v <= 1.0 for v in r.success.values())
    mustard = next(r for r in rows if r.estimator == "dope" and r.obj_id == 5)
    assert (mustard.re_median_deg, mustard.success["parallel"]) == (26.876, 0.009)


def test_a_file_that_is_not_a_table_of_rows_is_named(tmp_path) -> None:
    bad = tmp_path / "rows.yaml"
    bad.write_text("rows:\n  - {estimator: x}\n")
    with pytest.raises(InputError, match="rows.yaml"):
        load_rows(bad)


def test_translation_errors_have_the_rows_quantiles_and_the_given_ray_shares() -> None:
    rng = np.random.default_rng(0)
    gt = np.c_[rng.uniform(-200, 200, (20000, 2)), rng.uniform(600, 1200, 20000)]
    shares = np.array([0.9, 0.95, 0.99])
    err = translation_errors(gt, 22.0, 48.0, shares, rng)
    length = np.linalg.norm(err, axis=1)
    assert np.median(length) == pytest.approx(22.0, rel=0.03)
    assert np.quantile(length, 0.9) == pytest.approx(48.0, rel=0.03)
    ray = gt / np.linalg.norm(gt, axis=1, keepdims=True)
    along = np.abs((err * ray).sum(1)) / length
    assert set(np.round(along, 6)) <= set(np.round(shares, 6))  # each a drawn share, exactly
    assert 0.3 < np.mean((err * ray).sum(1) > 0) < 0.7  # both signs


def test_ray_shares_of_pose_pairs() -> None:
    T_gt, T_est = np.eye(4), np.eye(4)
    T_gt[:3, 3] = [0.0, 0.0, 1.0]
    T_est[:3, 3] = [0.003, 0.0, 1.004]  # 4 along the ray, 3 across: share 0.8
    same = T_gt.copy()
    assert ray_shares([T_gt, T_gt], [T_est, same]) == pytest.approx([0.8])  # no error: no share


@pytest.mark.parametrize("info", [None, SimpleNamespace(obj_id=1, symmetries_discrete=[],
                                                        symmetries_continuous=[((0, 0, 1), (0, 0, 0))])])
def test_rotation_errors_have_the_rows_symmetry_aware_median(info) -> None:
    rng = np.random.default_rng(1)
    gt = Rotation.random(801, random_state=2).as_matrix()
    E = rotation_errors(gt, 10.0, 0.6, info, rng)
    seen = [rotation_error_deg(E[i] @ gt[i], gt[i], info) for i in range(len(gt))]
    assert np.median(seen) == pytest.approx(10.0, rel=0.03)
    raw = np.degrees(Rotation.from_matrix(E).magnitude())
    if info is not None:  # a turn about the axis is hidden: the drawn turns are larger
        assert np.median(raw) > 11.0
    else:
        assert np.median(raw) == pytest.approx(10.0, rel=0.03)


def test_log_sd_and_wilson() -> None:
    assert log_sd_from_quantiles(10.0, 10.0 * math.exp(1.2815515655446004)) == pytest.approx(1.0)
    assert log_sd_from_quantiles(10.0, 5.0) == 0.0  # no spread where the quantiles say none
    lo, hi = wilson(30, 60)
    assert lo < 0.5 < hi and hi - lo == pytest.approx(0.246, abs=0.005)
    assert wilson(0, 10)[0] == pytest.approx(0.0, abs=1e-12) and wilson(0, 10)[1] > 0.2


def test_cell_report_compares_each_cell_with_its_published_rate() -> None:
    row = PaperRow("dope", "ycbv", 5, "Mustard bottle", "target", 26.9, 22.7, 48.7,
                   {"parallel": 0.009, "underactuated": None})
    sim = [{"estimator": "dope~synthetic", "obj_id": 5, "gripper": "parallel", "sim": s}
           for s in [1] * 3 + [0] * 17]
    trials = [SimpleNamespace(estimator="dope~synthetic", obj_id=5, gripper="parallel",
                              te_mm=float(i), re_deg=20.0) for i in range(20)]
    (cell,) = cell_report([row], sim, trials)  # the underactuated rate is not given: no cell
    assert cell["simulated"] == pytest.approx(0.15) and cell["gap"] == pytest.approx(0.141)
    assert cell["within"] and cell["trials"] == 20 and cell["drawn_te_median_mm"] == 9.5


def test_baselines_predict_from_the_accurate_estimators_outcomes() -> None:
    # accurate pairs of the cell: success iff te <= 10 mm (rotation small throughout)
    published = [SimpleNamespace(estimator=e, obj_id=5, gripper="parallel", te_mm=float(te),
                                 re_deg=2.0, success=int(te <= 10))
                 for e in ("zebrapose", "gdrnpp") for te in range(1, 21)]
    published.append(SimpleNamespace(estimator="epos", obj_id=5, gripper="parallel", te_mm=1.0,
                                     re_deg=1.0, success=0))  # not an accurate estimator: ignored
    drawn = [SimpleNamespace(estimator="dope~synthetic", obj_id=5, gripper="parallel",
                             te_mm=float(te), re_deg=2.0) for te in (5, 8, 30, 40)]
    (key, base), = baselines(published, drawn).items()
    assert key == ("dope", 5, "parallel")  # the paper row's cell
    assert base["constant"] == pytest.approx(0.5) and base["threshold"] == pytest.approx(0.5)
    assert 10.0 <= base["threshold_te_mm"] < 11.0
