"""Optional, on the real meshes: grasps synthesised for every LM-O object and the seven
YCB-V study objects, both grippers, succeed at zero error.

Needs ../shared/data (skips otherwise): the BOP LM-O folder (``lmo/models``) and the YCB-V
meshes (``ycbv_models/``, used as a ``models/`` folder). The objects' hand-made grasps are
ignored here (``plan-grasps --all`` does the same); their physical parameters and
canonical poses are used. Each chosen grasp is re-run at zero error in a fresh runner that
knows only the written file. The Franka Hand cannot grasp the LM-O egg box (the paper
leaves that cell empty; its hand-made cell is documented infeasible): the planner must not
find a grasp there either. A few minutes of CPU (the CoACD parts are cached in .cache).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from grasp_eval_core.bop import BopDataset
from grasp_eval_core.study import GRIPPERS
from mujoco_grasp_sim.commands.plan_grasps import write_grasps_yaml
from mujoco_grasp_sim.config import gripper_params
from mujoco_grasp_sim.plan import load_reference_grasps
from mujoco_grasp_sim.grasp_source import GraspSource, GraspSourceSettings
from mujoco_grasp_sim.trial import TrialRunner, TrialSettings

INFEASIBLE = {("lmo", 10, "parallel")}  # the egg box, 150 x 107 x 69 mm, lying flat


def _dataset(shared_data: Path, name: str, tmp_path: Path) -> BopDataset:
    if name == "lmo":
        root = shared_data / "lmo"
    else:
        root = tmp_path / "ycbv"
        root.mkdir()
        (root / "models").symlink_to(shared_data / "ycbv_models", target_is_directory=True)
    if not (root / "models" / "models_info.json").is_file():
        pytest.skip(f"optional: no BOP models at {root / 'models'}")
    return BopDataset(root, models_only=True)


@pytest.mark.shared_data
@pytest.mark.timeout(1800)  # cold CoACD beside another test process: LM-O parallel measured 636 s
@pytest.mark.parametrize("name", ["lmo", "ycbv"])
@pytest.mark.parametrize("gripper", GRIPPERS)
def test_synthesised_grasps_succeed_on_the_real_meshes(shared_data, name, gripper, tmp_path) -> None:
    dataset = _dataset(shared_data, name, tmp_path)
    objs = sorted(dataset.models_info)
    runner = TrialRunner(dataset, gripper, TrialSettings(param_set=name))
    # plan every object, hand-made grasp or not (as plan-grasps --all)
    results = [(GraspSource(runner).synthesise(o), False) for o in objs]
    missing = {(name, r.obj_id, gripper) for r, _ in results if r.entry is None}
    assert missing == {k for k in INFEASIBLE if k[0] == name and k[2] == gripper}, \
        [(r.obj_id, r.infeasible) for r, _ in results if r.entry is None]
    out = tmp_path / "planned.yaml"
    write_grasps_yaml(out, name, results)
    refs = load_reference_grasps(name, {gripper: float(gripper_params(gripper).tcp_offset_m)}, out)
    assert set(refs) == {(o, gripper) for o in objs}  # so they replace every hand-made one
    fresh = GraspSource(TrialRunner(dataset, gripper, TrialSettings(param_set=name)),
                        GraspSourceSettings(given=refs, plan_missing=False))
    pose = np.eye(4)
    pose[:3, 3] = [0.0, 0.0, 0.8]
    failed = []
    for obj in objs:
        if (name, obj, gripper) in INFEASIBLE:
            assert fresh.runner.run(fresh.get(obj), pose, pose).fail_stage == "infeasible_grasp"
            continue
        out_z = fresh.runner.run(fresh.get(obj), pose, pose)
        if not out_z.success:
            failed.append((obj, out_z.fail_stage))
    assert not failed, failed
