"""Optional: the paper's Tables I-III reproduced from the authors' published data.

Needs ../shared/data/joyce2025 (skips otherwise). The expected figures below are the
paper's printed values (Tables I, II and III of pose-estimation-for-grasping.tex), for the
two estimators whose files are in the data set (GDRNPP, ZebraPose).

What matches and how closely:
- Table I, YCB-V sugar box, mustard bottle, gelatin box and bleach, both estimators: all
  eight columns agree to the printed 3 decimals (tolerance 6e-4 = half a unit in the last
  printed digit plus float round-off). Same trials, same outcomes.
- The other rows (YCB-V cracker box, soup can, potted meat can; every LM-O row) come from
  the authors' later study: their files hold a different set of estimates or outcomes, so
  medians move by up to a few mm (up to 8.6 mm for the LM-O egg box), the 90th percentile by
  up to hundreds of mm (YCB-V potted meat can, LM-O egg box: a few far-off estimates more),
  and success rates by up to 0.214. We check success rates within 0.25 there and check
  that each such row really differs (so this list stays honest).
- Table III (AUC, range 0-100) on the rows that match Table I (sugar box, mustard bottle):
  within 0.25. Rotation-error AUCs agree within 0.012; the other metrics' AUCs differ by up to
  0.20 although trials and outcomes are identical, i.e. the paper ordered a few trials
  differently (the README's check figures: 46.8 / 33.1 against 46.768 / 32.963). Later-
  study rows (soup can, LM-O can / drill / duck): within 5 (largest gap 4.64).
- Per pose pair: rotation_error_deg (paper eq. 5, symmetry-aware for egg box and glue)
  and translation_error_mm reproduce the authors' values for all 6521 pose pairs to 1e-9
  (measured 3e-14 deg, 5e-13 mm).
"""
from __future__ import annotations

import math

import pytest

from metrics_node.aggregate import summarize
from grasp_eval_core import published

pytestmark = pytest.mark.shared_data

# (dataset, estimator, obj_id): Rot. Err., Trans. Err., 90th perc. Tr. Err., ADD(-S), MSSD,
# MSPD, success parallel, success underactuated. None: the paper leaves the cell empty.
PAPER_TABLES_I_II = {
    ("ycbv", "gdrnpp", 2): (2.442, 9.364, 14.388, 9.872, 13.766, 7.257, 0.85, 1.0),  # Cracker box
    ("ycbv", "gdrnpp", 3): (1.396, 5.492, 10.136, 5.629, 7.338, 4.342, 1.0, 1.0),  # Sugar box
    ("ycbv", "gdrnpp", 4): (2.727, 6.986, 15.101, 7.065, 8.701, 6.24, 0.535, 0.918),  # Soup can
    ("ycbv", "gdrnpp", 5): (2.913, 4.607, 7.651, 4.828, 7.846, 5.275, 0.907, 1.0),  # Mustard bottle
    ("ycbv", "gdrnpp", 8): (7.181, 5.076, 27.415, 6.137, 10.944, 7.027, 0.813, 1.0),  # Gelatin box
    ("ycbv", "gdrnpp", 9): (1.663, 4.126, 21.308, 4.254, 5.551, 3.697, 0.878, 0.928),  # Potted meat
    ("ycbv", "gdrnpp", 12): (2.985, 8.606, 36.355, 9.009, 12.74, 8.454, 0.273, 0.773),  # Bleach
    ("ycbv", "zebrapose", 2): (1.551, 8.791, 13.118, 8.841, 12.126, 6.199, 0.856, 1.0),
    ("ycbv", "zebrapose", 3): (1.573, 6.899, 14.527, 6.997, 9.028, 5.204, 0.925, 1.0),
    ("ycbv", "zebrapose", 4): (1.967, 5.123, 16.242, 5.405, 6.855, 5.804, 0.62, 0.918),
    ("ycbv", "zebrapose", 5): (2.863, 3.719, 11.034, 4.721, 8.415, 7.026, 0.547, 0.98),
    ("ycbv", "zebrapose", 8): (1.392, 5.296, 17.733, 5.363, 6.825, 3.261, 0.96, 1.0),
    ("ycbv", "zebrapose", 9): (1.58, 8.278, 21.112, 8.285, 9.313, 4.99, 0.796, 0.961),
    ("ycbv", "zebrapose", 12): (2.862, 8.25, 55.863, 8.758, 12.473, 7.957, 0.203, 0.763),
    ("lmo", "gdrnpp", 1): (3.948, 9.604, 22.075, 9.819, 12.292, 4.539, 0.142, 0.821),  # Ape
    ("lmo", "gdrnpp", 5): (3.405, 11.347, 23.162, 11.931, 16.127, 5.25, 0.888, 0.949),  # Can
    ("lmo", "gdrnpp", 6): (3.948, 13.426, 30.24, 13.675, 17.509, 4.134, 0.274, 0.847),  # Cat
    ("lmo", "gdrnpp", 8): (3.112, 11.156, 26.569, 11.733, 16.898, 5.254, 0.59, 0.708),  # Drill
    ("lmo", "gdrnpp", 9): (7.659, 19.038, 31.551, 19.9, 24.307, 6.008, 0.308, 0.385),  # Duck
    ("lmo", "gdrnpp", 10): (6.686, 51.891, 694.946, 20.611, 198.821, 84.249, None, 0.286),  # Egg box
    ("lmo", "gdrnpp", 11): (6.214, 14.888, 45.016, 6.98, 19.166, 6.67, 0.787, 0.951),  # Glue
    ("lmo", "gdrnpp", 12): (4.431, 22.042, 39.907, 22.082, 26.724, 6.057, 0.171, 0.181),  # Hole-p.
    ("lmo", "zebrapose", 1): (3.613, 8.398, 18.365, 8.48, 10.533, 4.981, 0.219, 0.825),
    ("lmo", "zebrapose", 5): (2.958, 5.752, 12.421, 6.783, 9.723, 4.349, 0.944, 0.983),
    ("lmo", "zebrapose", 6): (3.52, 10.338, 24.029, 10.978, 14.901, 3.94, 0.39, 0.878),
    ("lmo", "zebrapose", 8): (2.522, 9.326, 20.68, 9.546, 13.089, 4.936, 0.669, 0.792),
    ("lmo", "zebrapose", 9): (7.423, 7.293, 14.117, 8.742, 13.705, 5.902, 0.596, 0.519),
    ("lmo", "zebrapose", 10): (5.199, 23.191, 1041.358, 10.242, 177.739, 81.047, None, 0.632),
    ("lmo", "zebrapose", 11): (4.112, 11.98, 32.02, 5.018, 14.751, 4.769, 0.882, 0.958),
    ("lmo", "zebrapose", 12): (4.271, 9.562, 21.111, 10.003, 13.803, 6.15, 0.601, 0.684),
}
TABLE_I_II_FIELDS = ("re_med_deg", "te_med_mm", "te_p90_mm", "add_s_med_mm", "mssd_med_mm",
                     "mspd_med_px")

