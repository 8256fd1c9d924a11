"""The held-out calibration protocol: its statistics, the tuning that sees only its own part,
the baselines, and a resumable run (pure parts; the simulator runs in the optional test)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from grasp_eval_core.errors import InputError
from mujoco_grasp_sim import calibration
from mujoco_grasp_sim.calibration import (PublishedTrial, cohen_kappa, fit_threshold_rule,
                                          holdout, run_trials)


def test_cohen_kappa() -> None:
    assert cohen_kappa([1, 0, 1, 0], [1, 0, 1, 0]) == pytest.approx(1.0)
    assert cohen_kappa([1, 0, 1, 0], [0, 1, 0, 1]) == pytest.approx(-1.0)
    # 8 of 10 agree, both say yes half of the time: p_e = 0.5, kappa = 0.6
    a = [1, 1, 1, 1, 1, 0, 0, 0, 0, 0]
    b = [1, 1, 1, 1, 0, 1, 0, 0, 0, 0]
    assert cohen_kappa(a, b) == pytest.approx(0.6)
    assert np.isnan(cohen_kappa([1, 1, 1], [1, 1, 1]))  # one class: kappa undefined
    assert cohen_kappa([1, 1, 1, 1], [1, 1, 0, 1]) == pytest.approx(0.0)  # constant predictor


def test_threshold_rule_separates_what_it_can() -> None:
    te = [1, 2, 3, 10, 20, 2]
    re = [1, 1, 1, 1, 1, 30]
    y = [1, 1, 1, 0, 0, 0]
    a, b = fit_threshold_rule(te, re, y)
    assert 3 <= a < 10 and 1 <= b < 30
    assert fit_threshold_rule(te, re, [1] * 6) == (np.inf, np.inf)  # all success: "always"


def _published(est: str, obj: int, grip: str, n: int, rate: float) -> list[PublishedTrial]:
    eye = np.eye(4)
    return [PublishedTrial(est, obj, grip, k, eye, eye, int(k < rate * n), float(k), 0.0)
            for k in range(n)]


def _rows(trials, candidate: str, sim_of) -> list[dict]:
    return [{"key": calibration.trial_key(t, candidate), "estimator": t.estimator, "obj_id": t.obj_id,
             "gripper": t.gripper, "index": t.index, "candidate": candidate, "published": t.success,
             "sim": int(sim_of(t)), "te_mm": t.te_mm, "re_deg": t.re_deg} for t in trials]


def test_the_global_setting_is_chosen_per_gripper_on_the_tuning_part() -> None:
    zebra = _published("zebrapose", 5, "parallel", 10, 0.3) + _published("zebrapose", 5, "underactuated", 10, 0.9)
    gdr = _published("gdrnpp", 5, "parallel", 10, 0.3)
    rows = (_rows(zebra, "as_configured/reference", lambda t: 1)
            + _rows(zebra, "grip_25N/reference", lambda t: t.success if t.gripper == "parallel" else 0)
            # on the held-out part a weaker grip would look even better: it is not looked at
            + _rows(gdr, "grip_10N/reference", lambda t: t.success))
    assert calibration.chosen_settings(rows, "zebrapose") == {"parallel": "grip_25N",
                                                               "underactuated": "as_configured"}


def test_holdout_tunes_on_its_own_part_only() -> None:
    zebra = _published("zebrapose", 5, "parallel", 20, 0.5)
    gdr = _published("gdrnpp", 5, "parallel", 20, 0.5)
    ref, deeper = "as_configured/reference", "as_configured/deeper_5mm"
    rows = (
        # the reference placement agrees with ZebraPose's outcomes, the deeper one with
        # GDRNPP's, and each is always wrong on the other estimator
        _rows(zebra, ref, lambda t: t.success) + _rows(gdr, ref, lambda t: 1 - t.success)
        + _rows(zebra, deeper, lambda t: 1 - t.success) + _rows(gdr, deeper, lambda t: t.success)
        # a weaker grip that is always wrong: never chosen (a tie with the reference
        # placement's 0 on GDRNPP goes to the configuration as written)
        + _rows(zebra, "grip_10N/reference", lambda t: 1 - t.success)
        + _rows(gdr, "grip_10N/reference", lambda t: 1 - t.success))
    fold = holdout(rows, zebra + gdr, tune_on="zebrapose")
    (cell,) = fold["cells"]
    # chosen on ZebraPose, scored on GDRNPP, where that choice is always wrong
    assert fold["settings"] == {"parallel": "as_configured"}
    assert cell["chosen"] == ref and cell["tune_agreement"] == 1.0
    assert cell["sim"]["agreement"] == 0.0 and fold["pooled"]["sim"]["kappa"] == pytest.approx(-1.0)
    # the ceiling looks at the held-out part itself: there the deeper placement is exact
    assert cell["ceiling_placement"] == "deeper_5mm" and cell["ceiling"]["agreement"] == 1.0
    assert fold["pooled"]["ceiling"]["agreement"] == 1.0
    report = {"dataset": "lmo", "meshes": "test meshes", "n_sampled": 40, "per_cell": 20,
              "seed": 0, "estimators": ["gdrnpp", "zebrapose"], "folds": [fold]}
    assert ("Ceiling of the per-cell placement (chosen on the held-out trials themselves): "
            "1.00 / 1.00.") in calibration.markdown(report)
    other = holdout(rows, zebra + gdr, tune_on="gdrnpp")
    assert other["cells"][0]["chosen"] == deeper and other["cells"][0]["sim"]["agreement"] == 0.0
    # baselines fitted on the tuning part: success iff te <= 9 separates both parts exactly
    assert cell["threshold"]["agreement"] == 1.0 and cell["threshold_te_mm"] == pytest.approx(9.0)
    assert cell["constant"]["agreement"] == 0.5 and cell["constant"]["kappa"] == 0.0


def _fake_run_one(task):
    t, candidate = task
    return {"key": calibration.trial_key(t, candidate), "estimator": t.estimator,
            "obj_id": t.obj_id, "gripper": t.gripper, "index": t.index, "candidate": candidate,
            "published": t.success, "sim": 1, "te_mm": t.te_mm, "re_deg": t.re_deg}


def test_an_interrupted_run_resumes_without_redoing_a_trial(tmp_path, monkeypatch) -> None:
    trials = _published("zebrapose", 1, "underactuated", 6, 0.5)
    tasks = [(t, "as_configured/reference") for t in trials]
    checkpoint = tmp_path / "report.json.trials.jsonl"
    done = [_fake_run_one(task) for task in tasks[:3]]
    done[1]["sim"] = 0  # marks the row as the one from the first run
    # the first run was killed while writing its fourth row
    checkpoint.write_text("".join(json.dumps(r) + "\n" for r in done) + '{"key": "zebr')
    ran = []
    monkeypatch.setattr(calibration, "_run_one", lambda task: ran.append(task) or _fake_run_one(task))
    rows = run_trials(tasks, tmp_path, 1, checkpoint)
    assert [t.index for t, _ in ran] == [3, 4, 5]
    assert [r["index"] for r in rows] == list(range(6)) and rows[1]["sim"] == 0
    again = run_trials(tasks, tmp_path, 1, checkpoint)
    assert len(ran) == 3 and again == rows


def test_a_checkpoint_is_reused_only_with_the_same_overrides(tmp_path, monkeypatch) -> None:
    tasks = [(t, "as_configured/reference") for t in _published("zebrapose", 1, "underactuated", 2, 0.5)]
    checkpoint = tmp_path / "report.json.trials.jsonl"
    monkeypatch.setattr(calibration, "_run_one", _fake_run_one)
    soft = {"gripper": {"actuator": {"kp": 150.0}}}
    rows = run_trials(tasks, tmp_path, 1, checkpoint, soft)
    assert run_trials(tasks, tmp_path, 1, checkpoint, soft) == rows
    # outcomes of one configuration are never mixed into a report of another
    with pytest.raises(InputError, match="other --config overrides.*another --out"):
        run_trials(tasks, tmp_path, 1, checkpoint, {})
    Path(f"{checkpoint}.config.json").unlink()  # a checkpoint from before the overrides were kept
    with pytest.raises(InputError, match="without --config"):
        run_trials(tasks, tmp_path, 1, checkpoint, soft)
    assert run_trials(tasks, tmp_path, 1, checkpoint) == rows


def test_a_placement_moves_the_hand_in_its_own_frame_and_leaves_infeasible_cells() -> None:
    from mujoco_grasp_sim.plan import ReferenceGrasp, hand_frame
    from grasp_eval_core.se3 import make_T

    side = ReferenceGrasp(5, "parallel", make_T(hand_frame([-1, 0, 0], [0, 1, 0]), [0.1, 0, 0]),
                          0.06, None, 0.1)
    none = ReferenceGrasp(10, "parallel", np.eye(4), 0.0, None, 0.0, infeasible="too wide")
    moved = calibration._moved_grasps({(5, "parallel"): side, (10, "parallel"): none},
                                      calibration.PLACEMENTS["deeper_5mm"])
    # deeper along the approach (model -x here), rotation unchanged
    np.testing.assert_allclose(moved[(5, "parallel")].T_obj_hand[:3, 3], [0.095, 0, 0], atol=1e-12)
    np.testing.assert_array_equal(moved[(5, "parallel")].T_obj_hand[:3, :3], side.T_obj_hand[:3, :3])
    assert moved[(10, "parallel")] is none
    sideways = calibration._moved_grasps({(5, "parallel"): side}, calibration.PLACEMENTS["closing_+5mm"])
    np.testing.assert_allclose(sideways[(5, "parallel")].T_obj_hand[:3, 3], [0.1, 0.005, 0], atol=1e-12)


def test_candidates_start_from_the_grasp_as_designed() -> None:
    """A shipped grasp carrying an adopted placement (calibrated_offset_mm) is first moved back
    to its design: "reference" is the design, and the other placements are relative to it,
    so no fold is scored on a placement its held-out part helped choose."""
    from mujoco_grasp_sim.plan import load_reference_grasps

    offsets = {"parallel": 0.1034}
    shipped = load_reference_grasps("ycbv", offsets)[(12, "parallel")]  # bleach, 15 mm shallower
    assert shipped.calibrated_offset == pytest.approx((0.0, 0.0, -0.015))
    designed = calibration._moved_grasps({(12, "parallel"): shipped},
                                         calibration.PLACEMENTS["reference"])[(12, "parallel")]
    # the approach is model -x: 15 mm deeper is 15 mm towards -x
    np.testing.assert_allclose(designed.T_obj_hand[:3, 3] - shipped.T_obj_hand[:3, 3],
                               [-0.015, 0, 0], atol=1e-12)
    assert designed.calibrated_offset == (0.0, 0.0, 0.0)
    again = calibration._moved_grasps({(12, "parallel"): shipped},
                                      calibration.PLACEMENTS["shallower_15mm"])[(12, "parallel")]
    np.testing.assert_allclose(again.T_obj_hand, shipped.T_obj_hand, atol=1e-12)


def test_a_config_file_is_typed_settings_and_a_bad_key_is_named() -> None:
    settings, hand_made = calibration.config_settings(
        {"sim": {"trial": {"hold_s": 5.0}}, "hand_made_grasps": False}, "synth.yaml")
    assert settings.sim == {"trial": {"hold_s": 5.0}} and settings.gripper is None
    assert hand_made is False
    assert calibration.config_settings({}, "empty.yaml")[1] is True
    with pytest.raises(InputError, match=r"^synth.yaml: unknown key hand_made \(expected sim, "
                                         r"gripper, objects, hand_made_grasps\)$"):
        calibration.config_settings({"hand_made": False}, "synth.yaml")
    with pytest.raises(InputError, match="hand_made_grasps: expected true or false, got 'no'"):
        calibration.config_settings({"hand_made_grasps": "no"}, "synth.yaml")


def test_a_missing_config_file_is_one_line_naming_it(tmp_path, capsys) -> None:
    missing = tmp_path / "candidate.yaml"
    assert calibration.main(["--published", str(tmp_path), "--out", str(tmp_path / "r.json"),
                             "--config", str(missing)]) == 2
    err = capsys.readouterr().err
    assert err.strip() == f"calibration: error: {missing}: file not found"


@pytest.mark.parametrize("content, problem", [
    (None, "not a report: [Errno 2]"),  # not there (a run still going, a typo)
    ("{\"trials\": 3", "not a report: Expecting"),  # cut short
    ("{\"folds\": 1}", "not a report of this command: no "),  # another command's JSON
])
def test_markdown_of_a_file_that_is_not_a_report_is_one_line_naming_it(tmp_path, capsys, content,
                                                                       problem) -> None:
    report = tmp_path / "ycbv.json"
    if content is not None:
        report.write_text(content)
    assert calibration.main(["--markdown", str(report)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"calibration: error: {report}: {problem}") and "\n" not in err


def test_the_check_commands_name_a_markdown_file_that_is_not_their_report(tmp_path, capsys) -> None:
    from grasp_eval import large_error

    report = tmp_path / "calibration.json"
    report.write_text("[1, 2]")
    assert large_error.main(["--markdown", str(report)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"large_error: error: {report}: not a report of this command: "
                          "unexpected layout"), err


def test_a_second_target_moves_a_choice_by_its_gap_and_never_sees_the_held_out_part() -> None:
    zebra = _published("zebrapose", 5, "parallel", 20, 0.5)
    gdr = _published("gdrnpp", 5, "parallel", 20, 0.5)
    ref, deeper = "as_configured/reference", "as_configured/deeper_5mm"
    # on the tuning part the reference placement agrees on 19 of 20, the deeper one on 18
    rows = (_rows(zebra, ref, lambda t: t.success if t.index else 1 - t.success)
            + _rows(zebra, deeper, lambda t: t.success if t.index > 1 else 1 - t.success)
            + _rows(gdr, ref, lambda t: 1) + _rows(gdr, deeper, lambda t: t.success))
    assert holdout(rows, zebra + gdr, "zebrapose")["cells"][0]["chosen"] == ref
    # the large-error target's rate is off by 0.30 with the reference and by 0.05 deeper:
    # 0.95 - 0.30 < 0.90 - 0.05, so the deeper placement is chosen
    seen = []

    def gap(candidate: str, cells) -> float | None:
        seen.append((candidate, tuple(cells)))
        return {ref: 0.30, deeper: 0.05}.get(candidate)

    fold = holdout(rows, zebra + gdr, "zebrapose", gap)
    assert fold["cells"][0]["chosen"] == deeper and fold["cells"][0]["tune_agreement"] == 0.9
    assert fold["cells"][0]["sim"]["agreement"] == 1.0  # scored on GDRNPP, as before
    assert all(cells == ((5, "parallel"),) for _, cells in seen)
    # a gap the target cannot tell (None: no row of the cell) leaves the agreement alone
    assert holdout(rows, zebra + gdr, "zebrapose", lambda c, cells: None)["cells"][0]["chosen"] == ref
    # the global setting, pooled over the gripper's cells, is scored the same way
    weak = "grip_25N/reference"
    rows += _rows(zebra, weak, lambda t: t.success if t.index > 2 else 1 - t.success)
    assert calibration.chosen_settings(rows, "zebrapose") == {"parallel": "as_configured"}
    assert calibration.chosen_settings(rows, "zebrapose", lambda c, cells: 0.0 if c == weak else 0.5) \
        == {"parallel": "grip_25N"}
