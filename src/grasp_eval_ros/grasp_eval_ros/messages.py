"""Conversions between ROS messages and the project's data, used by every node of the graph.

Poses travel in metres (SI on topics); the trials table keeps BOP's millimetres.
"""
from __future__ import annotations

import numpy as np
from geometry_msgs.msg import Pose, PoseStamped

from grasp_eval_msgs.msg import PoseEstimate

from grasp_eval_core.se3 import MM, T_from_pos_quat_xyzw, make_T, pos_quat_xyzw
from grasp_eval_core.trials import PosePair


def pose_to_T(pose: Pose) -> np.ndarray:
    """geometry_msgs/Pose (metres) -> 4x4 transform."""
    p, q = pose.position, pose.orientation
    return T_from_pos_quat_xyzw((p.x, p.y, p.z), (q.x, q.y, q.z, q.w))


def T_to_pose(T: np.ndarray) -> Pose:
    """4x4 transform (metres) -> geometry_msgs/Pose."""
    pos, quat = pos_quat_xyzw(T)
    msg = Pose()
    msg.position.x, msg.position.y, msg.position.z = (float(v) for v in pos)
    msg.orientation.x, msg.orientation.y, msg.orientation.z, msg.orientation.w = (
        float(v) for v in quat)
    return msg


def msg_to_dict(msg: object) -> object:
    """A ROS message as plain Python data (dicts, lists, floats), recursively.

    rosidl_runtime_py is not shipped as a wheel; this covers what grasp_eval needs
    (comparisons in tests, JSON dumps of bags).
    """
    if hasattr(msg, "get_fields_and_field_types"):
        return {name: msg_to_dict(getattr(msg, name)) for name in msg.get_fields_and_field_types()}
    if isinstance(msg, (list, tuple)):
        return [msg_to_dict(v) for v in msg]
    if isinstance(msg, np.ndarray):
        return msg.tolist()
    if isinstance(msg, (bytes, bytearray)):
        return list(msg)
    return msg



def pose_estimate_msg(row: PosePair, K: np.ndarray, *, run_id: str, seq: int,
                      grippers: list[str], frame_id: str = "camera") -> PoseEstimate:
    """The PoseEstimate of a pose pair (header stamp left to the caller)."""
    msg = PoseEstimate()
    msg.header.frame_id = frame_id
    msg.run_id, msg.pose_pair_id, msg.seq = run_id, str(row.id), seq
    msg.grippers = list(grippers)
    msg.estimator, msg.dataset = row.estimator, row.dataset
    msg.scene_id, msg.im_id, msg.obj_id, msg.gt_id = row.scene_id, row.im_id, row.obj_id, row.gt_id
    msg.score = np.nan if row.score is None else float(row.score)  # NaN: not given; may be < 0
    msg.visib_fract = -1.0 if row.visib_fract is None else float(row.visib_fract)
    msg.camera_k = [float(v) for v in np.asarray(K, dtype=float).reshape(9)]
    msg.estimate = T_to_pose(make_T(row.est_R, np.asarray(row.est_t) * MM))
    msg.ground_truth = T_to_pose(make_T(row.gt_R, np.asarray(row.gt_t) * MM))
    # As given, for the metrics: a non-orthonormal GT rotation survives the trip unchanged.
    msg.estimate_r_as_given = [float(v) for v in np.asarray(row.est_R, float).reshape(9)]
    msg.estimate_t_as_given_mm = [float(v) for v in np.asarray(row.est_t, float).reshape(3)]
    msg.ground_truth_r_as_given = [float(v) for v in np.asarray(row.gt_R, float).reshape(9)]
    msg.ground_truth_t_as_given_mm = [float(v) for v in np.asarray(row.gt_t, float).reshape(3)]
    return msg


def pose_pair_from_msg(msg: PoseEstimate) -> PosePair:
    """The pose pair carried by a PoseEstimate, back in the table's mm.

    The poses as the inputs gave them; from a message recorded before those fields existed
    (all zeros), the Pose fields.
    """
    est_R, est_t, gt_R, gt_t = (np.asarray(v, dtype=float) for v in (
        msg.estimate_r_as_given, msg.estimate_t_as_given_mm,
        msg.ground_truth_r_as_given, msg.ground_truth_t_as_given_mm))
    if not (est_R.any() and gt_R.any()):
        T_est, T_gt = pose_to_T(msg.estimate), pose_to_T(msg.ground_truth)
        est_R, est_t, gt_R, gt_t = T_est[:3, :3], T_est[:3, 3] / MM, T_gt[:3, :3], T_gt[:3, 3] / MM
    return PosePair(estimator=msg.estimator, dataset=msg.dataset, scene_id=int(msg.scene_id),
                    im_id=int(msg.im_id), obj_id=int(msg.obj_id), gt_id=int(msg.gt_id),
                    score=None if np.isnan(msg.score) else float(msg.score),
                    visib_fract=None if msg.visib_fract < 0 else float(msg.visib_fract),
                    gt_R=gt_R.reshape(3, 3), gt_t=gt_t, est_R=est_R.reshape(3, 3), est_t=est_t)


def camera_k_from_msg(msg: PoseEstimate) -> np.ndarray:
    return np.asarray(msg.camera_k, dtype=float).reshape(3, 3)


def pose_stamped(msg: PoseEstimate, which: str) -> PoseStamped:
    """`/grasp_eval/pose/estimated` or `.../ground_truth` of a PoseEstimate (same stamp)."""
    out = PoseStamped()
    out.header = msg.header
    out.pose = msg.estimate if which == "estimate" else msg.ground_truth
    return out
