"""BopDataset: reading a BOP dataset (the synthetic demo one and hand-broken copies)."""
from __future__ import annotations

import json
import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest

from grasp_eval_core.bop import BopDataset, ModelWarning, load_model_mesh
from grasp_eval_core.demo_dataset import YCBV_FACTS, make_demo_dataset
from grasp_eval_core.errors import InputError


@pytest.fixture(scope="module")
def demo_root(tmp_path_factory) -> Path:
    return make_demo_dataset(tmp_path_factory.mktemp("demo"), seed=3, n_scenes=2,
                             images_per_scene=2)


@pytest.fixture()
def demo_copy(demo_root, tmp_path) -> Path:
    dst = tmp_path / "ycbv"
    shutil.copytree(demo_root, dst)
    return dst


def test_demo_round_trip(demo_root):
    ds = BopDataset(demo_root)
    assert ds.name == "ycbv" and ds.split == "test"
    assert ds.obj_ids() == sorted(YCBV_FACTS)
    assert ds.scene_ids() == [48, 49]
    raw = json.loads((demo_root / "test" / "000048" / "scene_gt.json").read_text())
    info = json.loads((demo_root / "test" / "000048" / "scene_gt_info.json").read_text())
    for im_id in ds.image_ids(48):
        insts = ds.gt(48, im_id)
        assert len(insts) == len(raw[str(im_id)])
        for gt, r, inf in zip(insts, raw[str(im_id)], info[str(im_id)]):
            assert gt.obj_id == r["obj_id"] and gt.scene_id == 48 and gt.im_id == im_id
            np.testing.assert_allclose(gt.R.ravel(), r["cam_R_m2c"], atol=1e-12)
            np.testing.assert_allclose(gt.t_mm, r["cam_t_m2c"])
            assert gt.visib_fract == inf["visib_fract"]
        assert [g.gt_id for g in insts] == list(range(len(insts)))
        cam = ds.camera(48, im_id)
        assert cam.K[0, 0] == pytest.approx(1066.778) and cam.depth_scale == 0.1
        assert ds.image_path(48, im_id) is None  # no rgb/ in the demo
    targets = ds.targets()
    assert targets and all(len(t) == 4 for t in targets)
    assert {t[0] for t in targets} <= {48, 49}


def test_models_info_and_mesh(demo_root):
    ds = BopDataset(demo_root)
    for obj_id in ds.obj_ids():
        info = ds.models_info[obj_id]
        assert not info.is_symmetric
        mesh = ds.model_mesh(obj_id)
        assert mesh.is_watertight
        np.testing.assert_allclose(mesh.bounds[0], info.min_mm, atol=1e-6)
        np.testing.assert_allclose(mesh.extents, info.size_mm, atol=1e-6)
        pts = ds.model_points(obj_id)
        assert pts.shape[1] == 3 and len(pts) >= 8
        d = np.linalg.norm(pts[:, None] - pts[None], axis=-1).max()
        assert d == pytest.approx(info.diameter_mm, rel=1e-9)
    assert ds.model_mesh(2) is ds.model_mesh(2)  # cached


def test_symmetries_parsed(demo_copy):
    p = demo_copy / "models" / "models_info.json"
    info = json.loads(p.read_text())
    info["2"]["symmetries_discrete"] = [[-1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]]
    info["4"]["symmetries_continuous"] = [{"axis": [0, 0, 2], "offset": [0, 0, 5]}]
    p.write_text(json.dumps(info))
    ds = BopDataset(demo_copy)
    assert ds.models_info[2].is_symmetric and ds.models_info[2].symmetries_discrete.shape == (1, 4, 4)
    axis, offset = ds.models_info[4].symmetries_continuous[0]
    np.testing.assert_allclose(axis, [0, 0, 1])
    np.testing.assert_allclose(offset, [0, 0, 5])
    assert not ds.models_info[3].is_symmetric


