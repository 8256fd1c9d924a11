"""Grasp plans: reference grasps and the estimate's deviation applied to them (paper eqs. 1-4).

Frames: {W} the camera (the dataset's shared world of one image), {O} the object model,
{S} the sim world, {H} the hand (origin at the flange, +z the approach direction, fingers
closing along y). C = S-from-O is the object's canonical resting pose in the sim.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from grasp_eval_core.errors import InputError
from grasp_eval_core.se3 import inv_T, make_T, rigid

from . import config


@dataclass(frozen=True)
class ReferenceGrasp:
    """A hand-crafted grasp of one object by one gripper, at zero pose error."""

    obj_id: int
    gripper: str
    T_obj_hand: np.ndarray  # O-from-H: hand base pose in the object's model frame
    standoff: float  # m, pre-grasp distance back along the approach direction
    close_ctrl: float | None  # actuator command for Stage II (None: the gripper's default)
    lift: float  # m, Stage III lift along the sim world's +z
    # Why no grasp exists for this (object, gripper), when the geometry rules one out (the
    # paper: the egg box with the parallel gripper). Its trials fail without simulating.
    infeasible: str | None = None
    # The placement (m, hand frame: y along the closing axis, z along the approach) adopted
    # from the held-out calibration and already in T_obj_hand; the calibration starts from
    # the grasp as designed, without it, so no fold is scored on a choice its data made.
    calibrated_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def hand_in_sim(self, C: np.ndarray) -> np.ndarray:
        """T_hand_ref = C @ O-from-H: the reference grasp's hand pose in the sim world."""
        return C @ self.T_obj_hand


def hand_frame(approach: Any, closing: Any) -> np.ndarray:
    """Rotation whose z is the approach direction and y the finger closing axis."""
    z = np.asarray(approach, dtype=float)
    z = z / np.linalg.norm(z)
    y = np.asarray(closing, dtype=float)
    y = y - z * (y @ z)  # tolerate a slightly non-orthogonal closing axis
    if np.linalg.norm(y) < 1e-6:
        raise ValueError("closing axis parallel to the approach direction")
    y /= np.linalg.norm(y)
    return np.column_stack([np.cross(y, z), y, z])


def _metres3(g: dict[str, Any], key: str) -> np.ndarray:
    """Entry ``key``, 3 finite numbers in mm, in metres (ValueError otherwise)."""
    v = np.asarray(g[key], dtype=float) / 1000.0
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ValueError(f"{key} must be 3 finite numbers")
    return v


def grasp_from_entry(g: dict[str, Any], obj_id: int, gripper: str, tcp_offset: float) -> ReferenceGrasp:
    """A ReferenceGrasp from one reference_grasps/*.yaml entry (keys checked by the caller);
    KeyError/TypeError/ValueError on a bad entry."""
    R = hand_frame(g["approach"], g["closing"])
    tcp = _metres3(g, "tcp_mm")
    offset = float(g.get("tcp_offset_m", tcp_offset))
    calibrated = _metres3(g, "calibrated_offset_mm") if "calibrated_offset_mm" in g else np.zeros(3)
    return ReferenceGrasp(
        obj_id=int(obj_id), gripper=gripper, T_obj_hand=make_T(R, tcp - offset * R[:, 2]),
        standoff=float(g["standoff_mm"]) / 1000.0,
        close_ctrl=None if g.get("close") is None else float(g["close"]),
        lift=float(g["lift_mm"]) / 1000.0, calibrated_offset=tuple(calibrated.tolist()))


