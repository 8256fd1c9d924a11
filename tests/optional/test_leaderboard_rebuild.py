"""Optional, on the real meshes: rebuilding the shipped leaderboard reference gives the same
numbers. One object per dataset (YCB-V 2, the cracker box; LM-O 1, the ape), every shipped
estimator of it (ZebraPose, GDRNPP and the MegaPose LM-O submission), both hands, through
the real command (``grasp-eval leaderboard --build``), compared cell by cell with
``metrics_node/data/leaderboard_reference.json``.

Needs ../shared/data (skips otherwise). About 2 000 trials: 3-4 minutes on 2 cores.
"""
from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from conftest import REPO_ROOT
from metrics_node import leaderboard as lb

OBJECTS = (1, 2)


@pytest.mark.shared_data
@pytest.mark.timeout(1800)
def test_rebuilding_the_reference_gives_the_shipped_numbers(shared_data: Path, tmp_path: Path) -> None:
    ycbv = tmp_path / "ycbv"  # the YCB-V meshes as a BOP dataset folder named like the dataset
    ycbv.mkdir()
    (ycbv / "models").symlink_to(shared_data / "ycbv_models", target_is_directory=True)
    (results,) = sorted((shared_data / "bop_toolkit_results").glob("cnos-fastsammegapose_lmo-test_*.csv"))
    out = tmp_path / "reference.json"
    proc = subprocess.run([str(REPO_ROOT / "grasp-eval"), "leaderboard", "--build",
                           "--published", str(shared_data / "joyce2025"), "--dataset", str(ycbv),
                           "--dataset", str(shared_data / "lmo"), "--results", f"megapose={results}",
                           "--objects", ",".join(map(str, OBJECTS)), "--work", str(tmp_path / "work"),
                           "--out", str(out), "--jobs", "2"],
                          capture_output=True, text=True, timeout=1700)
    assert proc.returncode == 0, proc.stderr[-3000:]
    rebuilt = {c.key: c for c in lb.read_reference(out).cells}
    shipped = {c.key: c for c in lb.read_reference().cells
               if (c.dataset, c.obj_id) in {("ycbv", 2), ("lmo", 1)}}
    assert set(rebuilt) == set(shipped)
    assert {k[2] for k in rebuilt if k[0] == "lmo"} == {"zebrapose", "gdrnpp", "megapose"}
    for key, cell in shipped.items():
        got = rebuilt[key]
        assert (got.n, got.n_success, got.n_recall) == (cell.n, cell.n_success, cell.n_recall), key
        assert got.sum_recall_mssd == pytest.approx(cell.sum_recall_mssd, abs=1e-6), key
        assert got.sum_recall_mspd == pytest.approx(cell.sum_recall_mspd, abs=1e-6), key
