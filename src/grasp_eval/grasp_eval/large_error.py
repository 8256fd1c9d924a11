"""The large-error target: the simulator against the paper's rows of estimators whose pose
pairs are not published.

The calibration (mujoco_grasp_sim/calibration.py) sees the trials of two accurate
estimators only. The paper's Tables I and II also give, per object, the error statistics
and success rates of estimators with several times larger errors (paper_rows.yaml): DOPE
and NCF on YCB-V (role "target"), and EPOS, the estimator held out from every fit (role
"check": compared, never fitted). For each row this draws synthetic pose errors with the
row's statistics on real GT poses, simulates them with the simulator as shipped, and
compares the success rate with the published one, cell by cell.

How the errors are drawn (one function each below):
- GT poses: those of the published pose pairs of the same object (real scenes, real camera
  rays), drawn at random;
- translation error: log-normal length through the row's median and 90th percentile; its
  direction keeps the share along the camera ray of a published accurate pair drawn at
  random (the paper: the error lies mostly along the ray), the rest in a random direction
  across the ray;
- rotation error: log-normal angle about a random axis, with the spread (log-sd) of the
  published accurate pairs of the object, scaled so that the median of the symmetry-aware
  error (paper eq. 5-6, as the tables report it) equals the row's.

Beside the simulator, on the same drawn errors, the two baselines of the calibration, from
the accurate estimators' published outcomes of the same (object, gripper): the constant
(their success rate) and the threshold rule (success iff te <= a and re <= b, fitted there).
Nothing here is fitted on a row.

    python -m grasp_eval.large_error --published DIR --dataset ycbv --dataset-dir BOP_DIR
        --out FILE.json [--per-cell N] [--seed S] [--jobs J] [--roles target,check]
        [--gripper parallel,underactuated] [--config OVERRIDES.yaml]
    python -m grasp_eval.large_error --markdown FILE.json

Simulated trials go to FILE.json.trials.jsonl as they finish (calibration.run_trials): an
interrupted run resumes without redoing any.
"""
from __future__ import annotations

import hashlib
import math
import sys
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import yaml
from scipy.spatial.transform import Rotation

from grasp_eval_core.errors import InputError

from . import check_cli

ROWS_FILE = Path(__file__).with_name("paper_rows.yaml")
Z90 = 1.2815515655446004  # the standard normal's 90th percentile
ACCURATE = ("zebrapose", "gdrnpp")  # the estimators whose pose pairs are published
WITHIN = 0.15  # the bound on a cell's |simulated - published| success rate


@dataclass(frozen=True)
class PaperRow:
    """One (estimator, object) row of the paper's per-object tables."""

    estimator: str
    dataset: str
    obj_id: int
    name: str
    role: str  # "target" or "check"
    re_median_deg: float
    te_median_mm: float
    te_p90_mm: float
    success: dict[str, float | None]  # per gripper; None: not given


def load_rows(path: Path = ROWS_FILE) -> list[PaperRow]:
    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
        rows = [PaperRow(**{**r, "obj_id": int(r["obj_id"])}) for r in doc["rows"]]
    except (OSError, yaml.YAMLError, KeyError, TypeError) as exc:
        raise InputError(f"not a table of paper rows: {exc}", source=path) from None
    return rows


# --- drawing the errors ---------------------------------------------------------------------

def paper_rows(dataset: str, roles: set[str] | None = None, grippers: Sequence[str] | None = None,
               objects: set[int] | None = None) -> list[PaperRow]:
    """The shipped rows of a dataset, of the given roles and objects (all if None or empty),
    each keeping the success rates of the given grippers only."""
    return [replace(r, success={g: v for g, v in r.success.items() if grippers is None or g in grippers})
            for r in load_rows() if r.dataset == dataset and (not roles or r.role in roles)
            and (not objects or r.obj_id in objects)]


def ray_shares(T_gt: Sequence[np.ndarray], T_est: Sequence[np.ndarray]) -> np.ndarray:
    """Per pose pair, the share of the translation error along the camera ray (|cos|)."""
    out = []
    for g, e in zip(T_gt, T_est):
        err, ray = e[:3, 3] - g[:3, 3], g[:3, 3] / np.linalg.norm(g[:3, 3])
        n = np.linalg.norm(err)
        if n > 0:
            out.append(abs(float(err @ ray)) / n)
    return np.asarray(out)