def load_reference_grasps(dataset: str, tcp_offsets: dict[str, float],
                          path: Path | None = None) -> dict[tuple[int, str], ReferenceGrasp]:
    """All hand-made reference grasps of a dataset (reference_grasps/<dataset>.yaml, or the
    file ``path``, e.g. one written by plan-grasps); none for a dataset without a file.

    Each entry gives the grasp centre (between the fingers, mm, model frame), the approach
    direction and the closing axis (model frame); the hand base then sits ``tcp_offset``
    back along the approach from the grasp centre. An entry ``{infeasible: reason}`` says
    that the gripper cannot grasp the object at all (documented, no grasp keys).
    """
    if path is None:
        try:
            path = config.dataset_file("reference_grasps", dataset)
        except InputError:
            return {}  # no hand-made grasps for this dataset
    data = config.load_yaml(path)
    out: dict[tuple[int, str], ReferenceGrasp] = {}
    grasps = data.get("grasps") or {}
    if not isinstance(grasps, dict):
        raise InputError("grasps: expected a mapping of object ids", source=path)
    for key, per_gripper in grasps.items():
        try:
            obj_id = int(key)
        except (TypeError, ValueError):
            raise InputError(f"grasps: object id {key!r} is not an integer", source=path) from None
        if per_gripper is not None and not isinstance(per_gripper, dict):
            raise InputError(f"object {key}: expected a mapping of grippers", source=path)
        for gripper, g in (per_gripper or {}).items():
            if gripper not in config.GRIPPERS:
                raise InputError(f"object {key}: unknown gripper {gripper!r}", source=path)
            if gripper not in tcp_offsets:
                continue
            if isinstance(g, dict) and "infeasible" in g:
                reason = g["infeasible"]
                if not isinstance(reason, str) or not reason.strip() or len(g) != 1:
                    raise InputError(f"object {key}, gripper {gripper}: 'infeasible' takes one "
                                     "non-empty reason and no grasp keys beside it", source=path)
                out[(obj_id, gripper)] = ReferenceGrasp(
                    obj_id=obj_id, gripper=gripper, T_obj_hand=np.eye(4), standoff=0.0,
                    close_ctrl=None, lift=0.0, infeasible=reason.strip())
                continue
            config.check_keys(g, config.GRASP_KEYS, f"object {key}, gripper {gripper}", path)
            missing = [k for k in config.GRASP_REQUIRED_KEYS if k not in g]
            if missing:
                raise InputError(f"object {key}, gripper {gripper}: missing key "
                                 f"{', '.join(missing)}", source=path)
            try:
                out[(obj_id, gripper)] = grasp_from_entry(g, obj_id, gripper, tcp_offsets[gripper])
            except (KeyError, TypeError, ValueError) as exc:
                raise InputError(f"object {key}, gripper {gripper}: bad reference grasp ({exc})",
                                 source=path) from None
    return out


# --- the paper's equations 1-4 ----------------------------------------------------------

def delta_world(T_gt: np.ndarray, T_est: np.ndarray) -> np.ndarray:
    """Eq. 1: the estimate's deviation in the camera frame, T_est @ inv(T_gt).

    Both poses are taken as rigid motions (``se3.rigid``): a GT rotation that is orthonormal
    only to ~1e-2, as LM-O's are, is replaced by its nearest rotation, so the deviation is a
    rigid motion and the hand keeps its shape. Exact rotations pass unchanged. The metrics,
    by contrast, use the poses exactly as given (BOP's definitions).
    """
    return rigid(T_est) @ inv_T(rigid(T_gt))


def delta_object(T_gt: np.ndarray, T_est: np.ndarray) -> np.ndarray:
    """Eq. 2: the deviation in the GT object frame, inv(T_gt) @ delta_world @ T_gt."""
    T_gt = rigid(T_gt)
    return inv_T(T_gt) @ delta_world(T_gt, T_est) @ T_gt


def delta_sim(delta_obj: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Eq. 3: the deviation moved into the sim world through C = S-from-O."""
    return np.asarray(C, float) @ delta_obj @ inv_T(C)


def planned_hand_pose(T_gt: np.ndarray, T_est: np.ndarray, C: np.ndarray,
                      T_hand_ref: np.ndarray) -> np.ndarray:
    """Eq. 4: T_plan = delta_sim @ T_hand_ref."""
    return delta_sim(delta_object(T_gt, T_est), C) @ np.asarray(T_hand_ref, float)


@dataclass(frozen=True)
class GraspPlan:
    """The hand-base waypoints of one trial in the sim world (all passed through eq. 4)."""

    start: np.ndarray  # Stage 0: clear of everything, back along the approach
    pregrasp: np.ndarray  # Stage I, first target
    grasp: np.ndarray  # Stage I, second target (= T_plan)
    lift: np.ndarray  # Stage III target
    reference_grasp: np.ndarray  # T_hand_ref (zero error)


def back_off(T_hand: np.ndarray, distance: float) -> np.ndarray:
    """The hand pose moved ``distance`` back along its own approach axis (-z of {H})."""
    return T_hand @ make_T(np.eye(3), [0.0, 0.0, -distance])


def make_plan(ref: ReferenceGrasp, C: np.ndarray, T_gt: np.ndarray, T_est: np.ndarray,
              clearance: float) -> GraspPlan:
    """Reference waypoints, each mapped by the estimate's deviation (eq. 3) as in eq. 4."""
    d = delta_sim(delta_object(T_gt, T_est), C)
    hand_ref = ref.hand_in_sim(C)
    lift_ref = make_T(np.eye(3), [0.0, 0.0, ref.lift]) @ hand_ref
    return GraspPlan(start=d @ back_off(hand_ref, ref.standoff + clearance),
                     pregrasp=d @ back_off(hand_ref, ref.standoff), grasp=d @ hand_ref,
                     lift=d @ lift_ref, reference_grasp=hand_ref)
