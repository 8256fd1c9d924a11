"""Optional, on real scans the project has neither parameters nor grasps for: grasps
synthesised for the whole ``ycb_extra`` folder (22 YCB objects outside YCB-V), both hands,
through the real commands (`plan-grasps`, then `validate-grasps` on the written file).

Needs ../shared/data/ycb_extra (skips otherwise). Prints the coverage (cells with a grasp)
and the share of the grasps that survive at least 75% of the 24-perturbation probe; asserts
that the planner does at least as well as the one before it (37 of 44 cells, 26 of them
at probe >= 75%) and that every written grasp succeeds at zero error. The CoACD parts are
cached in the checkout's .cache (a cold first run decomposes 22 scans: several minutes).
"""
from __future__ import annotations

import json
import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.shared_data
@pytest.mark.timeout(3600)  # cold: 22 scans through CoACD; measured 600 s and more beside another test process
def test_synthesis_covers_the_ycb_extra_scans(shared_data: Path, tmp_path: Path) -> None:
    folder = shared_data / "ycb_extra"
    if not (folder / "models" / "models_info.json").is_file():
        pytest.skip(f"optional: no BOP models at {folder / 'models'}")
    grasps = tmp_path / "ycb_extra.yaml"
    plan = subprocess.run([str(ROOT / "grasp-eval"), "plan-grasps", "--dataset", str(folder),
                           "--out", str(grasps)], capture_output=True, text=True, timeout=3600)
    assert plan.returncode == 0, plan.stderr[-3000:]
    text = grasps.read_text()
    cells = re.findall(r"^    (parallel|underactuated): (.*)$", text, flags=re.M)
    probes = [int(p) for p in re.findall(r"; probe (\d+)%", text)]
    found = [c for c in cells if "infeasible" not in c[1]]
    robust = sum(p >= 75 for p in probes)
    print(f"\nycb_extra: {len(found)} of {len(cells)} cells with a grasp, {robust} of them "
          f"({robust / max(1, len(found)):.0%}) surviving >= 75% of the probe")
    assert len(cells) == 44 and len(probes) == len(found)
    assert len(found) >= 37 and robust >= 26
    result = tmp_path / "validate.json"
    check = subprocess.run([str(ROOT / "grasp-eval"), "validate-grasps", "--dataset", str(folder),
                            "--grasps", str(grasps), "--no-margins", "--json", str(result),
                            "--jobs", "2"], capture_output=True, text=True, timeout=1800)
    assert check.returncode == 0, check.stderr[-3000:]
    rows = json.loads(result.read_text())
    assert sum(r["success"] for r in rows) == len(found)
