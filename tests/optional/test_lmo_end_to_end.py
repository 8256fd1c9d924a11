"""Optional, end to end on real LM-O data: the whole graph on the official LM-O meshes.

Needs ../shared/data (skips otherwise): the real BOP LM-O folder (``lmo/``), the real MegaPose
LM-O submission (``bop_toolkit_results/``) and the authors' published pose pairs
(``joyce2025/``). Each run takes the first pose pairs only (``--limit``), both grippers;
``./grasp-eval run`` without ``--limit`` is the same command on the whole submission.

Time: with the collision models cached a run takes about 20 s; in a clean clone the first
run also decomposes the eight LM-O meshes with CoACD up front (measured on a 2-core machine
inside a whole-suite run: 295 s for the first test, 56 s for the second, which finds them
cached), hence a timeout above the suite's default, with room for a machine twice as slow.
"""
from __future__ import annotations

import csv
import subprocess
from pathlib import Path

import numpy as np
import pytest

from conftest import REPO_ROOT
from grasp_eval_core.bop import BopDataset
from grasp_eval_core.pose_pairs import pose_pairs_from_results
from grasp_eval_core.published import read_published
from grasp_eval_core.trials import read_trials

GRASP_EVAL = str(REPO_ROOT / "grasp-eval")
PAIRS = 12
RUN_TIMEOUT_S = 1100  # a cold cache on a loaded machine (see above)


def _run(dataset: Path, results: list[Path], bags: Path) -> tuple[subprocess.CompletedProcess, Path]:
    proc = subprocess.run([GRASP_EVAL, "run", "--dataset", str(dataset), "--results",
                           *map(str, results), "--limit", str(PAIRS), "--bags-dir", str(bags),
                           "--bag", "lmo_run", "--quiet"],
                          capture_output=True, text=True, timeout=RUN_TIMEOUT_S)
    return proc, bags / "lmo_run"


def _check_run(proc: subprocess.CompletedProcess, run_dir: Path) -> list:
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    rows = read_trials(run_dir / "trials.csv")
    assert len(rows) == 2 * PAIRS
    assert {r.gripper for r in rows} == {"parallel", "underactuated"}
    assert all(r.success is not None and r.mssd_mm is not None for r in rows)
    for name in ("summary.csv", "tables.md"):
        assert (run_dir / "report" / name).is_file(), name
    assert "could not run" not in proc.stderr
    return rows


@pytest.mark.shared_data
@pytest.mark.timeout(RUN_TIMEOUT_S + 100)
def test_run_on_the_real_lmo_folder_with_the_megapose_submission(shared_data, tmp_path) -> None:
    (results,) = sorted((shared_data / "bop_toolkit_results").glob("cnos-fastsammegapose_lmo-test_*.csv"))
    proc, run_dir = _run(shared_data / "lmo", [results], tmp_path / "bags")
    rows = _check_run(proc, run_dir)
    # MegaPose is good on LM-O: some of its estimates are grasped, and not all of them
    assert 0 < sum(r.success for r in rows) < len(rows)
    # The run placed among the published estimators, per hand, on the objects it covers.
    board = list(csv.DictReader((run_dir / "report" / "leaderboard.csv").open()))
    for gripper in ("parallel", "underactuated"):
        group = [b for b in board if b["gripper"] == gripper]
        assert {(b["estimator"], b["source"]) for b in group} >= {
            ("cnos-fastsammegapose", "run"), ("zebrapose", "reference"), ("gdrnpp", "reference")}
        assert {b["dataset"] for b in group} == {"lmo"}
        covered = {r.obj_id for r in rows if r.gripper == gripper}
        assert all(int(b["n_objects"]) <= len(covered) for b in group)
        for key, rank in (("success_rate", "rank_success"), ("ar", "rank_ar")):
            ordered = [float(b[key]) for b in sorted(group, key=lambda b: int(b[rank]))]
            assert ordered == sorted(ordered, reverse=True)
        assert all(b["ar_mssd"] and b["ar_mspd"] for b in group)
    tolerance = list(csv.DictReader((run_dir / "report" / "tolerance.csv").open()))
    assert {(int(t["obj_id"]), t["gripper"]) for t in tolerance} == {(r.obj_id, r.gripper) for r in rows}
    assert "## Tolerance" in (run_dir / "report" / "tables.md").read_text()


@pytest.mark.shared_data
@pytest.mark.timeout(RUN_TIMEOUT_S + 700)
def test_import_published_lmo_as_bop_inputs_and_run_them(shared_data, tmp_path) -> None:
    out = tmp_path / "published"
    proc = subprocess.run([GRASP_EVAL, "import-published", str(shared_data / "joyce2025"),
                           "--out", str(tmp_path / "trials.csv"), "--bop", str(out),
                           "--dataset", "lmo", "--models", str(shared_data / "lmo" / "models")],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    root, results = out / "lmo", sorted(out.glob("*_lmo-test.csv"))
    assert [p.name for p in results] == ["gdrnpp_lmo-test.csv", "zebrapose_lmo-test.csv"]
    # the written inputs give back exactly the published LM-O pose pairs
    published = {(r.estimator, r.scene_id, r.im_id, r.obj_id): r
                 for r in read_published(shared_data / "joyce2025") if r.dataset == "lmo"}
    pairs, _ = pose_pairs_from_results(BopDataset(root), results, min_visib=0.0)
    got = {(p.estimator, p.scene_id, p.im_id, p.obj_id): p for p in pairs}
    assert got.keys() == published.keys()
    for k in list(got)[::50]:
        np.testing.assert_allclose(got[k].est_t, published[k].est_t, atol=1e-6)
        np.testing.assert_allclose(got[k].gt_R, published[k].gt_R, atol=1e-9)
    # and they run through the graph on the real meshes
    proc, run_dir = _run(root, results[:1], tmp_path / "bags")
    _check_run(proc, run_dir)
