"""Synthetic estimators: BOP19 results files with a chosen error statistic (for the demo).

RGB-only estimators get depth wrong most: their translation error lies mostly along the
camera ray (the paper finds at least 80% of it there), a few degrees of rotation error,
and a tail of gross errors. An `ErrorProfile` says how much of each; `synthesize` turns a
dataset's ground truth into such estimates (deterministic for a seed), with some false
positives and misses so that matching has something to do.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from grasp_eval_core.bop import BopDataset
from grasp_eval_core.results import HEADER


@dataclass(frozen=True)
class ErrorProfile:
    """Error statistics of one synthetic estimator (mm, degrees)."""

    name: str
    ray_sigma_mm: float        # std of the error along the camera ray
    lateral_sigma_mm: float    # std of each error component across the ray
    rot_sigma_deg: float       # std of the rotation angle (half-normal)
    gross_rate: float          # share of estimates with a gross error
    gross_t_mm: tuple[float, float] = (60.0, 160.0)   # gross translation error range
    gross_rot_deg: tuple[float, float] = (20.0, 180.0)
    miss_rate: float = 0.03    # GT instances without an estimate
    fp_rate: float = 0.03      # extra estimates per image of an absent object (false positives)


# Three estimators whose medians are of the order of the paper's Tables I-II (translation
# errors of roughly 10-30 mm, mostly along the ray; rotation errors of a few degrees).
DEMO_PROFILES: tuple[ErrorProfile, ...] = (
    ErrorProfile("refinedpose", ray_sigma_mm=12.0, lateral_sigma_mm=2.5, rot_sigma_deg=2.5,
                 gross_rate=0.03),
    ErrorProfile("densepose", ray_sigma_mm=22.0, lateral_sigma_mm=4.0, rot_sigma_deg=4.0,
                 gross_rate=0.08),
    ErrorProfile("keypointpose", ray_sigma_mm=32.0, lateral_sigma_mm=6.0, rot_sigma_deg=8.0,
                 gross_rate=0.15),
)


def perturb(rng: np.random.Generator, R: np.ndarray, t: np.ndarray,
             p: ErrorProfile) -> tuple[np.ndarray, np.ndarray]:
    """An estimate of the pose (R, t in mm) with the profile's error."""
    ray = t / np.linalg.norm(t)
    lateral = np.linalg.svd(ray[None, :])[2][1:]           # two unit vectors across the ray
    dt = rng.normal(0.0, p.ray_sigma_mm) * ray + lateral.T @ rng.normal(0.0, p.lateral_sigma_mm, 2)
    angle = abs(rng.normal(0.0, p.rot_sigma_deg))
    if rng.random() < p.gross_rate:
        direction = rng.normal(size=3)
        dt = dt + rng.uniform(*p.gross_t_mm) * direction / np.linalg.norm(direction)
        angle = max(angle, rng.uniform(*p.gross_rot_deg)) if rng.random() < 0.5 else angle
    axis = rng.normal(size=3)
    dR = Rotation.from_rotvec(np.deg2rad(angle) * axis / np.linalg.norm(axis)).as_matrix()
    return dR @ R, t + dt


def synthesize(dataset: BopDataset, profile: ErrorProfile, seed: int = 0) -> list[str]:
    """BOP19 results lines (header first) of one synthetic estimator on `dataset`."""
    rng = np.random.default_rng([seed, sum(map(ord, profile.name))])
    lines = [",".join(HEADER)]
    obj_ids = dataset.obj_ids()
    for scene_id in dataset.scene_ids():
        for im_id in dataset.image_ids(scene_id):
            gts = dataset.gt(scene_id, im_id)
            for gt in gts:
                if rng.random() < profile.miss_rate:
                    continue
                R, t = perturb(rng, gt.R, gt.t_mm, profile)
                score = float(np.clip(rng.normal(0.8, 0.1), 0.05, 1.0))
                lines.append(_row(scene_id, im_id, gt.obj_id, score, R, t))
            absent = [o for o in obj_ids if o not in {g.obj_id for g in gts}]
            if absent and gts and rng.random() < profile.fp_rate * len(gts):
                gt = gts[rng.integers(len(gts))]
                R, t = perturb(rng, gt.R, gt.t_mm, profile)
                lines.append(_row(scene_id, im_id, int(rng.choice(absent)), 0.3, R, t))
    return lines


def _row(scene_id: int, im_id: int, obj_id: int, score: float, R: np.ndarray, t: np.ndarray) -> str:
    r = " ".join(f"{v:.9f}" for v in np.asarray(R).ravel())
    tt = " ".join(f"{v:.6f}" for v in np.asarray(t).ravel())
    return f"{scene_id},{im_id},{obj_id},{score:.4f},{r},{tt},-1"


def write_synthetic_results(dataset: BopDataset, out_dir: Path, seed: int = 0,
                            profiles: tuple[ErrorProfile, ...] = DEMO_PROFILES) -> list[Path]:
    """One results file per profile, named the BOP way: ``NAME_DATASET-SPLIT.csv``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for p in profiles:
        path = out_dir / f"{p.name}_{dataset.name}-{dataset.split}.csv"
        path.write_text("\n".join(synthesize(dataset, p, seed)) + "\n")
        paths.append(path)
    return paths
