"""A simulator worker names each result by the ids of the estimate it ran: the pose pair id
as received, the trial id parsed from it (a malformed one is that trial's error, named). The
node runs in this process and its trial step is called directly: no DDS involved."""
from __future__ import annotations

import numpy as np
import pytest

from grasp_eval_core.trials import PosePair

K = np.array([[1066.8, 0.0, 312.99], [0.0, 1067.5, 241.31], [0.0, 0.0, 1.0]])


@pytest.fixture
def worker():
    import rclpy

    from mujoco_grasp_sim.node import SimWorkerNode

    rclpy.init(args=["worker", "--ros-args", "-p", "worker_name:=w0",
                     "-p", "grippers:=['parallel']"])
    node = SimWorkerNode()
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def estimate():
    from grasp_eval_ros.messages import pose_estimate_msg

    pair = PosePair("est", "ycbv", 48, 1, 2, 0, 0.9, 0.8, np.eye(3), [0.0, 0.0, 800.0],
                    np.eye(3), [2.0, 0.0, 805.0])
    return pose_estimate_msg(pair, K, run_id="r", seq=3, grippers=["parallel"])


def test_result_ids_come_from_the_estimate(worker) -> None:
    from grasp_eval_msgs.msg import GraspTrialResult

    # A gripper this worker does not run: an error, but named by its trial all the same.
    out = worker._run_trial(estimate(), "underactuated")
    assert (out.pose_pair_id, out.trial_id) == ("est/ycbv/48/1/2/0", "est/ycbv/48/1/2/0/underactuated")
    assert out.status == GraspTrialResult.STATUS_ERROR and "does not run gripper" in out.error
    assert out.pose_pair.pose_pair_id == out.pose_pair_id and out.seq == 3


def test_a_malformed_pose_pair_id_is_the_trials_error(worker) -> None:
    from grasp_eval_msgs.msg import GraspTrialResult

    msg = estimate()
    msg.pose_pair_id = "est/ycbv/48/1/2"  # a field short
    out = worker._run_trial(msg, "parallel")
    assert out.status == GraspTrialResult.STATUS_ERROR
    assert out.error.startswith("InputError: pose pair id 'est/ycbv/48/1/2': expected")
    assert out.pose_pair_id == "est/ycbv/48/1/2" and out.trial_id == ""  # echoed: the bridge's key
