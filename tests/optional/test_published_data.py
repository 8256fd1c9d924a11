"""The authors' published data (../shared/data/joyce2025) and real BOP results files.

These tests need ../shared/data and skip without it (tests/unit/test_published.py checks
the reader on a synthetic copy of the layout).
"""
from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

from grasp_eval_core.errors import InputError
from grasp_eval_core.published import read_published
from grasp_eval_core.results import read_bop_results
from grasp_eval_core.se3 import make_T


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
    assert len({r.id for r in rows}) == len(rows)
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
        # The LM-O ground truth written as results files is orthonormal only to ~1e-2: it
        # needs the looser tolerance, the estimators' own files pass the default 1e-3.
        gt_file = not f.name.startswith("cnos")
        if gt_file:
            with pytest.raises(InputError, match="not orthonormal"):
                read_bop_results(f)
        ests, rep = read_bop_results(f, ortho_tol=2e-2 if gt_file else 1e-3)
        assert rep.skipped == [] and rep.rows == len(ests) > 0
        sizes[f.name.split("_")[0] + "_" + f.name.split("_")[1]] = rep.rows
        for e in ests:
            assert abs(np.linalg.det(e.R) - 1) < 1e-5
    # Row counts the data README gives.
    assert sizes == {"cnos-fastsammegapose_lmo-test": 1645,
                     "cnos-fastsammegapose_ycbv-test": 4914,
                     "gt-pbrreal-rgb-mmodel_lmo-test": 1445, "unittest-minVisib0_lmo-test": 1517}
