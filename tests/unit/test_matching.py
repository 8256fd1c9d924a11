"""Estimate-to-GT matching: greedy by score, nearest instance, FP/miss/visibility counts."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from grasp_eval_core.bop import BopDataset
from grasp_eval_core.errors import InputError
from grasp_eval_core.matching import match_estimates
from grasp_eval_core.results import Estimate

I9 = [1, 0, 0, 0, 1, 0, 0, 0, 1]
K9 = [1066.778, 0, 312.9869, 0, 1067.487, 241.3109, 0, 0, 1]


def make_dataset(root: Path, images: dict[int, list[tuple[int, tuple, float]]],
                 targets: list | None = None) -> BopDataset:
    """A minimal BOP dataset: images {im_id: [(obj_id, t_mm, visib_fract), ...]}."""
    (root / "models").mkdir(parents=True)
    info = {str(o): {"diameter": 100.0, "min_x": -10, "min_y": -10, "min_z": -10,
                     "size_x": 20, "size_y": 20, "size_z": 20} for o in (1, 2, 3)}
    (root / "models" / "models_info.json").write_text(json.dumps(info))
    scene = root / "test" / "000001"
    scene.mkdir(parents=True)
    gt = {str(i): [{"cam_R_m2c": I9, "cam_t_m2c": list(t), "obj_id": o} for o, t, _ in insts]
          for i, insts in images.items()}
    gi = {str(i): [{"visib_fract": v} for *_, v in insts] for i, insts in images.items()}
    cam = {str(i): {"cam_K": K9, "depth_scale": 0.1} for i in images}
    for name, data in (("scene_gt", gt), ("scene_gt_info", gi), ("scene_camera", cam)):
        (scene / f"{name}.json").write_text(json.dumps(data))
    if targets is not None:
        (root / "test_targets_bop19.json").write_text(json.dumps(
            [{"scene_id": 1, "im_id": i, "obj_id": o, "inst_count": n} for i, o, n in targets]))
    return BopDataset(root)


def est(im_id: int, obj_id: int, t, score: float, line: int = 0) -> Estimate:
    return Estimate(1, im_id, obj_id, score, np.eye(3), np.asarray(t, float), -1.0, line)


# Image 1: three instances of object 1 (one barely visible) and one of object 2.
IMAGES = {1: [(1, (0, 0, 800), 0.9), (1, (200, 0, 800), 0.8), (1, (-200, 0, 800), 0.2),
              (2, (0, 150, 700), 1.0)],
          2: [(1, (50, 50, 900), 0.7), (3, (0, 0, 600), 0.6)]}


@pytest.fixture()
def ds(tmp_path) -> BopDataset:
    return make_dataset(tmp_path / "d", IMAGES)


def test_nearest_instance_and_score_order(ds):
    ests = [est(1, 1, (190, 0, 800), 0.5, line=1),   # near instance 1
            est(1, 1, (10, 0, 810), 0.9, line=2),    # near instance 0
            est(1, 1, (180, 0, 800), 0.95, line=3)]  # best score, also near instance 1
    rep = match_estimates(ds, ests)
    pairs = {m.estimate.line: m.gt.gt_id for m in rep.matches}
    # Highest score (line 3) takes instance 1; line 2 takes 0; line 1 is left with 2.
    assert pairs == {3: 1, 2: 0, 1: 2}
    assert rep.false_positives == 0 and rep.misses == 0  # object 2 not estimated: not evaluated


def test_false_positives_and_misses(ds):
    ests = [est(1, 1, (0, 0, 800), 0.9), est(1, 1, (5, 0, 800), 0.8),
            est(1, 1, (7, 0, 800), 0.7), est(1, 1, (9, 0, 800), 0.6),  # 4 estimates, 3 GT
            est(1, 3, (0, 0, 800), 0.9),                              # object not in image
            est(2, 1, (50, 50, 900), 0.9)]
    rep = match_estimates(ds, ests)
    assert len(rep.matches) == 4 and rep.false_positives == 2
    # Image 1 object 2 and image 2 object 3 have no estimates: not evaluated, no misses.
    assert rep.misses == 0


def test_min_visib(ds):
    ests = [est(1, 1, (0, 0, 800), 0.9), est(1, 1, (-190, 0, 800), 0.8)]
    rep = match_estimates(ds, ests, min_visib=0.5)
    # The estimate of the 0.2-visible instance is ignored (not a false positive) and does
    # not steal the visible instance 1, which is a miss.
    assert [m.gt.gt_id for m in rep.matches] == [0]
    assert rep.false_positives == 0 and rep.ignored_estimates == 1
    assert rep.below_min_visib == 1 and rep.misses == 1 and rep.missed[0].gt_id == 1
    rep0 = match_estimates(ds, ests, min_visib=0.0)
    assert sorted(m.gt.gt_id for m in rep0.matches) == [0, 2] and rep0.below_min_visib == 0


def test_hidden_instance_absorbs_one_estimate(ds):
    ests = [est(2, 1, (50, 50, 900), 0.9), est(2, 1, (50, 50, 900), 0.8)]
    rep = match_estimates(ds, ests, min_visib=0.8)  # the only instance is 0.7 visible
    assert rep.matches == [] and rep.ignored_estimates == 1 and rep.false_positives == 1
    assert rep.below_min_visib == 1 and rep.misses == 0


def test_targets_define_evaluated_pairs(tmp_path):
    ds = make_dataset(tmp_path / "t", IMAGES, targets=[(1, 1, 3), (1, 2, 1), (2, 3, 1)])
    ests = [est(1, 1, (0, 0, 800), 0.9), est(2, 1, (50, 50, 900), 0.9)]  # (2, 1) no target
    rep = match_estimates(ds, ests)
    assert len(rep.matches) == 1 and rep.outside_targets == 1
    # Unmatched target instances: two of object 1, object 2, object 3 in image 2.
    assert rep.misses == 4 and rep.false_positives == 0


def test_unknown_image_is_an_input_error(ds):
    with pytest.raises(InputError, match="image 9"):
        match_estimates(ds, [est(9, 1, (0, 0, 800), 0.9)])
