"""The synthetic demo dataset: deterministic, readable, physically plausible."""
from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from grasp_eval_core.bop import BopDataset
from grasp_eval_core.demo_dataset import YCBV_FACTS, make_demo_dataset


def digest(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def demo(tmp_path_factory) -> Path:
    return make_demo_dataset(tmp_path_factory.mktemp("a"), seed=0)


def test_deterministic_for_a_seed(demo, tmp_path):
    again = make_demo_dataset(tmp_path / "b", seed=0)
    assert digest(demo) == digest(again)
    other = make_demo_dataset(tmp_path / "c", seed=1)
    d0, d1 = digest(demo), digest(other)
    assert d0["models/models_info.json"] == d1["models/models_info.json"]  # same objects
    assert d0["test/000048/scene_gt.json"] != d1["test/000048/scene_gt.json"]


def test_layout_and_readme(demo):
    assert demo.name == "ycbv"
    assert "synthetic" in (demo / "README.txt").read_text().lower()
    ds = BopDataset(demo)
    assert ds.scene_ids() == [48, 49, 50]
    seen = {g.obj_id for s in ds.scene_ids() for i in ds.image_ids(s) for g in ds.gt(s, i)}
    assert seen == set(YCBV_FACTS)


def test_proxies_match_the_real_bboxes(demo):
    ds = BopDataset(demo)
    for obj_id, facts in YCBV_FACTS.items():
        info = ds.models_info[obj_id]
        np.testing.assert_allclose(info.min_mm, facts.bbox_min, atol=1e-6)
        np.testing.assert_allclose(info.size_mm, facts.bbox_size, atol=1e-6)
        mesh = ds.model_mesh(obj_id)
        assert mesh.is_watertight and mesh.volume > 0
        # Diameters of the proxies are close to the real models' (within 25%).
        assert info.diameter_mm == pytest.approx(facts.real_diameter, rel=0.25)
        hull_ratio = mesh.convex_hull.volume / mesh.volume
        if facts.shape == "bottle":
            assert hull_ratio > 1.03  # shoulder and neck: not convex
        else:
            assert hull_ratio == pytest.approx(1.0, abs=1e-3)  # prisms (the can lid rim)


def _world_poses(ds: BopDataset, demo: Path, scene_id: int, im_id: int):
    cams = json.loads((demo / "test" / f"{scene_id:06d}" / "scene_camera.json").read_text())
    R_wc = np.array(cams[str(im_id)]["cam_R_w2c"]).reshape(3, 3)
    t_wc = np.array(cams[str(im_id)]["cam_t_w2c"])
    out = []
    for g in ds.gt(scene_id, im_id):
        R = R_wc.T @ g.R
        t = R_wc.T @ (g.t_mm - t_wc)
        out.append((g.obj_id, R, t))
    return R_wc, t_wc, out


def test_tabletop_poses_and_cameras(demo):
    ds = BopDataset(demo)
    for s in ds.scene_ids():
        for im_id in ds.image_ids(s):
            R_wc, t_wc, poses = _world_poses(ds, demo, s, im_id)
            cam_pos = -R_wc.T @ t_wc
            axis = R_wc[2]  # optical axis in the world
            down_deg = np.degrees(np.arcsin(-axis[2]))
            assert 30 - 1e-6 <= down_deg <= 60 + 1e-6
            centre = np.mean([t for _, _, t in poses], axis=0)
            assert 550 < np.linalg.norm(cam_pos - centre) < 1050
            meshes = []
            for obj_id, R, t in poses:
                v = ds.model_points(obj_id) @ R.T + t
                assert v[:, 2].min() == pytest.approx(0.0, abs=1e-6)  # rests on the table
                m = ds.model_mesh(obj_id).copy()
                m.apply_transform(np.block([[R, t[:, None]], [np.zeros((1, 3)), 1.0]]))
                meshes.append(m)
            for i, a in enumerate(meshes):  # no interpenetration
                for b in meshes[i + 1:]:
                    assert not b.contains(a.sample(300, seed=1)).any()
            for g in ds.gt(s, im_id):
                assert 0.0 <= g.visib_fract <= 1.0


def test_targets_cover_visible_instances(demo):
    ds = BopDataset(demo)
    targets = ds.targets()
    expected = {(s, i, g.obj_id) for s in ds.scene_ids() for i in ds.image_ids(s)
                for g in ds.gt(s, i) if g.visib_fract >= 0.1}
    assert {(s, i, o) for s, i, o, _ in targets} == expected
    assert all(n == 1 for *_, n in targets)


def test_cli(tmp_path):
    repo = Path(__file__).resolve().parents[2]
    res = subprocess.run([sys.executable, "-m", "grasp_eval.cli", "make-demo-dataset",
                          "--out", str(tmp_path), "--seed", "2", "--scenes", "1"],
                         cwd=repo, capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert BopDataset(tmp_path / "ycbv").scene_ids() == [48]
