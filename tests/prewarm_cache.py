"""Fills the caches the graph tests all need first: the demo objects' collision parts (the
simulator cache) and the metrics kernels compiled by numba (NUMBA_CACHE_DIR, shared by the
test processes), side by side. tests/conftest.py runs it once per test session before the
test processes start, and each of them starts from a copy of the simulator cache. (The
graph tests run with --no-margins; the margins are measured by test_demo, as `make demo`
does.)

Run: GRASP_EVAL_CACHE=DIR python tests/prewarm_cache.py
"""
from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path


def compile_metric_kernels(root: Path) -> None:
    """Every metric of a perturbed estimate of each demo object, one at a time and batched,
    as the metrics node and `grasp-eval metrics` compute them."""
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
    from grasp_eval_core.bop import BopDataset
    from grasp_eval_core.demo_dataset import make_demo_dataset
    from grasp_eval_core.study import GRIPPERS
    from mujoco_grasp_sim.readiness import check_can_simulate

    with tempfile.TemporaryDirectory() as tmp:
        root = make_demo_dataset(Path(tmp), n_scenes=1, images_per_scene=1)
        kernels = subprocess.Popen([sys.executable, __file__, "--kernels", str(root)])
        objects = sorted(BopDataset(root, models_only=True).models_info)
        check_can_simulate(root.name, objects, list(GRIPPERS), dataset_dir=root, jobs=2)
        return kernels.wait()


if __name__ == "__main__":
    if sys.argv[1:2] == ["--kernels"]:
        compile_metric_kernels(Path(sys.argv[2]))
        sys.exit(0)
    sys.exit(main())