def test_unknown_scene_and_image(demo_root):
    ds = BopDataset(demo_root)
    assert not ds.has_image(48, 999) and not ds.has_image(7, 1) and ds.has_image(48, 1)
    with pytest.raises(InputError, match="image 999"):
        ds.gt(48, 999)
    with pytest.raises(InputError, match="scene 7"):
        ds.camera(7, 1)


def test_missing_json_names_file(demo_copy):
    (demo_copy / "test" / "000049" / "scene_camera.json").unlink()
    ds = BopDataset(demo_copy)  # scenes are lazy: scene 48 still works
    assert ds.gt(48, 1)
    with pytest.raises(InputError, match=r"000049.scene_camera.json.*not found"):
        ds.gt(49, 1)


def test_malformed_json_names_file_and_line(demo_copy):
    p = demo_copy / "test" / "000048" / "scene_gt.json"
    p.write_text('{\n  "1": [{"cam_R_m2c": [1, 0, 0,\n')
    ds = BopDataset(demo_copy)
    with pytest.raises(InputError, match=r"scene_gt.json:\d+: malformed JSON") as exc:
        ds.gt(48, 1)
    assert exc.value.line is not None


def test_bad_gt_entry(demo_copy):
    p = demo_copy / "test" / "000048" / "scene_gt.json"
    data = json.loads(p.read_text())
    data["1"][0]["cam_R_m2c"] = [1, 0, 0, 0, 1, 0, 0, 0]
    p.write_text(json.dumps(data))
    with pytest.raises(InputError, match="cam_R_m2c: expected 9 numbers"):
        BopDataset(demo_copy).gt(48, 1)


def test_missing_models_info(demo_copy):
    (demo_copy / "models" / "models_info.json").unlink()
    with pytest.raises(InputError, match="models_info.json not found"):
        BopDataset(demo_copy)


def test_split_choice(demo_copy):
    shutil.move(demo_copy / "test", demo_copy / "test_primesense")
    assert BopDataset(demo_copy).split == "test_primesense"
    shutil.copytree(demo_copy / "test_primesense", demo_copy / "val")
    with pytest.raises(InputError, match="test_primesense, val"):
        BopDataset(demo_copy)
    assert BopDataset(demo_copy, split="val").split == "val"


def _ply(path: Path, verts: np.ndarray, faces: np.ndarray) -> None:
    lines = ["ply", "format ascii 1.0", f"element vertex {len(verts)}", "property float x",
             "property float y", "property float z", f"element face {len(faces)}",
             "property list uchar int vertex_indices", "end_header"]
    lines += [" ".join(map(str, v)) for v in verts]
    lines += ["3 " + " ".join(map(str, f)) for f in faces]
    path.write_text("\n".join(lines) + "\n")


def test_empty_ply_is_an_error(demo_copy):
    _ply(demo_copy / "models" / "obj_000002.ply", np.zeros((0, 3)), np.zeros((0, 3), int))
    with pytest.raises(InputError, match="empty"):
        BopDataset(demo_copy).model_mesh(2)


def test_ply_in_metres_warns(demo_copy):
    import trimesh

    box = trimesh.creation.box(extents=[0.0717, 0.164, 0.2135])  # metres
    _ply(demo_copy / "models" / "obj_000002.ply", box.vertices, box.faces)
    with pytest.warns(ModelWarning, match="looks like metres"):
        BopDataset(demo_copy).model_mesh(2)


def test_open_mesh_warns(tmp_path):
    import trimesh

    box = trimesh.creation.box(extents=[50, 60, 70])
    _ply(tmp_path / "open.ply", box.vertices, box.faces[:-2])  # one face missing
    with pytest.warns(ModelWarning, match="not watertight"):
        load_model_mesh(tmp_path / "open.ply")
    _ply(tmp_path / "closed.ply", box.vertices, box.faces)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load_model_mesh(tmp_path / "closed.ply")
