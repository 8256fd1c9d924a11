"""Compiles the metric kernels (numba; cached in NUMBA_CACHE_DIR, inside the checkout) once,
for every metric and both call shapes, so that no run pays for it: `make setup` runs this
(about 11 s on 2 cores, cold), and every metrics node after that loads them from the cache.

Run: python -m metrics_node.warmup
"""
from __future__ import annotations

import sys
import tempfile
from pathlib import Path


def compile_metric_kernels(root: Path) -> None:
    """Every metric of a perturbed estimate of each object of the BOP dataset at `root`, one
    at a time and batched, as the metrics node and `grasp-eval metrics` compute them."""
    import numpy as np

    from grasp_eval_core.bop import BopDataset
    from metrics_node.pose_error import pose_errors, surface_errors
    from metrics_node.symmetry import symmetry_transformations

    dataset = BopDataset(root, models_only=True)
    K = np.array([[600.0, 0.0, 320.0], [0.0, 600.0, 240.0], [0.0, 0.0, 1.0]])
    R, t = np.eye(3), np.array([0.0, 0.0, 800.0])
    for obj_id, info in dataset.models_info.items():
        pts, syms = dataset.model_points(obj_id), symmetry_transformations(info)
        pose_errors(R, t + 5.0, R, t, info, pts, K, syms)
        surface_errors(R[None], (t + 5.0)[None], R[None], t[None], pts, info, K[None], syms)


def main() -> int:
    """On the demo objects (symmetric and not), made in a temporary folder."""
    from grasp_eval_core.demo_dataset import make_demo_dataset

    with tempfile.TemporaryDirectory() as tmp:
        compile_metric_kernels(make_demo_dataset(Path(tmp), n_scenes=1, images_per_scene=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
