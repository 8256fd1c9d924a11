"""Metrics on poses as given: a BOP dataset whose GT rotations are not exactly orthonormal.

Real annotations (LM-O) store rotations orthonormal only to ~1e-2. Through the `metrics`
command and through the graph's message round trip, every metric must still be the BOP
toolkit's definition on R and t exactly as written (metrics_node.reference, 1e-9).
"""
from __future__ import annotations

import csv
from argparse import ArgumentParser
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import ConvexHull
from scipy.spatial.transform import Rotation

from metrics_node import reference
from metrics_node.symmetry import symmetry_transformations
from grasp_eval_core.bop import BopDataset
from grasp_eval_core.demo_dataset import _write_ply, write_bop_json, write_bop_scene

K = np.array([[572.4, 0.0, 325.3], [0.0, 573.6, 242.0], [0.0, 0.0, 1.0]])
FLIP_Z = [-1.0, 0, 0, 0, 0, -1.0, 0, 0, 0, 0, 1.0, 0, 0, 0, 0, 1.0]  # 180 deg about z


def _dataset(root: Path, rng: np.random.Generator) -> tuple[Path, dict]:
    """Two objects (1: a blob, 2: a flip-symmetric one), one scene of 6 images, skewed GT."""
    models = root / "lmo" / "models"
    models.mkdir(parents=True)
    blob = rng.normal(size=(600, 3)) * [30.0, 20.0, 12.0]
    half = rng.normal(size=(300, 3)) * [25.0, 15.0, 30.0]
    sym = np.concatenate([half, half * [-1.0, -1.0, 1.0]])
    info = {}
    for obj, v in ((1, blob), (2, sym)):
        _write_ply(models / f"obj_{obj:06d}.ply", v, ConvexHull(v).simplices)
        lo, hi = v.min(0), v.max(0)
        info[str(obj)] = {"diameter": float(np.linalg.norm(hi - lo)),
                          **{f"min_{a}": float(lo[i]) for i, a in enumerate("xyz")},
                          **{f"size_{a}": float(hi[i] - lo[i]) for i, a in enumerate("xyz")}}
    info["2"]["symmetries_discrete"] = [FLIP_Z]
    write_bop_json(models / "models_info.json", info)
    gt, gt_info, cam, poses = {}, {}, {}, {}
    for im in range(6):
        entries = []
        for obj in (1, 2):
            R = Rotation.random(random_state=rng).as_matrix() @ (
                np.eye(3) + rng.uniform(-4e-3, 4e-3, size=(3, 3)))  # as an annotation stores it
            t = np.array([rng.uniform(-80, 80), rng.uniform(-60, 60), rng.uniform(600, 1000)])
            entries.append({"cam_R_m2c": R.ravel().tolist(), "cam_t_m2c": t.tolist(), "obj_id": obj})
            poses[(im, obj)] = (R, t)
        gt[str(im)] = entries
        gt_info[str(im)] = [{"visib_fract": 1.0}] * 2
        cam[str(im)] = {"cam_K": K.ravel().tolist(), "depth_scale": 1.0}
    write_bop_scene(root / "lmo", 2, gt, gt_info, cam)
    return root / "lmo", poses


def _estimate(R_gt: np.ndarray, t_gt: np.ndarray, rng: np.random.Generator):
    U, _, Vt = np.linalg.svd(R_gt)  # an estimator outputs rotations: near the GT's
    R = Rotation.from_rotvec(rng.normal(size=3) * 0.05).as_matrix() @ (U @ Vt)
    return R, t_gt + rng.normal(size=3) * 5.0


def _expected(R_e, t_e, R_g, t_g, pts, info) -> dict[str, float]:
    syms = symmetry_transformations(info)
    symmetric = len(info.symmetries_discrete) > 0
    return {"te_mm": float(np.linalg.norm(t_e - t_g)),
            "add_s_mm": (reference.adi if symmetric else reference.add)(R_e, t_e, R_g, t_g, pts),
            "mssd_mm": reference.mssd(R_e, t_e, R_g, t_g, pts, syms),
            "mspd_px": reference.mspd(R_e, t_e, R_g, t_g, pts, syms, K)}


