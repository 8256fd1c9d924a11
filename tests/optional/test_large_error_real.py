"""Optional: the large-error target end to end on the real YCB-V meshes and the authors'
published GT poses (grasp_eval/large_error.py), two rows and a few trials per cell.

Needs ../shared/data (skips otherwise); the full run is ``python -m grasp_eval.large_error``.
"""
from __future__ import annotations

import json

import pytest

from grasp_eval import large_error


@pytest.mark.shared_data
def test_large_error_target_runs_on_the_real_meshes(shared_data, real_ycbv_dir, tmp_path, monkeypatch) -> None:
    rows = [r for r in large_error.load_rows() if (r.estimator, r.obj_id) in {("dope", 5), ("ncf", 3)}]
    monkeypatch.setattr(large_error, "load_rows", lambda: rows)
    out = tmp_path / "le.json"
    argv = ["--published", str(shared_data / "joyce2025"), "--dataset", "ycbv", "--dataset-dir",
            str(real_ycbv_dir), "--out", str(out), "--per-cell", "12", "--jobs", "2"]
    assert large_error.main(argv) == 0
    cells = json.loads(out.read_text())["cells"]
    assert {(c["estimator"], c["gripper"]) for c in cells} == {
        ("dope", "parallel"), ("dope", "underactuated"), ("ncf", "parallel"), ("ncf", "underactuated")}
    assert all(c["trials"] == 12 and 0.0 <= c["simulated"] <= 1.0 for c in cells)
    for c in cells:  # the drawn errors follow the row (12 draws: loose)
        assert c["drawn_te_median_mm"] == pytest.approx(c["row_te_median_mm"], rel=0.6)
        assert c["drawn_re_median_deg"] == pytest.approx(c["row_re_median_deg"], rel=0.5)
    # a second run resumes from the trials file: nothing is simulated again; another seed
    # draws other poses, which are simulated, not taken from the file
    checkpoint = tmp_path / "le.json.trials.jsonl"
    assert large_error.main(argv) == 0
    assert len(checkpoint.read_text().splitlines()) == 48
    assert large_error.main([*argv, "--seed", "1"]) == 0
    assert len(checkpoint.read_text().splitlines()) == 96