# AUC Rot., Trans., ADD(-S), MSSD for the parallel gripper, then the same for underactuated.
PAPER_TABLE_III = {
    ("ycbv", "gdrnpp", 3): (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    ("ycbv", "gdrnpp", 4): (29.714, 13.573, 13.448, 13.587, 1.327, 0.516, 0.513, 0.475),
    ("ycbv", "gdrnpp", 5): (4.029, 13.178, 10.422, 10.064, 0.0, 0.0, 0.0, 0.0),
    ("ycbv", "zebrapose", 3): (1.247, 0.302, 0.302, 0.296, 0.0, 0.0, 0.0, 0.0),
    ("ycbv", "zebrapose", 4): (31.318, 8.788, 8.769, 9.292, 5.525, 0.56, 0.547, 0.453),
    ("ycbv", "zebrapose", 5): (46.768, 32.963, 28.053, 26.131, 2.61, 0.017, 0.017, 0.017),
    ("lmo", "gdrnpp", 5): (7.158, 2.645, 2.458, 2.792, 1.453, 0.252, 0.275, 0.202),
    ("lmo", "gdrnpp", 8): (34.231, 22.092, 20.166, 19.229, 26.539, 8.458, 8.167, 8.763),
    ("lmo", "gdrnpp", 9): (68.248, 55.686, 55.438, 56.739, 47.296, 51.029, 49.592, 47.107),
    ("lmo", "zebrapose", 5): (3.692, 0.386, 0.441, 0.719, 0.312, 0.014, 0.014, 0.014),
    ("lmo", "zebrapose", 8): (23.268, 14.383, 14.722, 12.824, 12.965, 4.278, 4.355, 4.182),
    ("lmo", "zebrapose", 9): (36.898, 23.623, 24.266, 25.465, 44.644, 45.165, 44.899, 44.917),
}
AUC_FIELDS = ("auc_re", "auc_te", "auc_add_s", "auc_mssd")

# Rows whose published files are the paper's own data (everything else: the later study).
SAME_AS_PAPER = {(ds, est, obj) for ds in ("ycbv",) for est in ("gdrnpp", "zebrapose")
                 for obj in (3, 5, 8, 12)}
EXACT_TOL = 6e-4          # printed with 3 decimals
SUCCESS_TOL_LATER = 0.25  # later study: largest gap 0.214
AUC_TOL_SAME = 0.25       # largest gap 0.20
AUC_TOL_LATER = 5.0       # largest gap 4.64


@pytest.fixture(scope="module")
def cells(shared_data):
    rows = published.read_published(shared_data / "joyce2025")
    return {(s.dataset, s.estimator, s.obj_id, s.gripper): s for s in summarize(rows)}


def _ours_table_i(cells, key):
    par, und = cells[key + ("parallel",)], cells[key + ("underactuated",)]
    return tuple(getattr(par, f) for f in TABLE_I_II_FIELDS) + (par.success_rate, und.success_rate)


def test_data_holds_every_row_of_the_two_estimators(cells):
    for key in PAPER_TABLES_I_II:
        for gripper in ("parallel", "underactuated"):
            assert key + (gripper,) in cells, key
            assert cells[key + (gripper,)].n_no_outcome == 0


def test_table_i_rows_from_the_paper_study_match_to_printed_precision(cells):
    compared = 0
    for key in sorted(SAME_AS_PAPER):
        ours = _ours_table_i(cells, key)
        for name, got, want in zip(TABLE_I_II_FIELDS + ("sr_par", "sr_und"), ours,
                                   PAPER_TABLES_I_II[key]):
            assert got == pytest.approx(want, abs=EXACT_TOL), (key, name)
            compared += 1
    assert compared == 64


def test_later_study_rows_differ_but_success_rates_stay_close(cells):
    for key, paper in PAPER_TABLES_I_II.items():
        if key in SAME_AS_PAPER:
            continue
        ours = _ours_table_i(cells, key)
        assert max(abs(o - p) for o, p in zip(ours, paper) if p is not None) > EXACT_TOL, key
        for got, want in zip(ours[6:], paper[6:]):
            if want is not None:
                assert got == pytest.approx(want, abs=SUCCESS_TOL_LATER), key


def test_egg_box_parallel_gripper_never_succeeds(cells):
    # The paper leaves the cell empty: the parallel gripper cannot grasp the egg box.
    for est in ("gdrnpp", "zebrapose"):
        assert cells[("lmo", est, 10, "parallel")].success_rate == 0.0


def test_table_iii_aucs(cells):
    for key, paper in PAPER_TABLE_III.items():
        tol = AUC_TOL_SAME if key in SAME_AS_PAPER else AUC_TOL_LATER
        ours = [getattr(cells[key + (g,)], f) for g in ("parallel", "underactuated")
                for f in AUC_FIELDS]
        for got, want in zip(ours, paper):
            assert not math.isnan(got)
            assert got == pytest.approx(want, abs=tol), key
    # The README's check figures (ZebraPose mustard bottle, parallel gripper).
    zebra = cells[("ycbv", "zebrapose", 5, "parallel")]
    assert zebra.auc_re == pytest.approx(46.8, abs=0.05)
    assert zebra.auc_te == pytest.approx(33.1, abs=0.05)


def test_rotation_and_translation_errors_of_every_published_pose_pair(shared_data):
    """Our eq. 5 rotation error and translation error reproduce the authors' per-estimate
    values (symmetry-aware for LM-O egg box and glue, with the symmetries of
    derived/lmo_models_info_reconstructed.json) to float round-off."""
    import json

    import numpy as np

    from metrics_node.pose_error import rotation_error_deg, translation_error_mm
    from grasp_eval_core.bop import ModelInfo

    raw = json.loads((shared_data / "derived" / "lmo_models_info_reconstructed.json").read_text())
    lmo = {int(k): ModelInfo(obj_id=int(k), diameter_mm=float(v["diameter"]),
                             min_mm=np.zeros(3), size_mm=np.zeros(3),
                             symmetries_discrete=np.asarray(v.get("symmetries_discrete", []),
                                                            dtype=float).reshape(-1, 4, 4))
           for k, v in raw.items() if k.isdigit()}
    assert sum(info.is_symmetric for info in lmo.values()) == 2
    rows = [r for r in published.read_published(shared_data / "joyce2025")
            if r.gripper == "parallel"]
    assert len(rows) == 6521
    worst_re = worst_te = 0.0
    for r in rows:
        info = lmo[r.obj_id] if r.dataset == "lmo" else None  # no YCB-V study object is symmetric
        worst_re = max(worst_re, abs(rotation_error_deg(r.est_R, r.gt_R, info) - r.re_deg))
        worst_te = max(worst_te, abs(translation_error_mm(r.est_t, r.gt_t) - r.te_mm))
    assert worst_re < 1e-9  # degrees; measured 3e-14
    assert worst_te < 1e-9  # mm; measured 5e-13