def log_sd_from_quantiles(median: float, p90: float) -> float:
    """The log-normal's sigma through a median and a 90th percentile."""
    return math.log(p90 / median) / Z90 if p90 > median > 0 else 0.0


def translation_errors(gt_t: np.ndarray, median_mm: float, p90_mm: float, shares: np.ndarray,
                       rng: np.random.Generator) -> np.ndarray:
    """(N, 3) translation errors (mm, camera frame) for GT translations (N, 3) (mm)."""
    n = len(gt_t)
    length = median_mm * np.exp(log_sd_from_quantiles(median_mm, p90_mm) * rng.standard_normal(n))
    share = rng.choice(shares, size=n)
    ray = gt_t / np.linalg.norm(gt_t, axis=1, keepdims=True)
    across = rng.standard_normal((n, 3))
    across -= (across * ray).sum(1, keepdims=True) * ray  # a random direction across the ray
    across /= np.linalg.norm(across, axis=1, keepdims=True)
    sign = rng.choice([-1.0, 1.0], size=n)
    direction = (sign * share)[:, None] * ray + np.sqrt(1.0 - share ** 2)[:, None] * across
    return length[:, None] * direction


def rotation_errors(gt_R: np.ndarray, median_deg: float, log_sd: float, info: Any,
                    rng: np.random.Generator, rounds: int = 4) -> np.ndarray:
    """(N, 3, 3) rotation errors (camera frame: R_est = E R_gt) whose symmetry-aware error
    has the median `median_deg`."""
    from metrics_node.pose_error import rotation_error_deg

    n = len(gt_R)
    axes = rng.standard_normal((n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angle = np.radians(median_deg) * np.exp(log_sd * rng.standard_normal(n))
    scale = 1.0
    for _ in range(rounds):  # a symmetry hides part of a turn: scale until the medians agree
        E = Rotation.from_rotvec((scale * angle)[:, None] * axes).as_matrix()
        seen = np.median([rotation_error_deg(E[i] @ gt_R[i], gt_R[i], info) for i in range(n)])
        if seen <= 0:
            break
        scale *= median_deg / seen
    return Rotation.from_rotvec((np.minimum(scale * angle, np.pi))[:, None] * axes).as_matrix()


# --- the trials -----------------------------------------------------------------------------

def synthetic_trials(rows: list[PaperRow], published: list[Any], dataset_dir: Path,
                     per_cell: int, seed: int) -> list[Any]:
    """For each row and gripper with a published rate, `per_cell` trials (PublishedTrial,
    estimator "<name>~synthetic~<digest of the drawn poses>", success -1: unknown) on GT
    poses of that object."""
    from grasp_eval_core.bop import BopDataset
    from metrics_node.pose_error import rotation_error_deg
    from mujoco_grasp_sim.calibration import PublishedTrial

    infos = BopDataset(dataset_dir, models_only=True).models_info
    accurate = [t for t in published if t.estimator in ACCURATE]
    shares = ray_shares([t.T_gt for t in accurate], [t.T_est for t in accurate])
    out = []
    for row in rows:
        pool = [t for t in accurate if t.obj_id == row.obj_id]
        if not pool or row.obj_id not in infos:
            raise InputError(f"{row.estimator} {row.name}: no published pose pairs or no model of "
                             f"object {row.obj_id}", source=dataset_dir)
        re = np.array([t.re_deg for t in pool if t.re_deg > 0])
        rot_sd = log_sd_from_quantiles(float(np.median(re)), float(np.quantile(re, 0.9)))
        for gripper, rate in row.success.items():
            if rate is None:
                continue
            rng = np.random.default_rng([seed, row.obj_id, sum(map(ord, row.estimator)),
                                         sum(map(ord, gripper))])
            gts = [pool[i].T_gt for i in rng.integers(len(pool), size=per_cell)]
            gt_t_mm = np.array([T[:3, 3] * 1000.0 for T in gts])
            gt_R = np.array([T[:3, :3] for T in gts])
            dt = translation_errors(gt_t_mm, row.te_median_mm, row.te_p90_mm, shares, rng)
            dR = rotation_errors(gt_R, row.re_median_deg, rot_sd, infos[row.obj_id], rng)
            T_est = np.tile(np.eye(4), (per_cell, 1, 1))
            T_est[:, :3, :3] = dR @ gt_R
            T_est[:, :3, 3] = np.array([T[:3, 3] for T in gts]) + dt / 1000.0
            # The draw is part of the trials' name, so a checkpointed outcome is reused only
            # for the very same poses (another seed, row or draw runs afresh).
            name = f"{row.estimator}~synthetic~{hashlib.sha1(T_est.round(9).tobytes()).hexdigest()[:10]}"
            for k, T_gt in enumerate(gts):
                out.append(PublishedTrial(
                    name, row.obj_id, gripper, k, T_gt, T_est[k], -1, float(np.linalg.norm(dt[k])),
                    rotation_error_deg(T_est[k, :3, :3], T_gt[:3, :3], infos[row.obj_id])))
    return out


def row_estimator(trial_estimator: str) -> str:
    """The paper row's estimator of a synthetic trial ("dope~synthetic~<draw>" -> "dope")."""
    return trial_estimator.split("~", 1)[0]


def baselines(published: list[Any], trials: list[Any], fit_size: int = 150,
              seed: int = 0) -> dict[tuple[str, int, str], dict[str, float]]:
    """Per synthetic cell, what one would predict without a simulator, from the accurate
    estimators' published outcomes of the same (object, gripper): the constant (their success
    rate) and the threshold rule (success iff te <= a and re <= b, fitted on at most
    `fit_size` of them) applied to the drawn errors."""
    from mujoco_grasp_sim.calibration import fit_threshold_rule

    rng = np.random.default_rng(seed)
    out: dict[tuple[str, int, str], dict[str, float]] = {}
    for key in sorted({(row_estimator(t.estimator), t.obj_id, t.gripper) for t in trials}):
        _, obj, gripper = key
        pool = [t for t in published if t.estimator in ACCURATE and t.obj_id == obj
                and t.gripper == gripper]
        if not pool:
            continue
        fit = [pool[i] for i in rng.choice(len(pool), size=min(fit_size, len(pool)), replace=False)]
        a, b = fit_threshold_rule([t.te_mm for t in fit], [t.re_deg for t in fit], [t.success for t in fit])
        drawn = [t for t in trials if (row_estimator(t.estimator), t.obj_id, t.gripper) == key]
        out[key] = {"constant": float(np.mean([t.success for t in pool])),
                    "threshold": float(np.mean([t.te_mm <= a and t.re_deg <= b for t in drawn])),
                    "threshold_te_mm": a, "threshold_re_deg": b}
    return out


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The 95% Wilson interval of a rate k/n."""
    if n == 0:
        return float("nan"), float("nan")
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return centre - half, centre + half


def cell_report(rows: list[PaperRow], sim: list[dict[str, Any]], trials: list[Any],
                base: dict[tuple[str, int, str], dict[str, float]] | None = None) -> list[dict[str, Any]]:
    """Per (row, gripper): the published and simulated rates (and the baselines' rates,
    `baselines`), the drawn errors' statistics."""
    by_cell: dict[tuple[str, int, str], list[dict[str, Any]]] = {}
    for r in sim:
        by_cell.setdefault((row_estimator(r["estimator"]), r["obj_id"], r["gripper"]), []).append(r)
    drawn: dict[tuple[str, int, str], list[Any]] = {}
    for t in trials:
        drawn.setdefault((row_estimator(t.estimator), t.obj_id, t.gripper), []).append(t)
    out = []
    for row in rows:
        for gripper, rate in row.success.items():
            key = (row.estimator, row.obj_id, gripper)
            if rate is None or key not in by_cell:
                continue
            cell = by_cell[key]
            k, n = sum(r["sim"] for r in cell), len(cell)
            te = np.array([t.te_mm for t in drawn[key]])
            re = np.array([t.re_deg for t in drawn[key]])
            lo, hi = wilson(k, n)
            out.append({"estimator": row.estimator, "role": row.role, "dataset": row.dataset,
                        "obj_id": row.obj_id, "object": row.name, "gripper": gripper,
                        "published": rate, "simulated": k / n, "trials": n, "ci95": [lo, hi],
                        "gap": k / n - rate, "within": abs(k / n - rate) <= WITHIN,
                        "drawn_re_median_deg": float(np.median(re)),
                        "drawn_te_median_mm": float(np.median(te)),
                        "drawn_te_p90_mm": float(np.quantile(te, 0.9)),
                        "row_re_median_deg": row.re_median_deg,
                        "row_te_median_mm": row.te_median_mm, "row_te_p90_mm": row.te_p90_mm,
                        **{f"{name}_rate": v for name, v in (base or {}).get(key, {}).items()
                           if name in ("constant", "threshold")}})
    return out


def markdown(report: dict[str, Any]) -> str:
    def rate(c: dict[str, Any], name: str) -> str:
        return f"{c[name]:.3f}" if name in c else "–"

    lines = ["| estimator | role | object | gripper | published | simulated (95% CI) | gap | within 0.15 "
             "| constant | threshold rule | drawn rot. median (deg) | drawn tr. median / p90 (mm) |",
             "| --- | --- | --- | --- | ---: | ---: | ---: | :---: | ---: | ---: | ---: | ---: |"]
    for c in report["cells"]:
        lines.append(f"| {c['estimator']} | {c['role']} | {c['object']} | {c['gripper']} | "
                     f"{c['published']:.3f} | {c['simulated']:.3f} ({c['ci95'][0]:.2f}-{c['ci95'][1]:.2f}) | "
                     f"{c['gap']:+.3f} | {'yes' if c['within'] else 'no'} | "
                     f"{rate(c, 'constant_rate')} | {rate(c, 'threshold_rate')} | "
                     f"{c['drawn_re_median_deg']:.1f} (row {c['row_re_median_deg']:.1f}) | "
                     f"{c['drawn_te_median_mm']:.1f} / {c['drawn_te_p90_mm']:.1f} "
                     f"(row {c['row_te_median_mm']:.1f} / {c['row_te_p90_mm']:.1f}) |")
    for role in ("target", "check"):
        cells = [c for c in report["cells"] if c["role"] == role]
        if cells:
            parts = []
            for label, key in (("simulator", "simulated"), ("constant", "constant_rate"),
                               ("threshold rule", "threshold_rate")):
                gaps = [abs(c[key] - c["published"]) for c in cells if key in c]
                if gaps:
                    parts.append(f"{label} {sum(g <= WITHIN for g in gaps)} of {len(gaps)} cells within "
                                 f"{WITHIN}, mean |gap| {float(np.mean(gaps)):.3f}")
            lines.append(f"\n{role}: " + "; ".join(parts))
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = check_cli.parser("grasp_eval.large_error", __doc__)
    p.add_argument("--per-cell", type=int, default=60)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--roles", default="target,check")
    p.add_argument("--gripper", default="parallel,underactuated",
                   help="comma-separated grippers whose cells are simulated")
    args = p.parse_args(argv)

    def compute() -> dict[str, Any]:
        from mujoco_grasp_sim.calibration import published_trials, run_as_written

        rows = paper_rows(args.dataset, set(args.roles.split(",")), check_cli.grippers(args.gripper))
        published = published_trials(args.published, args.dataset)
        trials = synthetic_trials(rows, published, args.dataset_dir, args.per_cell, args.seed)
        over = check_cli.overrides(args)
        sim = run_as_written(trials, args.dataset_dir, args.jobs, args.out, over)
        cells = cell_report(rows, sim, trials, baselines(published, trials, seed=args.seed))
        return {"dataset": args.dataset, "per_cell": args.per_cell, "seed": args.seed,
                "overrides": over, "cells": cells}

    return check_cli.run(p, args, "large_error", compute, markdown)


if __name__ == "__main__":
    sys.exit(main())
