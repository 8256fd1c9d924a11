"""The authors' published pose pairs as BOP inputs, so they run through the whole graph.

`write_bop_inputs` turns the trial rows of `published.read_published` into what
`grasp-eval run` reads: a BOP dataset (object models, the published ground-truth poses as
``scene_gt.json``, their visibility as ``scene_gt_info.json``, the dataset's intrinsics)
and one BOP19 results file per estimator holding the published estimates. The models are
the YCB-V proxy solids by default, or a copy of a BOP ``models/`` folder (the real meshes;
LM-O has no proxies, so its models must be given).
Every pose pair of the published set becomes exactly one matched GT instance of the run
(one instance per object and image, as `published` checks), so the run evaluates the same
pose pairs the authors did.
"""
from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import shutil

import numpy as np

from grasp_eval_core.demo_dataset import DEPTH_SCALE, YCBV_FACTS, YCBV_K, flat, write_bop_json, write_bop_scene, write_proxy_models
from grasp_eval_core.errors import InputError
from grasp_eval_core.ids import PosePairId
from grasp_eval_core.trials import TrialRow

README = """BOP-format inputs made by grasp-eval import-published from the paper authors' published
pose pairs: ground truth and estimates are theirs; the object models are {models}.
Evaluate with:
  ./grasp-eval run --dataset {dataset} --results {results} --min-visib 0
"""

# Intrinsics of the published images (BOP camera.json of each dataset; the YCB-V one is the
# demo's). LM-O: the Kinect of LINEMOD, 640 x 480.
LMO_K = np.array([[572.4114, 0.0, 325.2611], [0.0, 573.57043, 242.04899], [0.0, 0.0, 1.0]])
CAMERA_K = {"ycbv": YCBV_K, "lmo": LMO_K}


def _copy_models(models: Path, dest: Path, obj_ids: set[int]) -> None:
    """The given BOP models folder's models_info.json and the meshes of ``obj_ids``."""
    from grasp_eval_core.bop import load_models_info

    info = load_models_info(models / "models_info.json")  # errors name the file
    missing = sorted(o for o in obj_ids if o not in info or not (models / f"obj_{o:06d}.ply").is_file())
    if missing:
        raise InputError(f"objects {missing} of the published pose pairs have no mesh "
                         "(obj_NNNNNN.ply) or no models_info entry here", source=models)
    dest.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(models / "models_info.json", dest / "models_info.json")
    for o in sorted(obj_ids):
        shutil.copyfile(models / f"obj_{o:06d}.ply", dest / f"obj_{o:06d}.ply")


def write_bop_inputs(rows: list[TrialRow], out: Path | str, dataset: str = "ycbv",
                     models: Path | str | None = None) -> tuple[Path, list[Path]]:
    """Write ``out/<dataset>/`` (a BOP dataset) and ``out/<estimator>_<dataset>-test.csv``;
    returns the dataset root and the results files. ``models``: a BOP models folder to copy
    the meshes from (default: the YCB-V proxies)."""
    if dataset not in CAMERA_K:
        raise InputError(f"unknown dataset {dataset!r} (known: {', '.join(CAMERA_K)})")
    rows = [r for r in rows if r.dataset == dataset]
    if not rows:
        raise InputError(f"no published pose pairs of dataset {dataset!r}")
    out = Path(out)
    root = out / dataset
    obj_ids = {r.obj_id for r in rows}
    if models is not None:
        _copy_models(Path(models), root / "models", obj_ids)
        what = f"the meshes of {models}"
    else:
        unknown = sorted(obj_ids - set(YCBV_FACTS))
        if dataset != "ycbv" or unknown:
            raise InputError(f"{dataset} objects {unknown or sorted(obj_ids)} have no proxy model "
                             "(only the YCB-V study objects do): give a BOP models folder (--models)")
        write_proxy_models(root / "models")
        what = "grasp_eval's proxy solids (real bounding boxes), not the YCB-V meshes"
    K = CAMERA_K[dataset]

    # One GT instance per (scene, image, object); both estimators share it.
    gt: dict[tuple[int, int], dict[int, TrialRow]] = defaultdict(dict)
    pairs: dict[str, dict[PosePairId, TrialRow]] = defaultdict(dict)
    for r in rows:
        first = gt[(r.scene_id, r.im_id)].setdefault(r.obj_id, r)
        if not (np.allclose(first.gt_R, r.gt_R, atol=1e-6) and np.allclose(first.gt_t, r.gt_t, atol=1e-3)):
            raise InputError(f"scene {r.scene_id} image {r.im_id} object {r.obj_id}: the estimators' "
                             "ground-truth poses differ")
        pairs[r.estimator].setdefault(r.id.pose_pair, r)  # one pose pair, whatever the gripper

    by_scene: dict[int, dict[int, dict[int, TrialRow]]] = defaultdict(dict)
    for (scene_id, im_id), objects in gt.items():
        by_scene[scene_id][im_id] = objects
    targets = []
    for scene_id, images in sorted(by_scene.items()):
        scene_gt, scene_info, scene_cam = {}, {}, {}
        for im_id, objects in sorted(images.items()):
            inst = [objects[o] for o in sorted(objects)]
            scene_gt[str(im_id)] = [{"cam_R_m2c": flat(r.gt_R), "cam_t_m2c": flat(r.gt_t),
                                     "obj_id": int(r.obj_id)} for r in inst]
            scene_info[str(im_id)] = [{"visib_fract": 1.0 if r.visib_fract is None else float(r.visib_fract)}
                                      for r in inst]
            scene_cam[str(im_id)] = {"cam_K": flat(K), "depth_scale": DEPTH_SCALE}
            targets += [{"im_id": im_id, "inst_count": 1, "obj_id": int(r.obj_id), "scene_id": scene_id}
                        for r in inst]
        write_bop_scene(root, scene_id, scene_gt, scene_info, scene_cam)
    write_bop_json(root / "test_targets_bop19.json", targets)

    results = []
    for estimator, by_pair in sorted(pairs.items()):
        path = out / f"{estimator}_{dataset}-test.csv"
        with open(path, "w", encoding="utf-8", newline="\n") as f:
            f.write("scene_id,im_id,obj_id,score,R,t,time\n")
            for r in sorted(by_pair.values(), key=lambda r: (r.scene_id, r.im_id, r.obj_id)):
                score = 1.0 if r.score is None else float(r.score)
                f.write(f"{r.scene_id},{r.im_id},{r.obj_id},{score!r},"
                        f"{' '.join(repr(float(v)) for v in np.asarray(r.est_R).ravel())},"
                        f"{' '.join(repr(float(v)) for v in np.asarray(r.est_t).ravel())},-1\n")
        results.append(path)
    (out / f"README_{dataset}.txt").write_text(
        README.format(models=what, dataset=root, results=" ".join(map(str, results))), encoding="utf-8")
    return root, results
