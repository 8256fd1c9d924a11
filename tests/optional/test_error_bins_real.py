"""Optional: success against error end to end on the real YCB-V meshes and the authors'
published pairs (grasp_eval/error_bins.py), one object with the Franka Hand.

Needs ../shared/data (skips otherwise); the full run is ``python -m grasp_eval.error_bins``.
"""
from __future__ import annotations

import json
import math

import pytest

from grasp_eval import error_bins


@pytest.mark.shared_data
def test_error_bins_and_axis_tolerances_on_the_real_meshes(shared_data, real_ycbv_dir, tmp_path, capsys) -> None:
    out = tmp_path / "bins.json"
    argv = ["--published", str(shared_data / "joyce2025"), "--dataset", "ycbv", "--dataset-dir",
            str(real_ycbv_dir), "--out", str(out), "--gripper", "parallel", "--objects", "8", "--jobs", "2"]
    assert error_bins.main(argv) == 0
    (cell,) = json.loads(out.read_text())["cells"]
    assert cell["obj_id"] == 8 and cell["pairs"] >= 100  # every published pair of the gelatin box
    for kind in ("rotation", "translation"):
        assert sum(b["pairs"] for b in cell[kind]) == cell["pairs"]
    assert sum(b["pairs"] for b in cell["translation_given_small_rotation"]) < cell["pairs"]
    for side in ("published", "simulated"):
        tol = cell["axes"][side]["translation_mm"] + cell["axes"][side]["rotation_deg"]
        assert len(tol) == 6 and all(t == math.inf or t >= 0.0 for t in tol)
    assert "| object | gripper | along x (mm) |" in capsys.readouterr().out
    # a candidate configuration goes to its own --out: the trials of this one are not reused
    cfg = tmp_path / "mu.yaml"
    cfg.write_text("objects: {8: {friction: [1.0, 0.005, 0.0001]}}\n")
    assert error_bins.main([*argv, "--config", str(cfg)]) == 2
    assert "were simulated without --config; give another --out" in capsys.readouterr().err
