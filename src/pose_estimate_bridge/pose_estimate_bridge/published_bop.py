"""The authors' published pose pairs as BOP inputs, so they run through the whole graph.

`write_bop_inputs` turns the trial rows of `published.read_published` into what
`grasp-eval run` reads: a BOP dataset (the study objects' proxy models, the published
ground-truth poses as ``scene_gt.json``, their visibility as ``scene_gt_info.json``, the
YCB-V intrinsics) and one BOP19 results file per estimator holding the published estimates.
Every pose pair of the published set becomes exactly one matched GT instance of the run
(one instance per object and image, as `published` checks), so the run evaluates the same
pose pairs the authors did.
"""
from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np

from .demo_dataset import (DEPTH_SCALE, STUDY_OBJECTS, YCBV_K, flat, write_bop_json, write_bop_scene,
                           write_proxy_models)
from .errors import InputError
from .trials import TrialRow

README = """BOP-format inputs made by grasp-eval import-published from the paper authors' published
pose pairs: ground truth and estimates are theirs; the object models are grasp_eval's proxy
solids (real bounding boxes), not the YCB-V meshes. Evaluate with:
  ./grasp-eval run --dataset {dataset} --results {results} --min-visib 0
"""


def write_bop_inputs(rows: list[TrialRow], out: Path | str, dataset: str = "ycbv") -> tuple[Path, list[Path]]:
    """Write ``out/<dataset>/`` (a BOP dataset) and ``out/<estimator>_<dataset>-test.csv``;
    returns the dataset root and the results files."""
    rows = [r for r in rows if r.dataset == dataset]
    if not rows:
        raise InputError(f"no published pose pairs of dataset {dataset!r}")
    unknown = sorted({r.obj_id for r in rows} - set(STUDY_OBJECTS))
    if unknown:
        raise InputError(f"objects {unknown} have no proxy model (only the YCB-V study objects do)")
    out = Path(out)
    root = out / dataset
    write_proxy_models(root / "models")

    # One GT instance per (scene, image, object); both estimators share it.
    gt: dict[tuple[int, int], dict[int, TrialRow]] = defaultdict(dict)
    pairs: dict[str, dict[tuple, TrialRow]] = defaultdict(dict)
    for r in rows:
        first = gt[(r.scene_id, r.im_id)].setdefault(r.obj_id, r)
        if not (np.allclose(first.gt_R, r.gt_R, atol=1e-6) and np.allclose(first.gt_t, r.gt_t, atol=1e-3)):
            raise InputError(f"scene {r.scene_id} image {r.im_id} object {r.obj_id}: the estimators' "
                             "ground-truth poses differ")
        pairs[r.estimator].setdefault(r.key()[:6], r)  # one pose pair, whatever the gripper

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
            scene_cam[str(im_id)] = {"cam_K": flat(YCBV_K), "depth_scale": DEPTH_SCALE}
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
    (out / "README.txt").write_text(README.format(dataset=root, results=" ".join(map(str, results))),
                                    encoding="utf-8")
    return root, results
