"""Fills the caches the graph tests all need first: the demo objects' collision parts (the
simulator cache) and the metrics kernels compiled by numba (NUMBA_CACHE_DIR, shared by the
test processes; `make setup` compiles them already, so this only loads them), side by side. tests/conftest.py runs it once per test session before the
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
        from metrics_node.warmup import compile_metric_kernels
        compile_metric_kernels(Path(sys.argv[2]))
        sys.exit(0)
    sys.exit(main())
