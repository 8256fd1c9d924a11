"""`metrics` on a real BOP submission, recomputed independently (needs ../shared/data).

The real LM-O folder (official meshes, the test scene's GT, whose rotations are orthonormal
only to 9.6e-3) with the real MegaPose submission: every output row is recomputed from the
raw files (CSV and JSON read here, the PLY vertices as stored) by plain camera-frame loops
of the BOP toolkit's definitions, and must agree to 1e-9 relative.
"""
from __future__ import annotations

import csv
import json
from argparse import ArgumentParser
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.shared_data

MEGAPOSE_LMO = "cnos-fastsammegapose_lmo-test_16ab01bd-f020-4194-9750-d42fc7f875d2.csv"


def _run_metrics(dataset: Path, results: Path, out: Path) -> list[dict[str, str]]:
    from metrics_node.commands import metrics

    parser = ArgumentParser()
    metrics.add_arguments(parser)
    args = parser.parse_args(["--dataset", str(dataset), "--results", str(results),
                              "--out", str(out)])
    assert metrics.run(args) == 0
    with out.open() as f:
        return list(csv.DictReader(f))


def test_megapose_lmo_submission_equals_the_bop_definitions(shared_data: Path, tmp_path: Path):
    import trimesh

    from metrics_node import reference
    from metrics_node.symmetry import symmetry_transformations
    from grasp_eval_core.bop import BopDataset

    lmo = shared_data / "lmo"
    results = shared_data / "bop_toolkit_results" / MEGAPOSE_LMO
    rows = _run_metrics(lmo, results, tmp_path / "metrics.csv")
    assert len(rows) == 1205  # matched GT instances of the 1645 estimates

    scene = lmo / "test" / "000002"
    gt = json.loads((scene / "scene_gt.json").read_text())
    cam = json.loads((scene / "scene_camera.json").read_text())
    estimates = {}
    with results.open() as f:
        for r in csv.DictReader(f):
            estimates.setdefault((int(r["im_id"]), int(r["obj_id"]), float(r["score"])), []).append(r)
    models = {}
    infos = BopDataset(lmo).models_info
    worst = {}
    # GT rotations as stored are not rotations: the case the metrics must take as given.
    dev = max(np.abs(np.reshape(g["cam_R_m2c"], (3, 3)) @ np.reshape(g["cam_R_m2c"], (3, 3)).T
                     - np.eye(3)).max() for im in gt.values() for g in im)
    assert dev > 5e-3
    for row in rows:
        im, obj, gt_id = int(row["im_id"]), int(row["obj_id"]), int(row["gt_id"])
        (est,) = estimates[(im, obj, float(row["score"]))]
        R_e = np.array(est["R"].split(), float).reshape(3, 3)
        t_e = np.array(est["t"].split(), float)
        g = gt[str(im)][gt_id]
        assert g["obj_id"] == obj
        R_g, t_g = np.reshape(g["cam_R_m2c"], (3, 3)), np.asarray(g["cam_t_m2c"], float)
        K = np.reshape(cam[str(im)]["cam_K"], (3, 3))
        if obj not in models:
            mesh = trimesh.load(lmo / "models" / f"obj_{obj:06d}.ply", process=False)
            models[obj] = np.asarray(mesh.vertices, float)
        pts, info = models[obj], infos[obj]
        syms = symmetry_transformations(info)
        symmetric = obj in (10, 11)  # LM-O's egg box and glue
        want = {
            "te_mm": float(np.linalg.norm(t_e - t_g)),
            "add_s_mm": (reference.adi if symmetric else reference.add)(R_e, t_e, R_g, t_g, pts),
            "mssd_mm": reference.mssd(R_e, t_e, R_g, t_g, pts, syms),
            "mspd_px": reference.mspd(R_e, t_e, R_g, t_g, pts, syms, K),
        }
        if not symmetric:
            cos = (np.trace(R_e @ R_g.T) - 1.0) / 2.0
            want["re_deg"] = float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
        for key, value in want.items():
            got = float(row[key])
            rel = abs(got - value) / max(abs(value), 1e-300)
            worst[key] = max(worst.get(key, 0.0), rel if value > 1e-9 else abs(got - value))
            assert got == pytest.approx(value, rel=1e-9, abs=1e-12), (im, obj, key)
    # The two rows the issue quotes, where the model-frame shortcut was 7.5% and 5.3% off.
    by_key = {(int(r["im_id"]), int(r["obj_id"])): r for r in rows}
    assert float(by_key[(837, 5)]["mssd_mm"]) == pytest.approx(3.427, abs=5e-4)
    assert float(by_key[(856, 8)]["mssd_mm"]) == pytest.approx(6.866, abs=5e-4)
    print("worst relative difference per metric:", worst)
