"""`run` on a BOP dataset the project has neither physical parameters nor hand-made grasps
for: a copy of the tiny demo dataset under another name. Every object gets the documented
default parameters, its most stable resting pose and a grasp synthesised from its mesh,
planned once before the graph starts; the report says so."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

from graph_run import make_tiny, run_cmd
from grasp_eval_core.trials import read_trials

pytestmark = pytest.mark.ros


def test_run_on_a_dataset_without_parameters_or_grasps_uses_synthesised_ones(tmp_path: Path) -> None:
    tiny = make_tiny(tmp_path / "tiny")
    # Another dataset name: no objects/<name>.yaml, no reference_grasps/<name>.yaml.
    shapes = tmp_path / "data" / "mylab"
    shutil.copytree(tiny["dataset"], shapes)
    lines = tiny["results"].read_text().splitlines()
    obj = int(lines[1].split(",")[2])  # one object keeps planning to one mesh and gripper
    results = tmp_path / "noisy_mylab-test.csv"
    results.write_text("\n".join([lines[0]] + [l for l in lines[1:] if int(l.split(",")[2]) == obj]) + "\n")
    n = sum(1 for _ in results.read_text().splitlines()) - 1
    env = {**os.environ, "GRASP_EVAL_CACHE": str(tmp_path / "cache")}  # planned afresh here
    cmd = run_cmd({"dataset": shapes, "results": results, "bags": tmp_path / "bags"}, "m1",
                  "--gripper", "parallel", "--workers", "1")
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "no physical parameters" in out.stderr and "object_defaults.yaml" in out.stderr
    assert "using grasps synthesised from the mesh" in out.stderr
    run_dir = tmp_path / "bags" / "m1"
    rows = read_trials(run_dir / "trials.csv")
    assert len(rows) == n and {r.obj_id for r in rows} == {obj}
    assert all(r.dataset == "mylab" and r.success is not None for r in rows)
    info = json.loads((run_dir / "run.json").read_text())
    assert info["reference_grasps"][f"{obj} parallel"] == "synthesised"
    tables = (run_dir / "report" / "tables.md").read_text()
    assert f"| mylab | {obj} | parallel | synthesised |" in tables
    # The grasp was planned once, before the graph: the worker read it from the cache.
    assert list((tmp_path / "cache" / "grasps").glob("*"))
