"""Calibration against reality: our trials on the authors' published YCB-V pose pairs.

The authors (Joyce et al.) published, per estimator and object, the GT and estimated poses
of every true-positive detection (``pose_data_*.npz``, metres) and the outcome of their
own MuJoCo trial with each gripper (``*-results.txt``). This runs our simulator on the same
pose pairs, with the demo dataset's proxy solids as the object models, and reports per-trial
agreement and each (estimator, object, gripper) success rate beside theirs.

    python -m mujoco_grasp_sim.calibration --published DIR --out FILE.json
        [--per-cell N] [--seed S] [--jobs J] [--config OVERRIDES.yaml] [--gripper G,...]

Only physical parameters that apply to every trial may be tuned with it (grip force,
friction, density, reference grasp placement), through --config; never per trial.
"""
from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import sys
import time
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from . import config as cfg

STUDY_OBJECTS = (2, 3, 4, 5, 8, 9, 12)


@dataclass
class PublishedTrial:
    estimator: str
    obj_id: int
    gripper: str
    index: int  # 0-based row in the npz
    T_gt: np.ndarray
    T_est: np.ndarray
    success: int


def read_published(root: Path, dataset: str = "ycbv",
                   grippers: tuple[str, ...] = cfg.GRIPPERS) -> list[PublishedTrial]:
    """Every published (pose pair, gripper, outcome) of a dataset's study objects.

    The authors' layout is read by pose_estimate_bridge.published (one reader for it);
    ``index`` is the pose pair's row within its (estimator, object) file.
    """
    from pose_estimate_bridge.published import read_published as read_rows

    trials: list[PublishedTrial] = []
    seen: dict[tuple[str, int, str], int] = defaultdict(int)
    for row in read_rows(root):
        if row.dataset != dataset or row.obj_id not in STUDY_OBJECTS or row.gripper not in grippers:
            continue
        k = seen[(row.estimator, row.obj_id, row.gripper)]
        seen[(row.estimator, row.obj_id, row.gripper)] += 1
        T_gt, T_est = row.T_gt_mm, row.T_est_mm
        T_gt[:3, 3] *= 1e-3
        T_est[:3, 3] *= 1e-3
        trials.append(PublishedTrial(row.estimator, row.obj_id, row.gripper, k, T_gt, T_est,
                                     int(bool(row.success))))
    return trials


def subsample(trials: list[PublishedTrial], per_cell: int, seed: int) -> list[PublishedTrial]:
    """At most ``per_cell`` random trials per (estimator, object, gripper), fixed seed."""
    if per_cell <= 0:
        return trials
    cells: dict[tuple, list[PublishedTrial]] = defaultdict(list)
    for t in trials:
        cells[(t.estimator, t.obj_id, t.gripper)].append(t)
    out = []
    for key in sorted(cells):
        rows = cells[key]
        # one generator per cell, seeded by the cell itself: a cell's sample does not depend
        # on which other cells (grippers, estimators) are in the run
        est, obj, grip = key
        rng = np.random.default_rng([seed, obj, sum(map(ord, est)), sum(map(ord, grip))])
        pick = rng.choice(len(rows), size=min(per_cell, len(rows)), replace=False)
        out.extend(rows[i] for i in sorted(pick))
    return out


_RUNNERS: dict[str, Any] = {}
_WORKER_CFG: dict[str, Any] = {}


def _init_worker(dataset_dir: str, overrides: dict[str, Any]) -> None:
    _WORKER_CFG.update(dataset_dir=dataset_dir, overrides=overrides)


def _runner(gripper: str) -> Any:
    if gripper not in _RUNNERS:
        from pose_estimate_bridge.bop import BopDataset

        from .trial import TrialRunner

        _RUNNERS[gripper] = TrialRunner(BopDataset(Path(_WORKER_CFG["dataset_dir"])), gripper,
                                        config=_WORKER_CFG["overrides"])
    return _RUNNERS[gripper]


def _run_one(t: PublishedTrial) -> dict[str, Any]:
    out = _runner(t.gripper).run(t.obj_id, t.T_gt, t.T_est)
    return {"estimator": t.estimator, "obj_id": t.obj_id, "gripper": t.gripper, "index": t.index,
            "published": t.success, "sim": int(out.success), "fail_stage": out.fail_stage,
            "final_dev_m": out.final_dev_m, "wall_time_s": out.wall_time_s}


