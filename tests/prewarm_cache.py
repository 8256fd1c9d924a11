"""Fills the cache the graph tests all need first: the demo objects' collision parts (the
simulator cache). tests/conftest.py runs it once per test session before the test processes
start, and each of them starts from a copy of it. (The metric kernels are compiled by
`make setup`, into NUMBA_CACHE_DIR, which the test processes share. The graph tests run
with --no-margins; the margins are measured by test_demo, as `make demo` does.)

Run: GRASP_EVAL_CACHE=DIR python tests/prewarm_cache.py
"""
from __future__ import annotations

import sys
import tempfile
from pathlib import Path


def main() -> int:
    from grasp_eval_core.bop import BopDataset
    from grasp_eval_core.demo_dataset import make_demo_dataset
    from grasp_eval_core.study import GRIPPERS
    from mujoco_grasp_sim.readiness import check_can_simulate

    with tempfile.TemporaryDirectory() as tmp:
        root = make_demo_dataset(Path(tmp), n_scenes=1, images_per_scene=1)
        objects = sorted(BopDataset(root, models_only=True).models_info)
        check_can_simulate(root.name, objects, list(GRIPPERS), dataset_dir=root, jobs=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
