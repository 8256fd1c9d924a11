"""How far a reference grasp tolerates error: offsets and turns of the planned hand pose.

A margin along (or about) one hand axis is the largest error that still succeeds, found by
bisection between 0 (success, checked first) and a bound; it assumes success is monotonic
in the error along that one direction, which holds near a good grasp but not everywhere,
so it is a robustness indicator, not a guarantee.
"""
from __future__ import annotations

from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from grasp_eval_core.se3 import inv_T, make_T

AXES = ("x", "y", "z")


def estimate_for_hand_error(runner: Any, obj_id: int, offset_hand: Any = (0, 0, 0),
                            rotvec_hand: Any = (0, 0, 0), grasp: Any = None) -> tuple[np.ndarray, np.ndarray]:
    """(T_gt, T_est) whose plan is the reference grasp (``grasp``, default the runner's)
    moved by ``offset_hand`` (m, hand axes) and turned by ``rotvec_hand`` (rad, hand axes,
    about the grasp centre)."""
    scene, _ = runner.scene(obj_id)
    ref = runner.reference_grasp(obj_id) if grasp is None else grasp
    C = scene.obj.canonical_pose
    hand = ref.hand_in_sim(C)
    tcp = hand @ make_T(np.eye(3), [0.0, 0.0, scene.gripper.tcp_offset])
    R = Rotation.from_rotvec(np.asarray(rotvec_hand, float)).as_matrix()
    # delta_sim in the hand's grasp-centre frame: translate, then turn about the centre.
    delta_sim = tcp @ make_T(R, np.asarray(offset_hand, float)) @ inv_T(tcp)
    delta_obj = inv_T(C) @ delta_sim @ C
    return np.eye(4), delta_obj  # T_gt = identity: T_est = delta_obj (eq. 2)


def succeeds(runner: Any, obj_id: int, offset: Any = (0, 0, 0), rotvec: Any = (0, 0, 0)) -> bool:
    T_gt, T_est = estimate_for_hand_error(runner, obj_id, offset, rotvec)
    return bool(runner.run(obj_id, T_gt, T_est).success)


def bisect_margin(ok: Any, bound: float, iterations: int) -> float:
    """Largest x in [0, bound] with ok(x) (ok(0) assumed), by bisection; bound if ok(bound)."""
    if ok(bound):
        return bound
    lo, hi = 0.0, bound
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


def grasp_margins(runner: Any, obj_id: int, max_offset: float = 0.06,
                  max_angle: float = np.radians(45.0), iterations: int = 5) -> dict[str, float]:
    """Margins per hand axis and sign: offsets in m, rotations in rad."""
    out: dict[str, float] = {}
    for i, axis in enumerate(AXES):
        for sign in (1.0, -1.0):
            e = np.zeros(3)
            e[i] = sign
            tag = "+" if sign > 0 else "-"
            out[f"offset_{tag}{axis}_m"] = bisect_margin(
                lambda d: succeeds(runner, obj_id, offset=e * d), max_offset, iterations)
            out[f"turn_{tag}{axis}_rad"] = bisect_margin(
                lambda a: succeeds(runner, obj_id, rotvec=e * a), max_angle, iterations)
    return out
