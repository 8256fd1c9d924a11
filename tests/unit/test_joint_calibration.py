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


def test_a_dataset_without_large_error_rows_or_a_bad_option_is_one_line(tmp_path, capsys) -> None:
    base = ["--published", str(tmp_path), "--dataset-dir", str(tmp_path), "--out", str(tmp_path / "j.json")]
    assert jc.main([*base, "--dataset", "lmo"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("joint_calibration: error: no large-error target rows for lmo in paper_rows.yaml")
    assert "python -m mujoco_grasp_sim.calibration" in err
    assert jc.main([*base, "--gripper", "tendon"]) == 2
    assert "unknown gripper 'tendon'; known grippers: parallel, underactuated" in capsys.readouterr().err
    assert jc.main([*base, "--objects", "5,x"]) == 2
    assert "--objects: expected comma-separated ids" in capsys.readouterr().err
    assert not (tmp_path / "j.json").exists()  # nothing written for bad input
