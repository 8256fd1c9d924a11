"""Optional: the calibration against both targets end to end on the real YCB-V meshes
(grasp_eval/joint_calibration.py), one object and a few trials per cell.

Needs ../shared/data (skips otherwise); the full run is ``python -m grasp_eval.joint_calibration``.
"""
from __future__ import annotations

import json

import pytest

from grasp_eval import joint_calibration


@pytest.mark.shared_data
def test_joint_calibration_runs_on_the_real_meshes_and_resumes(shared_data, real_ycbv_dir, tmp_path) -> None:
    out = tmp_path / "joint.json"
    argv = ["--published", str(shared_data / "joyce2025"), "--dataset", "ycbv", "--dataset-dir",
            str(real_ycbv_dir), "--out", str(out), "--objects", "5", "--per-cell", "2",
            "--target-per-cell", "3", "--jobs", "2"]
    assert joint_calibration.main(argv) == 0
    report = json.loads(out.read_text())
    assert set(report["variants"]) == {"joint", "accurate_only"}
    for variant in report["variants"].values():
        assert [v["fold"]["tune_on"] for v in variant] == ["gdrnpp", "zebrapose"]
        for v in variant:
            # DOPE and NCF rows of the mustard bottle (targets), EPOS (check), both grippers
            assert {(c["estimator"], c["gripper"]) for c in v["targets"]} == {
                (e, g) for e in ("dope", "ncf") for g in ("parallel", "underactuated")}
            assert {c["estimator"] for c in v["checks"]} == {"epos"}
            # the target rows again, on errors drawn afresh, under the same choices
            assert [(c["estimator"], c["gripper"], c["candidate"]) for c in v["targets_fresh"]] == \
                [(c["estimator"], c["gripper"], c["candidate"]) for c in v["targets"]]
            assert all(c["chosen"] is not None and 0.0 <= c["chosen"] <= 1.0
                       for c in v["targets"] + v["targets_fresh"] + v["checks"])
            assert v["fold"]["n_trials"] == 4  # 2 held-out pairs x 2 grippers
    trials = (tmp_path / "joint.json.trials.jsonl").read_text().splitlines()
    assert joint_calibration.main(argv) == 0  # resumed: nothing simulated again
    assert len((tmp_path / "joint.json.trials.jsonl").read_text().splitlines()) == len(trials)
    assert len({json.loads(t)["key"] for t in trials}) == len(trials)
