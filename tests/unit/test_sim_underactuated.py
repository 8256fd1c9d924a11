"""The underactuated hand adapts passively: one command, shape-dependent joint angles."""
from __future__ import annotations

import mujoco
import numpy as np
import pytest
import trimesh

from mujoco_grasp_sim.grasp_source import GraspSource
from mujoco_grasp_sim.trial import TrialRunner, TrialSettings
from grasp_eval_core.se3 import make_T

MESHES = {4: trimesh.creation.cylinder(radius=34.0, height=102.0, sections=48),  # soup-can-like
          3: trimesh.creation.box([49.5, 94.0, 176.0])}  # sugar-box-like


def closed_angles(obj_id: int, tmp_path) -> dict[str, float]:
    runner = TrialRunner(None, "underactuated", TrialSettings(meshes=MESHES, param_set="ycbv",
                                                              cache_dir=tmp_path))
    angles: dict[str, float] = {}

    def grab(stage, model, data):
        if stage == "stage2":
            for j in runner.scene(obj_id)[0].gripper.joints:
                jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j)
                angles[j] = float(data.qpos[model.jnt_qposadr[jid]])

    out = runner.run(GraspSource(runner).get(obj_id), np.eye(4), np.eye(4), stage_hook=grab)
    assert out.success and out.finger_contact
    return angles


def test_one_command_different_shapes_different_postures(tmp_path) -> None:
    can, box = closed_angles(4, tmp_path), closed_angles(3, tmp_path)
    prox_open = np.radians(-20.0)  # the open stop (grippers/underactuated_hand.yaml)
    ratios = {}
    for name, angles in (("can", can), ("box", box)):
        for finger in ("thumb", "finger_a", "finger_b"):
            p, d = angles[f"{finger}_proximal_hinge"], angles[f"{finger}_distal_hinge"]
            assert d > 0.1, (name, finger, d)  # every finger flexed under the one command
            ratios[name, finger] = (p - prox_open) / d
    # The proximal/distal split is set by the object's shape, not by a fixed coupling.
    rel = [abs(ratios["can", f] - ratios["box", f]) / max(ratios["can", f], ratios["box", f], 1e-6)
           for f in ("thumb", "finger_a", "finger_b")]
    assert max(rel) > 0.25, (ratios, can, box)
    joint_diff = max(abs(can[j] - box[j]) for j in can)
    assert joint_diff > np.radians(5.0)
