"""Test process: replies to every PoseEstimate with one GraspTrialResult per gripper and
writes what it received as JSON."""
from __future__ import annotations

import json
import sys

import rclpy
from rclpy.executors import SingleThreadedExecutor

from grasp_eval_core.ids import PosePairId
from grasp_eval_msgs.msg import GraspTrialResult, PoseEstimate
from grasp_eval_ros.messages import msg_to_dict
from grasp_eval_ros.runtime import wait_until
from grasp_eval_ros.topics import QOS_RELIABLE

ESTIMATES, RESULTS = "/test/estimates", "/test/trial_results"


def main() -> int:
    n, out = int(sys.argv[1]), sys.argv[2]
    rclpy.init()
    node = rclpy.create_node("test_trial_responder")
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    received: list[PoseEstimate] = []
    pub = node.create_publisher(GraspTrialResult, RESULTS, QOS_RELIABLE)

    def on_estimate(msg: PoseEstimate) -> None:
        received.append(msg)
        reply = GraspTrialResult()
        reply.header.stamp = msg.header.stamp
        reply.header.frame_id = "sim_world"
        reply.run_id, reply.pose_pair_id, reply.seq = msg.run_id, msg.pose_pair_id, msg.seq
        reply.trial_id = str(PosePairId.parse(msg.pose_pair_id).trial(msg.grippers[0]))
        reply.worker, reply.estimator, reply.dataset = "responder", msg.estimator, msg.dataset
        reply.scene_id, reply.im_id, reply.obj_id, reply.gt_id = (
            msg.scene_id, msg.im_id, msg.obj_id, msg.gt_id)
        reply.gripper = msg.grippers[0]
        reply.status = GraspTrialResult.STATUS_OK
        reply.success = msg.seq % 2 == 0
        reply.fail_stage = "" if reply.success else "slipped_on_lift"
        reply.final_deviation = msg.estimate.position.x
        reply.planned_hand_pose = msg.estimate
        reply.final_object_pose = msg.ground_truth
        pub.publish(reply)

    spin = lambda dt: ex.spin_once(timeout_sec=dt)  # noqa: E731
    # The replies' way must be matched before the first estimate can come: the publisher
    # sends once it sees this subscription, and a reply sent before this publisher matched
    # the publisher's subscription would be lost (volatile).
    if not wait_until(lambda: pub.get_subscription_count() > 0, 30, spin):
        print("no subscriber for the replies matched", file=sys.stderr)
        return 1
    node.create_subscription(PoseEstimate, ESTIMATES, on_estimate, QOS_RELIABLE)
    ok = wait_until(lambda: len(received) >= n, 90, spin)
    pub.wait_for_all_acked()
    # Keep spinning until the publisher process has gone, so late duplicates would be seen.
    wait_until(lambda: node.count_publishers(ESTIMATES) == 0, 30, spin)
    with open(out, "w") as f:
        json.dump({"received": [msg_to_dict(m) for m in received]}, f)
    node.destroy_node()
    rclpy.shutdown()
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