def test_metrics_command_uses_the_gt_as_written(tmp_path: Path) -> None:
    from metrics_node.commands import metrics

    rng = np.random.default_rng(4)
    dataset, poses = _dataset(tmp_path, rng)
    results = tmp_path / "est_lmo-test.csv"
    estimates = {}
    with results.open("w") as f:
        f.write("scene_id,im_id,obj_id,score,R,t,time\n")
        for (im, obj), (R_g, t_g) in poses.items():
            R, t = estimates[(im, obj)] = _estimate(R_g, t_g, rng)
            f.write(f"2,{im},{obj},0.9,{' '.join(repr(float(v)) for v in R.ravel())},"
                    f"{' '.join(repr(float(v)) for v in t)},0.1\n")
    parser = ArgumentParser()
    metrics.add_arguments(parser)
    out = tmp_path / "metrics.csv"
    assert metrics.run(parser.parse_args(["--dataset", str(dataset), "--results", str(results),
                                          "--out", str(out)])) == 0
    ds = BopDataset(dataset)
    rows = list(csv.DictReader(out.open()))
    assert len(rows) == len(poses)
    for row in rows:
        im, obj = int(row["im_id"]), int(row["obj_id"])
        R_g, t_g = poses[(im, obj)]
        assert np.abs(R_g @ R_g.T - np.eye(3)).max() > 1e-3  # the case under test
        want = _expected(*estimates[(im, obj)], R_g, t_g, ds.model_points(obj), ds.models_info[obj])
        for key, value in want.items():
            assert float(row[key]) == pytest.approx(value, rel=1e-9), (im, obj, key)


def test_the_message_round_trip_keeps_the_gt_as_written(tmp_path: Path) -> None:
    from metrics_node.pose_error import MetricsEngine
    from grasp_eval_ros.messages import pose_estimate_msg, pose_pair_from_msg
    from grasp_eval_core.trials import PosePair

    rng = np.random.default_rng(5)
    dataset, poses = _dataset(tmp_path, rng)
    ds = BopDataset(dataset)
    engine = MetricsEngine(ds)
    for (im, obj), (R_g, t_g) in poses.items():
        R_e, t_e = _estimate(R_g, t_g, rng)
        row = PosePair(estimator="est", dataset="lmo", scene_id=2, im_id=im, obj_id=obj, gt_id=obj - 1,
                       score=0.9, visib_fract=1.0, gt_R=R_g, gt_t=t_g, est_R=R_e, est_t=t_e)
        msg = pose_estimate_msg(row, K, run_id="r", seq=im, grippers=["parallel"])
        back = pose_pair_from_msg(msg)
        assert np.array_equal(back.gt_R, R_g) and np.array_equal(back.gt_t, t_g)
        assert np.array_equal(back.est_R, R_e) and np.array_equal(back.est_t, t_e)
        errors = engine.errors(back, K)
        want = _expected(R_e, t_e, R_g, t_g, ds.model_points(obj), ds.models_info[obj])
        for key, value in want.items():
            assert errors[key] == pytest.approx(value, rel=1e-9), (im, obj, key)
        # A message recorded before the as-given fields existed still reads (its Pose fields).
        for field in ("estimate_r_as_given", "estimate_t_as_given_mm", "ground_truth_r_as_given",
                      "ground_truth_t_as_given_mm"):
            setattr(msg, field, [0.0] * len(getattr(msg, field)))
        old = pose_pair_from_msg(msg)
        assert np.abs(old.gt_t - t_g).max() < 1e-9
        assert np.abs(old.gt_R @ old.gt_R.T - np.eye(3)).max() < 1e-9  # the Pose's rotation


def test_the_simulator_plans_with_the_nearest_rotation() -> None:
    from mujoco_grasp_sim.plan import delta_object
    from grasp_eval_core.se3 import make_T, orthonormalize, rigid

    rng = np.random.default_rng(6)
    R_g = Rotation.random(random_state=rng).as_matrix() @ (np.eye(3) + rng.uniform(-8e-3, 8e-3, (3, 3)))
    T_gt = make_T(R_g, [0.1, -0.05, 0.8])
    d = delta_object(T_gt, T_gt)  # a perfect estimate of a skewed annotation: no deviation
    assert np.abs(d - np.eye(4)).max() < 1e-12
    T_est = make_T(Rotation.from_rotvec([0.0, 0.0, 0.1]).as_matrix() @ R_g, [0.1, -0.05, 0.8])
    d = delta_object(T_gt, T_est)
    assert np.abs(d[:3, :3] @ d[:3, :3].T - np.eye(3)).max() < 1e-12  # a rigid motion
    # Exact rotations pass unchanged, bit for bit; a skewed one becomes its nearest rotation.
    T = make_T(orthonormalize(R_g), [0.0, 0.0, 1.0])
    assert rigid(T) is T
    assert np.array_equal(rigid(T_gt)[:3, :3], orthonormalize(R_g))
