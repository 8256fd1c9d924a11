"""The calibration against both targets (grasp_eval/joint_calibration.py), pure parts: the
large-error target's gap per candidate and cells, and the per-row report."""
from __future__ import annotations

import pytest

from grasp_eval import joint_calibration as jc


def _synth(est: str, obj: int, grip: str, candidate: str, sims: list[int]) -> list[dict]:
    return [{"estimator": f"{est}~synthetic~abc", "obj_id": obj, "gripper": grip,
             "candidate": candidate, "sim": s} for s in sims]


def test_the_target_gap_is_the_mean_over_the_cells_rows_of_the_rate_difference() -> None:
    ref, deeper = "as_configured/reference", "as_configured/deeper_5mm"
    rows = (_synth("dope", 5, "parallel", ref, [1, 1, 1, 0])        # 0.75 against 0.25
            + _synth("ncf", 5, "parallel", ref, [0, 0, 0, 0])       # 0.00 against 0.50
            + _synth("dope", 5, "parallel", deeper, [0, 0, 1, 0])   # 0.25 against 0.25
            + _synth("dope", 3, "parallel", ref, [1, 1]))           # 1.00 against 0.90
    rates = {("dope", 5, "parallel"): 0.25, ("ncf", 5, "parallel"): 0.50,
             ("dope", 3, "parallel"): 0.90, ("dope", 5, "underactuated"): 0.60}
    gap = jc.target_gap_of(rows, rates)
    assert gap(ref, [(5, "parallel")]) == pytest.approx((0.50 + 0.50) / 2)
    assert gap(deeper, [(5, "parallel")]) == pytest.approx(0.0)  # NCF not simulated deeper: left out
    assert gap(ref, [(5, "parallel"), (3, "parallel")]) == pytest.approx((0.5 + 0.5 + 0.1) / 3)
    assert gap(ref, [(5, "underactuated")]) is None  # a row, but no trial under the candidate
    assert gap("grip_25N/reference", [(5, "parallel")]) is None


def test_the_row_report_gives_the_start_and_the_cells_chosen_candidate() -> None:
    ref, deeper = "as_configured/reference", "as_configured/deeper_5mm"
    rows = _synth("dope", 5, "parallel", ref, [1, 1, 1, 0]) + _synth("dope", 5, "parallel", deeper, [0, 1])
    rates = {("dope", 5, "parallel"): 0.25, ("dope", 3, "parallel"): 0.90}
    (five, three) = sorted(jc._cell_rates(rows, rates, {(5, "parallel"): deeper}), key=lambda c: -c["obj_id"])
    assert (five["start"], five["chosen"], five["candidate"]) == (0.75, 0.5, deeper)
    assert (three["start"], three["chosen"], three["candidate"]) == (None, None, None)
