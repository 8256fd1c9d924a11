"""Published pose pairs written as BOP inputs read back, through the bridge's own reader and
matcher, as exactly the same pose pairs."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from grasp_eval_core.bop import BopDataset
from grasp_eval_core.errors import InputError
from grasp_eval_core.pose_pairs import pose_pairs_from_results
from grasp_eval_core.published_bop import write_bop_inputs
from grasp_eval_core.trials import TrialRow


def _rows(rng: np.random.Generator) -> list[TrialRow]:
    rows = []
    for scene in (49, 50):
        for im in (1, 7):
            for obj in (2, 5, 12):
                R_gt = Rotation.random(random_state=rng.integers(1 << 30)).as_matrix()
                t_gt = rng.uniform([-100, -100, 600], [100, 100, 1000])
                for est in ("gdrnpp", "zebrapose"):
                    if est == "zebrapose" and (scene, im, obj) == (50, 7, 12):
                        continue  # one estimator missed an instance the other found
                    R_est = Rotation.from_rotvec(rng.normal(0, 0.05, 3)).as_matrix() @ R_gt
                    t_est = t_gt + rng.normal(0, 5, 3)
                    score = float(rng.uniform())
                    for g in ("parallel", "underactuated"):
                        rows.append(TrialRow(est, "ycbv", scene, im, obj, 0, g, score, 0.8,
                                             R_gt, t_gt, R_est, t_est, success=bool(rng.integers(2))))
    return rows


def test_written_inputs_give_back_the_published_pose_pairs(tmp_path) -> None:
    rows = _rows(np.random.default_rng(0))
    root, results = write_bop_inputs(rows, tmp_path)
    assert [p.name for p in results] == ["gdrnpp_ycbv-test.csv", "zebrapose_ycbv-test.csv"]
    pairs, sources = pose_pairs_from_results(BopDataset(root), results, min_visib=0.5)
    want = {(r.estimator, r.scene_id, r.im_id, r.obj_id): r for r in rows}
    got = {(p.estimator, p.scene_id, p.im_id, p.obj_id): p for p in pairs}
    assert got.keys() == want.keys() and len(pairs) == len(got) == 23
    for k, p in got.items():
        w = want[k]
        np.testing.assert_allclose(p.gt_R, w.gt_R, atol=1e-12)
        np.testing.assert_allclose(p.gt_t, w.gt_t, atol=1e-9)
        np.testing.assert_allclose(p.est_R, w.est_R, atol=1e-9)
        np.testing.assert_allclose(p.est_t, w.est_t, atol=1e-9)
        assert p.score == pytest.approx(w.score) and p.visib_fract == pytest.approx(0.8)


def test_objects_without_a_proxy_model_are_refused(tmp_path) -> None:
    rows = _rows(np.random.default_rng(1))
    bad = [TrialRow(**{**r.__dict__, "obj_id": 1}) for r in rows[:2]]
    with pytest.raises(InputError, match=r"objects \[1\] have no proxy model"):
        write_bop_inputs(rows + bad, tmp_path)
    with pytest.raises(InputError, match="no published pose pairs of dataset 'lmo'"):
        write_bop_inputs(rows, tmp_path, dataset="lmo")


def test_lmo_pose_pairs_with_a_models_folder(tmp_path) -> None:
    from grasp_eval_core.demo_dataset import write_proxy_models
    from grasp_eval_core.published_bop import LMO_K

    models = tmp_path / "some_models"
    write_proxy_models(models)  # any BOP models folder holding the objects will do
    rows = [TrialRow(**{**r.__dict__, "dataset": "lmo"}) for r in _rows(np.random.default_rng(2))]
    with pytest.raises(InputError, match="have no proxy model.*--models"):
        write_bop_inputs(rows, tmp_path / "out", dataset="lmo")
    root, results = write_bop_inputs(rows, tmp_path / "out", dataset="lmo", models=models)
    assert root.name == "lmo" and [p.name for p in results] == ["gdrnpp_lmo-test.csv",
                                                                "zebrapose_lmo-test.csv"]
    assert sorted(p.name for p in (root / "models").iterdir()) == [
        "models_info.json", "obj_000002.ply", "obj_000005.ply", "obj_000012.ply"]
    ds = BopDataset(root)
    pairs, _ = pose_pairs_from_results(ds, results, min_visib=0.5)
    assert len(pairs) == 23
    np.testing.assert_allclose(ds.camera(49, 1).K, LMO_K)
    (models / "obj_000012.ply").unlink()
    with pytest.raises(InputError, match=r"some_models: objects \[12\] .* no mesh"):
        write_bop_inputs(rows, tmp_path / "out2", dataset="lmo", models=models)


def test_import_published_lmo_needs_a_models_folder(tmp_path) -> None:
    import argparse

    from pose_estimate_bridge.commands import import_published

    parser = argparse.ArgumentParser()
    import_published.add_arguments(parser)
    args = parser.parse_args([str(tmp_path), "--out", str(tmp_path / "t.csv"), "--bop",
                              str(tmp_path / "bop"), "--dataset", "lmo"])
    with pytest.raises(InputError, match=r"--dataset lmo: give --models \(its BOP models folder\); "
                                         "only YCB-V has proxy solids"):
        import_published.run(args)
    args = parser.parse_args([str(tmp_path), "--out", str(tmp_path / "t.csv"), "--models", str(tmp_path)])
    with pytest.raises(InputError, match="--models is used with --bop"):
        import_published.run(args)
