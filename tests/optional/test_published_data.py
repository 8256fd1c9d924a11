"""The authors' published data (../shared/data/joyce2025) and real BOP results files.

The tests marked shared_data need ../shared/data and skip without it. The first test
builds a tiny copy of the authors' layout from synthetic numbers, so it always runs.
"""
from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

from pose_estimate_bridge.errors import InputError
from pose_estimate_bridge.published import read_published
from pose_estimate_bridge.results import read_bop_results
from pose_estimate_bridge.se3 import make_T


def _fake_layout(root: Path, n: int = 3, results_lines: int | None = None) -> None:
    """Authors' layout for one estimator/object with n pose pairs (numbers made up)."""
    pe = root / "Pose-Estimates" / "Est" / "YCBV"
    pe.mkdir(parents=True)
    T_gt = np.stack([make_T(np.eye(3), [0.01 * k, 0.0, 0.8]) for k in range(n)])
    T_est = np.stack([make_T(np.eye(3), [0.01 * k, 0.0, 0.81]) for k in range(n)])
    np.savez(pe / "pose_data_ycbv-5-est.npz", T_gt=T_gt, T_est=T_est)
    lines = ["# index", "000048\t7\t*\tFP\t*\t0.1\t*\t*\t*\t*"]
    lines += [f"000048\t{k + 1}\t{k}\tTP\t0.9\t0.8\t1.5\t0.01\t1,2,3,4\t1,2,3,4" for k in range(n)]
    (pe / "ycbv-5-est.txt").write_text("\n".join(lines) + "\n")
    for gdir, g in (("Parallel-Gripper", "parallel"), ("Underactuated-Gripper", "underactuated")):
        d = root / gdir / "Est" / "YCBV"
        d.mkdir(parents=True)
        m = n if results_lines is None else results_lines
        (d / f"ycbv-5-est-{g}-results.txt").write_text(
            "\n".join(f"{k + 1}\t{int(g == 'underactuated' or k == 0)}" for k in range(m)))
    d = root / "BOP-Metrics" / "Est" / "YCBV"
    d.mkdir(parents=True)
    met = ["# metrics"] + ["\t".join(["000048", str(k + 1), "5", "1.5", "0.01"] + ["0.5"] * 10
                                     + ["0.012", "3.5", "0.011", "0.196"]) for k in range(n)]
    (d / "ycbv-est.txt").write_text("\n".join(met) + "\n")


def test_fake_layout_rows_and_count_check(tmp_path):
    _fake_layout(tmp_path / "ok")
    rows = read_published(tmp_path / "ok")
    assert len(rows) == 6
    r = rows[0]
    assert (r.estimator, r.dataset, r.scene_id, r.im_id, r.obj_id, r.gt_id) == \
        ("est", "ycbv", 48, 1, 5, 0)
    assert {x.gripper for x in rows} == {"parallel", "underactuated"}
    assert [x.success for x in rows if x.gripper == "parallel"] == [True, False, False]
    np.testing.assert_allclose(r.gt_t, [0, 0, 800]) and np.testing.assert_allclose(r.est_t, [0, 0, 810])
    assert r.te_view_mm == pytest.approx(10.0) and r.te_mm == pytest.approx(10.0)
    assert r.mssd_mm == pytest.approx(12.0) and r.add_s_mm == pytest.approx(11.0)
    assert r.mspd_px == 3.5 and r.re_deg == 1.5
    _fake_layout(tmp_path / "bad", results_lines=2)
    with pytest.raises(InputError, match="2 trials, but the npz has 3"):
        read_published(tmp_path / "bad")


# Success rates (parallel, underactuated) the data README quotes.
QUOTED = {("gdrnpp", 3): (1.000, 1.000), ("zebrapose", 5): (0.547, 0.980),
          ("gdrnpp", 12): (0.273, 0.773)}


@pytest.mark.shared_data
def test_published_import(shared_data):
    rows = read_published(shared_data / "joyce2025")
    counts = defaultdict(int)
    wins = defaultdict(list)
    for r in rows:
        counts[(r.estimator, r.dataset, r.gripper)] += 1
        wins[(r.estimator, r.dataset, r.obj_id, r.gripper)].append(r.success)
    # Pose pairs per estimator and dataset = the npz rows (TP rows of the index files).
    assert counts[("gdrnpp", "ycbv", "parallel")] == 1787
    assert counts[("zebrapose", "ycbv", "parallel")] == 1788
    assert counts[("gdrnpp", "lmo", "parallel")] == 1514
    assert counts[("zebrapose", "lmo", "underactuated")] == 1432
    assert len(rows) == 2 * (1787 + 1788 + 1514 + 1432)
    assert len({r.key() for r in rows}) == len(rows)
    for (est, obj), (par, und) in QUOTED.items():
        assert np.mean(wins[(est, "ycbv", obj, "parallel")]) == pytest.approx(par, abs=5e-4)
        assert np.mean(wins[(est, "ycbv", obj, "underactuated")]) == pytest.approx(und, abs=5e-4)
    assert not any(wins[("gdrnpp", "lmo", 10, "parallel")])  # egg box: all parallel fail
    # Every pose pair has its BOP metrics, and the index errors fit the poses.
    assert all(r.mssd_mm is not None and r.add_s_mm is not None for r in rows)
    for r in rows[::97]:
        if r.dataset == "ycbv":  # no symmetric objects among the seven
            cos = np.clip((np.trace(r.est_R @ r.gt_R.T) - 1) / 2, -1, 1)
            assert np.degrees(np.arccos(cos)) == pytest.approx(r.re_deg, abs=1e-6)
        assert np.linalg.norm(r.est_t - r.gt_t) == pytest.approx(r.te_mm, abs=1e-6)
        assert 0 <= r.te_view_mm <= r.te_mm + 1e-9


@pytest.mark.shared_data
def test_real_bop_results_files_parse(shared_data):
    files = sorted((shared_data / "bop_toolkit_results").glob("*.csv"))
    assert len(files) == 4
    sizes = {}
    for f in files:
        ests, rep = read_bop_results(f)
        assert rep.skipped == [] and rep.rows == len(ests) > 0
        sizes[f.name.split("_")[0] + "_" + f.name.split("_")[1]] = rep.rows
        for e in ests:
            assert abs(np.linalg.det(e.R) - 1) < 1e-5
    # Row counts the data README gives.
    assert sizes == {"cnos-fastsammegapose_lmo-test": 1645,
                     "cnos-fastsammegapose_ycbv-test": 4914,
                     "gt-pbrreal-rgb-mmodel_lmo-test": 1445, "unittest-minVisib0_lmo-test": 1517}
