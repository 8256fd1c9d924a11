"""The estimate's deviation moved into the sim world and applied to the reference grasp (eqs. 1-4)."""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from mujoco_grasp_sim.plan import (ReferenceGrasp, delta_object, delta_sim, delta_world,
                                   hand_frame, make_plan, planned_hand_pose)
from grasp_eval_core.se3 import inv_T, make_T

RNG = np.random.default_rng(7)


def random_T(scale: float = 1.0) -> np.ndarray:
    return make_T(Rotation.random(random_state=RNG.integers(1 << 30)).as_matrix(),
                  RNG.normal(size=3) * scale)


T_GT = make_T(Rotation.from_euler("xyz", [30, -50, 110], degrees=True).as_matrix(), [0.1, -0.05, 0.9])
# C: the object stands in the sim world turned 90 deg about z, lifted onto the table.
C = make_T(Rotation.from_euler("z", 90, degrees=True).as_matrix(), [0.2, 0.0, 0.05])
HAND_REF = make_T(hand_frame([0, 0, -1], [1, 0, 0]), [0.2, 0.0, 0.25])


def test_identity_estimate_gives_the_reference_grasp() -> None:
    plan = planned_hand_pose(T_GT, T_GT, C, HAND_REF)
    np.testing.assert_allclose(plan, HAND_REF, atol=1e-12)


def test_eq2_equals_inverse_gt_times_estimate() -> None:
    T_est = random_T(0.3)
    np.testing.assert_allclose(delta_object(T_GT, T_est), inv_T(T_GT) @ T_est, atol=1e-12)
    np.testing.assert_allclose(delta_world(T_GT, T_est), T_est @ inv_T(T_GT), atol=1e-12)


def test_translation_along_object_axis_moves_plan_along_that_axis_in_sim() -> None:
    # Estimate 2 cm off along the object's own x axis.
    T_est = T_GT @ make_T(np.eye(3), [0.02, 0.0, 0.0])
    plan = planned_hand_pose(T_GT, T_est, C, HAND_REF)
    np.testing.assert_allclose(plan[:3, :3], HAND_REF[:3, :3], atol=1e-12)
    # the object's x axis is the sim world's y axis (C turns it by 90 deg about z)
    np.testing.assert_allclose(plan[:3, 3] - HAND_REF[:3, 3], C[:3, :3] @ [0.02, 0, 0], atol=1e-12)
    np.testing.assert_allclose(plan[:3, 3] - HAND_REF[:3, 3], [0.0, 0.02, 0.0], atol=1e-12)


def test_rotation_about_object_axis_rotates_plan_about_object_origin() -> None:
    angle = np.radians(10.0)
    R_obj = Rotation.from_rotvec([0.0, 0.0, angle]).as_matrix()  # about the object's z
    T_est = T_GT @ make_T(R_obj, [0, 0, 0])
    plan = planned_hand_pose(T_GT, T_est, C, HAND_REF)
    # expected: rotate the reference hand about the object's z axis through its origin (in sim)
    axis_sim = C[:3, :3] @ [0, 0, 1]
    R_sim = Rotation.from_rotvec(axis_sim * angle).as_matrix()
    origin = C[:3, 3]
    np.testing.assert_allclose(plan[:3, 3], origin + R_sim @ (HAND_REF[:3, 3] - origin), atol=1e-12)
    np.testing.assert_allclose(plan[:3, :3], R_sim @ HAND_REF[:3, :3], atol=1e-12)
    # the hand's distance to the object's origin is unchanged by a rotation about it
    assert np.isclose(np.linalg.norm(plan[:3, 3] - origin), np.linalg.norm(HAND_REF[:3, 3] - origin))


def test_delta_independent_of_camera_pose() -> None:
    # The same object-frame error seen from two cameras yields the same plan.
    err = make_T(Rotation.from_euler("xy", [3, -4], degrees=True).as_matrix(), [0.01, -0.02, 0.005])
    plans = []
    for _ in range(2):
        T = random_T(1.0)
        plans.append(planned_hand_pose(T, T @ err, C, HAND_REF))
    np.testing.assert_allclose(plans[0], plans[1], atol=1e-10)
    np.testing.assert_allclose(delta_sim(err, C), C @ err @ inv_T(C), atol=1e-12)


def test_plan_waypoints_all_carry_the_delta() -> None:
    ref = ReferenceGrasp(obj_id=1, gripper="parallel", T_obj_hand=inv_T(C) @ HAND_REF,
                         standoff=0.06, close_ctrl=None, lift=0.1)
    T_est = T_GT @ make_T(np.eye(3), [0.0, 0.03, 0.0])
    plan = make_plan(ref, C, T_GT, T_est, clearance=0.1)
    shift = C[:3, :3] @ [0, 0.03, 0]
    ref_plan = make_plan(ref, C, T_GT, T_GT, clearance=0.1)
    for a, b in ((plan.start, ref_plan.start), (plan.pregrasp, ref_plan.pregrasp),
                 (plan.grasp, ref_plan.grasp), (plan.lift, ref_plan.lift)):
        np.testing.assert_allclose(a[:3, 3] - b[:3, 3], shift, atol=1e-12)
    # pre-grasp is back along the approach (hand +z points down here: pre-grasp is above)
    assert ref_plan.pregrasp[2, 3] > ref_plan.grasp[2, 3] + 0.059
    assert ref_plan.start[2, 3] > ref_plan.pregrasp[2, 3] + 0.099
    np.testing.assert_allclose(ref_plan.lift[:3, 3] - ref_plan.grasp[:3, 3], [0, 0, 0.1], atol=1e-12)


def test_hand_frame_axes() -> None:
    R = hand_frame([0, 0, -1], [1, 0, 0])
    np.testing.assert_allclose(R[:, 2], [0, 0, -1])
    np.testing.assert_allclose(R[:, 1], [1, 0, 0])
    assert np.isclose(np.linalg.det(R), 1.0)


def test_an_infeasible_cell_is_read_with_its_reason(tmp_path, monkeypatch) -> None:
    import pytest

    from mujoco_grasp_sim import config, plan
    from grasp_eval_core.errors import InputError

    path = tmp_path / "toy.yaml"
    monkeypatch.setattr(config, "dataset_file", lambda kind, dataset: path)
    path.write_text("grasps:\n  10:\n    parallel: {infeasible: 'wider than the stroke'}\n"
                    "    underactuated: {tcp_mm: [0, 0, 10], approach: [0, 0, -1], "
                    "closing: [1, 0, 0], standoff_mm: 60, lift_mm: 100}\n")
    refs = plan.load_reference_grasps("toy", {"parallel": 0.1, "underactuated": 0.085})
    assert refs[(10, "parallel")].infeasible == "wider than the stroke"
    assert refs[(10, "underactuated")].infeasible is None
    for bad in ("{infeasible: ''}", "{infeasible: 'x', tcp_mm: [0, 0, 0]}", "{infeasible: 3}"):
        path.write_text(f"grasps:\n  10:\n    parallel: {bad}\n")
        with pytest.raises(InputError, match="object 10, gripper parallel: 'infeasible'"):
            plan.load_reference_grasps("toy", {"parallel": 0.1})
