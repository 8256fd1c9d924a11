"""`plan-grasps` then `validate-grasps`, as real processes, on two generated objects no grasp
exists for: a ring (the Franka Hand pinches its tube through the hole's side) and an
L-bracket, both hands, CoACD cold in a cache of the test's own. Every cell gets a grasp,
each with its 24-perturbation probe, and each succeeds at zero error when re-run from the
written file. ``--quick`` (the first success is kept: the search for the most robust one is
the optional ycb_extra test's and the unit tests')."""
from __future__ import annotations

import json
import os
import re
import subprocess
from pathlib import Path

from mujoco_grasp_sim.shapes import l_bracket, ring, write_bop_models

ROOT = Path(__file__).resolve().parents[2]


def grasp_eval(*args: str, env: dict[str, str]) -> subprocess.CompletedProcess:
    return subprocess.run([str(ROOT / "grasp-eval"), *args], capture_output=True, text=True,
                          timeout=900, env=env)


def test_plan_and_validate_a_ring_and_an_l_bracket_for_both_hands(tmp_path: Path) -> None:
    root = write_bop_models(tmp_path / "shapes", {1: ring(), 2: l_bracket()})
    env = {**os.environ, "GRASP_EVAL_CACHE": str(tmp_path / "cache")}
    grasps = tmp_path / "grasps.yaml"
    plan = grasp_eval("plan-grasps", "--dataset", str(root), "--out", str(grasps), "--jobs", "2", "--quick",
                      env=env)
    assert plan.returncode == 0, plan.stderr[-3000:]
    assert "convex parts (CoACD) in" in plan.stderr  # cold: its own cache
    assert "plan-grasps: 4/4 grasps found" in plan.stderr, plan.stderr[-3000:]
    # --quick reached the planning processes: one candidate probed per cell, the first success
    probed = re.findall(r"object (\d) (\w+): probe: \d+/24", plan.stderr)
    assert sorted(probed) == [("1", "parallel"), ("1", "underactuated"), ("2", "parallel"),
                              ("2", "underactuated")], plan.stderr[-3000:]
    text = grasps.read_text()
    assert "infeasible" not in text
    probes = [int(p) for p in re.findall(r"; probe (\d+)%", text)]
    assert len(probes) == 4 and all(0 <= p <= 100 for p in probes)
    # the summary counts the robust ones as the file's comments say
    robust = re.search(r"4/4 grasps found \((\d) of them survive >= 75% of the probe\)", plan.stderr)
    assert robust and int(robust.group(1)) == sum(p >= 75 for p in probes), plan.stderr[-3000:]
    result = tmp_path / "validate.json"
    check = grasp_eval("validate-grasps", "--dataset", str(root), "--grasps", str(grasps),
                       "--no-margins", "--json", str(result), env=env)
    assert check.returncode == 0, check.stderr[-3000:]
    rows = json.loads(result.read_text())
    assert sorted((r["obj_id"], r["gripper"]) for r in rows) == [
        (1, "parallel"), (1, "underactuated"), (2, "parallel"), (2, "underactuated")]
    assert all(r["success"] for r in rows), rows