def demo_dataset_dir(cache: Path | None = None) -> Path:
    """The demo dataset (YCB-V proxies), made once under the cache folder."""
    from pose_estimate_bridge.demo_dataset import make_demo_dataset

    root = cfg.cache_dir(cache) / "demo_dataset"
    marker = root / "ycbv" / "models" / "models_info.json"
    if marker.is_file():
        return marker.parent.parent
    return Path(make_demo_dataset(root, seed=0))


def summarize(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Per-trial agreement and per-cell success rates (ours vs published)."""
    cells: dict[tuple, list[dict]] = defaultdict(list)
    for r in rows:
        cells[(r["estimator"], r["obj_id"], r["gripper"])].append(r)
    table = []
    for (est, obj, grip), rs in sorted(cells.items()):
        pub = float(np.mean([r["published"] for r in rs]))
        sim = float(np.mean([r["sim"] for r in rs]))
        stages: dict[str, int] = defaultdict(int)
        for r in rs:
            if r["fail_stage"]:
                stages[r["fail_stage"]] += 1
        table.append({"estimator": est, "obj_id": obj, "gripper": grip, "n": len(rs),
                      "published_rate": pub, "sim_rate": sim, "diff": sim - pub,
                      "agreement": float(np.mean([r["published"] == r["sim"] for r in rs])),
                      "fail_stages": dict(stages)})
    agree = float(np.mean([r["published"] == r["sim"] for r in rows])) if rows else float("nan")
    by_gripper = {}
    for g in sorted({r["gripper"] for r in rows}):
        rs = [r for r in rows if r["gripper"] == g]
        by_gripper[g] = {"n": len(rs), "agreement": float(np.mean([r["published"] == r["sim"] for r in rs])),
                         "published_rate": float(np.mean([r["published"] for r in rs])),
                         "sim_rate": float(np.mean([r["sim"] for r in rs]))}
    return {"n_trials": len(rows), "agreement": agree, "by_gripper": by_gripper,
            "cells_within_0.10": int(sum(abs(c["diff"]) <= 0.10 for c in table)),
            "n_cells": len(table), "max_cell_diff": max((abs(c["diff"]) for c in table), default=0.0),
            "cells": table}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m mujoco_grasp_sim.calibration", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--published", type=Path, required=True, help="the joyce2025 folder")
    ap.add_argument("--out", type=Path, required=True, help="JSON report to write")
    ap.add_argument("--per-cell", type=int, default=40, help="trials per cell (0: all)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--gripper", default=",".join(cfg.GRIPPERS))
    ap.add_argument("--objects", help="comma-separated object ids (default: all study objects)")
    ap.add_argument("--config", type=Path, help="YAML overrides for TrialRunner (sim/gripper/objects)")
    ap.add_argument("--dataset-dir", type=Path, help="BOP dataset with the object meshes "
                    "(default: the demo dataset, made under the cache)")
    args = ap.parse_args(argv)
    grippers = tuple(g.strip() for g in args.gripper.split(",") if g.strip())
    for g in grippers:
        cfg.check_gripper(g)
    overrides = cfg.load_yaml(args.config) if args.config else {}
    dataset_dir = args.dataset_dir or demo_dataset_dir()
    trials = read_published(args.published, "ycbv", grippers)
    if args.objects:
        keep = {int(x) for x in args.objects.split(",")}
        trials = [t for t in trials if t.obj_id in keep]
    trials = subsample(trials, args.per_cell, args.seed)
    print(f"calibration: {len(trials)} trials on {args.jobs} processes", file=sys.stderr)
    t0 = time.perf_counter()
    rows: list[dict[str, Any]] = []
    ctx = mp.get_context("fork" if sys.platform != "win32" else "spawn")
    with ctx.Pool(args.jobs, initializer=_init_worker, initargs=(str(dataset_dir), overrides)) as pool:
        for i, row in enumerate(pool.imap(_run_one, trials, chunksize=4), 1):
            rows.append(row)
            if i % 100 == 0:
                print(f"  {i}/{len(trials)} ({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
    report = summarize(rows)
    report.update(wall_s=time.perf_counter() - t0, per_cell=args.per_cell, seed=args.seed,
                  overrides=overrides, rows=rows)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=1))
    print(f"agreement {report['agreement']:.3f} over {report['n_trials']} trials; cells within 0.10: "
          f"{report['cells_within_0.10']}/{report['n_cells']}; max |diff| {report['max_cell_diff']:.3f}")
    for c in report["cells"]:
        print(f"  {c['estimator']:10s} {c['obj_id']:3d} {c['gripper']:13s} n={c['n']:3d} "
              f"pub {c['published_rate']:.2f} sim {c['sim_rate']:.2f} agree {c['agreement']:.2f} "
              f"{c['fail_stages']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
