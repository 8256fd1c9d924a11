"""`./grasp-eval demo` (what `make demo` runs), small: it makes the dataset once, writes the
synthetic estimators, runs the whole graph and leaves a report and a bag; a second run
re-uses the dataset."""
from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from conftest import REPO_ROOT
from grasp_eval_core.trials import read_trials

pytestmark = pytest.mark.ros


def test_demo_end_to_end_and_dataset_reused(tmp_path: Path) -> None:
    cmd = [str(REPO_ROOT / "grasp-eval"), "demo", "--out", str(tmp_path / "out"), "--scenes", "1",
           "--bags-dir", str(tmp_path / "bags"), "--gripper", "parallel", "--quiet"]
    first = subprocess.run(cmd + ["--bag", "d1"], capture_output=True, text=True, timeout=400)
    assert first.returncode == 0, first.stderr[-3000:]
    assert "making the demo dataset" in first.stderr
    assert "Success Rate (Parallel)" in first.stdout
    rows = read_trials(tmp_path / "bags" / "d1" / "trials.csv")
    assert {r.estimator for r in rows} == {"refinedpose", "densepose", "keypointpose"}
    assert all(r.gripper == "parallel" and r.success is not None for r in rows)
    # Paper-like errors: most of the translation error lies along the viewing ray.
    shares = sorted(r.te_view_mm / r.te_mm for r in rows if r.te_mm)
    assert shares[len(shares) // 2] > 0.8
    for name in ("summary.csv", "tables.md", "tables.tex", "failure_curves_by_gripper.png"):
        assert (tmp_path / "out" / "report" / name).exists()
    assert (tmp_path / "bags" / "d1" / "metadata.yaml").exists()
    # The report says which kind of reference grasp each cell used (the study's: hand-made).
    tables = (tmp_path / "out" / "report" / "tables.md").read_text()
    assert "## Reference grasps" in tables and "| ycbv | 5 | parallel | hand-made |" in tables

    second = subprocess.run(cmd + ["--bag", "d2"],
                            capture_output=True, text=True, timeout=400)
    assert second.returncode == 0, second.stderr[-3000:]
    assert "making the demo dataset" not in second.stderr
    again = {r.id: r.success for r in read_trials(tmp_path / "bags" / "d2" / "trials.csv")}
    assert again == {r.id: r.success for r in rows}  # deterministic end to end
