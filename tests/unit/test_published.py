"""Reading the paper authors' published layout (a tiny synthetic copy of it)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from grasp_eval_core.errors import InputError
from grasp_eval_core.published import read_published
from grasp_eval_core.se3 import make_T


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
