"""Shared by the graph tests: a tiny dataset with a noisy results file, and helpers that
start `./grasp-eval run` and look at what it left behind."""
from __future__ import annotations

import subprocess
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from conftest import REPO_ROOT
from pose_estimate_bridge.bop import BopDataset
from pose_estimate_bridge.demo_dataset import make_demo_dataset

GRASP_EVAL = str(REPO_ROOT / "grasp-eval")


def make_tiny(root: Path) -> dict:
    """A one-scene demo dataset and a results file of one noisy estimator on it."""
    ds_dir = make_demo_dataset(root / "data", seed=3, n_scenes=1, images_per_scene=2)
    ds = BopDataset(ds_dir)
    rng = np.random.default_rng(1)
    lines = ["scene_id,im_id,obj_id,score,R,t,time"]
    pairs = 0
    for scene in ds.scene_ids():
        for im in ds.image_ids(scene):
            for gt in ds.gt(scene, im):
                if gt.visib_fract is not None and gt.visib_fract < 0.5:
                    continue
                R = Rotation.from_rotvec(rng.normal(0, 0.04, 3)).as_matrix() @ gt.R
                t = gt.t_mm + rng.normal(0, [3, 3, 15])
                lines.append(f"{scene},{im},{gt.obj_id},0.9,{' '.join(f'{v:.9f}' for v in R.ravel())},"
                             f"{' '.join(f'{v:.4f}' for v in t)},-1")
                pairs += 1
    results = root / "noisy_ycbv-test.csv"
    results.write_text("\n".join(lines) + "\n")
    return {"dataset": ds_dir, "results": results, "pairs": pairs, "bags": root / "bags"}


def run_cmd(tiny: dict, bag: str | None, *extra: str, bags: Path | None = None) -> list[str]:
    return [GRASP_EVAL, "run", "--dataset", str(tiny["dataset"]), "--results", str(tiny["results"]),
            *(["--bag", bag] if bag else []), "--bags-dir", str(bags or tiny["bags"]), "--quiet", *extra]


def exactly_once(rows: list, pairs: int, grippers: tuple[str, ...]) -> None:
    keys = [r.key() for r in rows]
    assert len(keys) == len(set(keys)), "a trial was written twice"
    assert len(rows) == pairs * len(grippers)
    for g in grippers:
        assert sum(r.gripper == g for r in rows) == pairs
    assert all(r.success is not None and r.te_mm is not None for r in rows)


def node_pids(run_dir: Path, node: str = "") -> list[int]:
    """Pids of the run's node processes (all of them, or the one named `node`)."""
    pattern = f"{run_dir}/params.yaml -r __node:={node}" if node else f"{run_dir}/params.yaml"
    out = subprocess.run(["pgrep", "-f", pattern], capture_output=True, text=True)
    return [int(p) for p in out.stdout.split()]


def run_pids(run_dir: Path) -> list[int]:
    """Every process of a run: its nodes and its recorder (which has no params file)."""
    out = subprocess.run(["pgrep", "-f", str(run_dir)], capture_output=True, text=True)
    return [int(p) for p in out.stdout.split()]


def wait_rows(csv: Path, n: int, proc: subprocess.Popen, timeout: float = 120) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if csv.exists() and len(csv.read_text().splitlines()) - 1 >= n:
            return
        assert proc.poll() is None, f"the run ended before {csv} had {n} rows"
        time.sleep(0.1)
    raise AssertionError(f"{csv} never reached {n} rows")
