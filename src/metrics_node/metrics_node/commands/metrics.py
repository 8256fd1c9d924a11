"""``./grasp-eval metrics``: pose errors of a BOP results CSV against a BOP dataset.

Each estimate is matched to a GT instance (grasp_eval_core.matching); every matched
instance gives one output row with all six metrics of :func:`metrics_node.pose_error.pose_errors`
(MSPD with the image's own cam_K). Counts of matches, false positives, misses, instances
below the visibility threshold and skipped / re-orthonormalised rows go to stderr.
"""
from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

OUTPUT_COLUMNS = ("scene_id", "im_id", "obj_id", "gt_id", "score", "re_deg", "te_mm",
                  "te_view_mm", "add_s_mm", "mssd_mm", "mspd_px")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from grasp_eval_core.results import add_results_options

    parser.add_argument("--dataset", type=Path, required=True,
                        help="BOP dataset directory (models/, test/ ...)")
    parser.add_argument("--split", default=None, help="dataset split (default: the test split)")
    parser.add_argument("--results", type=Path, required=True, help="BOP19 results CSV")
    parser.add_argument("--min-visib", type=float, default=0.0,
                        help="ignore GT instances with visib_fract below this (paper: 0.5)")
    add_results_options(parser)
    parser.add_argument("--out", type=Path, required=True, help="output CSV, one row per match")


def _count(v: object) -> int:
    """A MatchReport / ReadReport field as a count (it may be a list of items or a number)."""
    return int(v) if isinstance(v, (int, float)) else len(v)  # type: ignore[arg-type]


def _fmt(v: float) -> str:
    return repr(float(v))  # shortest text that reads back to the same float


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from metrics_node.pose_error import (pose_errors, rotation_error_deg, surface_errors,
                                         translation_error_mm, translation_error_view_mm)
    from metrics_node.symmetry import symmetry_transformations
    from grasp_eval_core.bop import BopDataset
    from grasp_eval_core.errors import InputError
    from grasp_eval_core.matching import match_estimates
    from grasp_eval_core.results import read_bop_results

    if not 0.0 <= args.min_visib <= 1.0:
        raise InputError(f"--min-visib must be in [0, 1], got {args.min_visib}")
    dataset = BopDataset(args.dataset, split=args.split)
    estimates, read = read_bop_results(args.results, dataset, on_bad_row=args.on_bad_row,
                                       ortho_tol=args.ortho_tol)
    report = match_estimates(dataset, estimates, min_visib=args.min_visib)

    # All matches of one object at once (pose_error.surface_errors): the same values as one
    # at a time, without paying the per-call costs for every instance.
    by_obj: dict[int, list[int]] = {}
    for i, m in enumerate(report.matches):
        by_obj.setdefault(m.gt.obj_id, []).append(i)
    errors: list[dict[str, float]] = [{} for _ in report.matches]
    for obj_id, idx in by_obj.items():
        info = dataset.models_info[obj_id]
        pts, syms = dataset.model_points(obj_id), symmetry_transformations(info)
        group = [report.matches[i] for i in idx]
        try:
            cams = np.stack([dataset.camera(m.gt.scene_id, m.gt.im_id).K for m in group])
            surface = surface_errors(np.stack([m.estimate.R for m in group]),
                                     np.stack([m.estimate.t_mm for m in group]),
                                     np.stack([m.gt.R for m in group]),
                                     np.stack([m.gt.t_mm for m in group]), pts, info, cams, syms)
        except InputError:
            surface = None  # found again below, one instance at a time, with its row
        for k, (i, m) in enumerate(zip(idx, group)):
            est, gt = m.estimate, m.gt
            try:
                if surface is None:
                    errors[i] = pose_errors(est.R, est.t_mm, gt.R, gt.t_mm, info, pts,
                                            dataset.camera(gt.scene_id, gt.im_id).K, syms)
                else:
                    errors[i] = {"re_deg": rotation_error_deg(est.R, gt.R, info),
                                 "te_mm": translation_error_mm(est.t_mm, gt.t_mm),
                                 "te_view_mm": translation_error_view_mm(est.t_mm, gt.t_mm),
                                 **{key: float(v[k]) for key, v in surface.items()}}
            except InputError as exc:
                raise InputError(f"scene {gt.scene_id} image {gt.im_id} object {gt.obj_id}: "
                                 f"{exc}", source=args.results, line=est.line) from None

    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_name(args.out.name + ".part")  # no half-written output on error
    with tmp.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(OUTPUT_COLUMNS)
        for m, errs in zip(report.matches, errors):
            gt = m.gt
            w.writerow([gt.scene_id, gt.im_id, gt.obj_id, gt.gt_id, _fmt(m.estimate.score)]
                       + [_fmt(errs[k]) for k in OUTPUT_COLUMNS[5:]])
    tmp.replace(args.out)

    print(f"metrics: {len(report.matches)} matched GT instances written to {args.out}; "
          f"{_count(report.false_positives)} false positives, {_count(report.misses)} misses, "
          f"{_count(report.below_min_visib)} GT instances below visib_fract {args.min_visib:g}"
          f" ({_count(getattr(report, 'ignored_estimates', 0))} estimates matched to them, ignored), "
          f"{_count(getattr(report, 'outside_targets', 0))} estimates outside the dataset's targets",
          file=sys.stderr)
    print(f"metrics: {read.rows} rows read, {_count(read.skipped)} skipped, "
          f"{_count(read.reorthonormalised)} rotations re-orthonormalised", file=sys.stderr)
    for line, problem in list(read.skipped)[:10] if not isinstance(read.skipped, int) else ():
        print(f"  skipped {args.results}:{line}: {problem}", file=sys.stderr)
    return 0
