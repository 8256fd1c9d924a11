"""Test process: publishes N PoseEstimates (after the subscription matched), collects the
GraspTrialResult replies, and writes both as JSON for the test to compare."""
from __future__ import annotations

import json
import sys
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor

from grasp_eval_msgs.msg import GraspTrialResult, PoseEstimate
from grasp_eval_ros.messages import msg_to_dict
from grasp_eval_ros.runtime import wait_until
from grasp_eval_ros.topics import QOS_RELIABLE

ESTIMATES, RESULTS = "/test/estimates", "/test/trial_results"


def make_estimate(i: int) -> PoseEstimate:
    msg = PoseEstimate()
    msg.header.frame_id = "camera"
    msg.header.stamp.sec, msg.header.stamp.nanosec = 1000 + i, 1000 * i
    msg.run_id, msg.pose_pair_id, msg.seq = "roundtrip", f"est/ycbv/48/{i}/5/0", i
    msg.grippers = ["parallel", "underactuated"]
    msg.estimator, msg.dataset = "est", "ycbv"
    msg.scene_id, msg.im_id, msg.obj_id, msg.gt_id = 48, i, 5, 0
    msg.score, msg.visib_fract = 1.0 / (i + 1), 0.25 + i / 1000.0
    msg.camera_k = [1066.778, 0.0, 312.9869, 0.0, 1067.487, 241.3109, 0.0, 0.0, 1.0]
    msg.estimate.position.x, msg.estimate.position.z = 0.001 * i, 0.8
    msg.estimate.orientation.x, msg.estimate.orientation.w = 0.6, 0.8
    msg.ground_truth.position.z = 0.8 + 0.0001 * i
    return msg


def main() -> int:
    n, out = int(sys.argv[1]), sys.argv[2]
    rclpy.init()
    node = rclpy.create_node("test_estimate_publisher")
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    spin = lambda dt: ex.spin_once(timeout_sec=dt)  # noqa: E731
    results: list[GraspTrialResult] = []
    pub = node.create_publisher(PoseEstimate, ESTIMATES, QOS_RELIABLE)
    node.create_subscription(GraspTrialResult, RESULTS, results.append, QOS_RELIABLE)
    # Wait for the match both ways instead of sleeping.
    if not wait_until(lambda: pub.get_subscription_count() > 0
                      and node.count_publishers(RESULTS) > 0, 30, spin):
        print("no subscriber matched", file=sys.stderr)
        return 1
    sent = [make_estimate(i) for i in range(n)]
    for msg in sent:
        pub.publish(msg)
        spin(0.0)
    ok = wait_until(lambda: len(results) >= n, 60, spin)
    # Linger briefly so a duplicate, if any, would arrive and be counted.
    end = time.monotonic() + 0.5
    while time.monotonic() < end:
        spin(0.05)
    with open(out, "w") as f:
        json.dump({"sent": [msg_to_dict(m) for m in sent],
                   "results": [msg_to_dict(m) for m in results]}, f)
    node.destroy_node()
    rclpy.shutdown()
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
