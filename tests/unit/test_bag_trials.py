"""The trials table rebuilt from a bag: a result whose estimate is not in the bag (recorder
started late or cut off) is reported from the pose pair the result carries."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from pose_estimate_bridge.ros_common import TOPIC_ESTIMATES, TOPIC_TRIAL_RESULTS
from grasp_eval_core.trials import TrialRow

K = np.array([[1066.8, 0.0, 312.99], [0.0, 1067.5, 241.31], [0.0, 0.0, 1.0]])


def pair(im_id: int) -> TrialRow:
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    return TrialRow(estimator="est", dataset="ycbv", scene_id=48, im_id=im_id, obj_id=2, gt_id=0,
                    gripper="", score=-1.5, visib_fract=0.75, gt_R=R, gt_t=[10.0, -20.0, 800.0],
                    est_R=R, est_t=[12.0, -19.0, 800.0 + im_id])


def write_bag(path: Path, estimates: list, results: list) -> None:
    from rclpy.serialization import serialize_message

    from grasp_eval.recorder import BagWriter

    writer = BagWriter(path)
    writer.add_topic(TOPIC_ESTIMATES, "grasp_eval_msgs/msg/PoseEstimate")
    writer.add_topic(TOPIC_TRIAL_RESULTS, "grasp_eval_msgs/msg/GraspTrialResult")
    t = 10**18
    for topic, msgs in ((TOPIC_ESTIMATES, estimates), (TOPIC_TRIAL_RESULTS, results)):
        for msg in msgs:
            t += 1
            writer.write(topic, serialize_message(msg), t)
    writer.close()


def result(estimate, gripper: str, success: bool, *, carry_pair: bool = True):
    from grasp_eval_msgs.msg import GraspTrialResult

    out = GraspTrialResult()
    out.run_id, out.pose_pair_id, out.seq = estimate.run_id, estimate.trial_id, estimate.seq
    out.trial_id, out.gripper = f"{estimate.trial_id}/{gripper}", gripper
    out.status, out.success = GraspTrialResult.STATUS_OK, success
    out.fail_stage = "" if success else "nothing_grasped"
    out.final_deviation = 0.002
    if carry_pair:
        out.pose_pair = estimate
    return out


def test_result_without_its_estimate_uses_its_own_pose_pair(tmp_path: Path) -> None:
    from grasp_eval.bag_trials import trials_from_bag
    from pose_estimate_bridge.messages import pose_estimate_msg

    est = [pose_estimate_msg(pair(i), K, run_id="r", seq=i, grippers=["parallel"]) for i in range(3)]
    # Only pair 1's estimate was recorded; pair 2's result carries no pose pair (nothing to
    # report it with).
    write_bag(tmp_path / "bag", [est[1]],
              [result(est[0], "parallel", True), result(est[1], "parallel", False),
               result(est[2], "parallel", True, carry_pair=False)])
    rows = trials_from_bag(tmp_path / "bag")
    assert [r.im_id for r in rows] == [0, 1]  # the run's order: by sequence number
    assert rows[0] == pair(0).with_outcome(gripper="parallel", success=True, fail_stage=None,
                                           final_dev_mm=rows[0].final_dev_mm)
    assert rows[0].final_dev_mm == 0.002 / 1e-3
    assert rows[1].success is False and rows[1].fail_stage == "nothing_grasped"
