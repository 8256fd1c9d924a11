"""Pose pairs: the (ground truth, estimate) pairs a run evaluates, one per matched GT instance.

A pose pair is a ``grasp_eval_core.trials.PosePair`` (its id: ``PosePair.id``, a
``grasp_eval_core.ids.PosePairId``); its trial with one gripper is ``PosePair.trial(gripper)``.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from grasp_eval_core.bop import BopDataset
from grasp_eval_core.matching import match_estimates
from grasp_eval_core.results import ORTHO_TOL, ReadReport, estimator_name_from_path, iter_bop_results
from grasp_eval_core.trials import PosePair
from grasp_eval_core.errors import InputError


@dataclass(frozen=True)
class PosePairSource:
    """What one results file contributed to a run (for the user's log)."""

    path: Path
    estimator: str
    read: ReadReport
    match_summary: str
    matched: int


def pose_pairs_from_results(dataset: BopDataset, results: list[Path], *, min_visib: float = 0.0,
                            on_bad_row: str = "error", ortho_tol: float = ORTHO_TOL,
                            estimators: list[str] | None = None,
                            ) -> tuple[list[PosePair], list[PosePairSource]]:
    """Read and match every results file; one pose pair per matched GT instance.

    Order: files in the given order, then (scene, image, object, GT instance), so that
    ``seq`` numbers are reproducible. Two files may not claim the same estimator name.
    """
    pairs: list[PosePair] = []
    sources: list[PosePairSource] = []
    seen: dict[str, Path] = {}
    for i, path in enumerate(results):
        path = Path(path)
        name = estimators[i] if estimators else estimator_name_from_path(path)
        if name in seen:
            raise InputError(f"estimator name {name!r} also comes from {seen[name]}; "
                             "give each results file its own METHOD_ prefix", source=path)
        seen[name] = path
        report = ReadReport(path)
        estimates = list(iter_bop_results(path, dataset, on_bad_row, report, ortho_tol))
        matched = match_estimates(dataset, estimates, min_visib=min_visib)
        rows = [PosePair(estimator=name, dataset=dataset.name, scene_id=m.gt.scene_id,
                         im_id=m.gt.im_id, obj_id=m.gt.obj_id, gt_id=m.gt.gt_id,
                         score=float(m.estimate.score), visib_fract=m.gt.visib_fract,
                         gt_R=m.gt.R, gt_t=m.gt.t_mm, est_R=m.estimate.R, est_t=m.estimate.t_mm)
                for m in matched.matches]
        rows.sort(key=lambda r: (r.scene_id, r.im_id, r.obj_id, r.gt_id))
        pairs += rows
        sources.append(PosePairSource(path, name, report, matched.summary(), len(rows)))
    return pairs, sources


def camera_k(dataset: BopDataset, row: PosePair) -> np.ndarray:
    """Intrinsics (3x3, px) of the pose pair's image."""
    return np.asarray(dataset.camera(row.scene_id, row.im_id).K, dtype=float).reshape(3, 3)
