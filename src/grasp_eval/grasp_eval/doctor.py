"""``grasp-eval doctor``: versions of the stack and a real ROS 2 round trip.

The round trip is between two processes on this machine: this one publishes a
`PoseEstimate` on a private topic, a child process (``python -m grasp_eval.doctor --echo``)
echoes it back, and every field must come back unchanged.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
import uuid
from importlib import metadata

PING = "/grasp_eval/doctor/ping_{}"
PONG = "/grasp_eval/doctor/pong_{}"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--timeout", type=float, default=20.0,
                        help="seconds to wait for the round trip (default 20)")
    parser.add_argument("--echo", metavar="TOKEN", help=argparse.SUPPRESS)


def _version(dist: str) -> str:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "not installed"


def _mujoco_version() -> str:
    import mujoco_grasp_sim  # noqa: F401  (chooses a GL backend that exists before mujoco loads)
    import mujoco

    missing = os.environ.get("GRASP_EVAL_GL_MISSING")
    return mujoco.__version__ + (f" (offscreen rendering off: {missing})" if missing else " (EGL rendering)")


def _msgs_version() -> str:
    from ament_index_python.packages import get_package_share_directory
    import xml.etree.ElementTree as ET

    share = get_package_share_directory("grasp_eval_msgs")
    return ET.parse(os.path.join(share, "package.xml")).getroot().findtext("version") or "?"


def _sample_estimate(token: str):
    from grasp_eval_core.study import GRIPPERS
    from grasp_eval_msgs.msg import PoseEstimate

    msg = PoseEstimate()
    msg.header.frame_id = "camera"
    msg.header.stamp.sec, msg.header.stamp.nanosec = 1_700_000_000, 123_456_789
    msg.run_id, msg.pose_pair_id, msg.seq = token, "doctor/ycbv/48/1/5/0", 7
    msg.grippers = list(GRIPPERS)
    msg.estimator, msg.dataset = "doctor", "ycbv"
    msg.scene_id, msg.im_id, msg.obj_id, msg.gt_id = 48, 1, 5, 0
    msg.score, msg.visib_fract = 0.875, 0.5
    msg.camera_k = [1066.778, 0.0, 312.9869, 0.0, 1067.487, 241.3109, 0.0, 0.0, 1.0]
    msg.estimate.position.x, msg.estimate.position.z = 0.012, 0.75
    msg.estimate.orientation.z, msg.estimate.orientation.w = 0.6, 0.8
    msg.ground_truth.position.z = 0.7
    return msg


def _echo(token: str) -> int:
    """Child process: echo PoseEstimates from the ping topic to the pong topic, once."""
    import rclpy
    from grasp_eval_msgs.msg import PoseEstimate
    from grasp_eval_ros.topics import QOS_RELIABLE

    rclpy.init()
    node = rclpy.create_node(f"grasp_eval_doctor_echo_{token}")
    pub = node.create_publisher(PoseEstimate, PONG.format(token), QOS_RELIABLE)
    done = []

    def on_ping(msg: PoseEstimate) -> None:
        pub.publish(msg)
        done.append(True)

    node.create_subscription(PoseEstimate, PING.format(token), on_ping, QOS_RELIABLE)
    deadline = time.monotonic() + 60
    while not done and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
    pub.wait_for_all_acked()
    node.destroy_node()
    rclpy.shutdown()
    return 0 if done else 1


def _round_trip(timeout: float) -> tuple[bool, str]:
    from grasp_eval_msgs.msg import PoseEstimate
    from grasp_eval_ros.runtime import node_session, wait_until
    from grasp_eval_ros.topics import QOS_RELIABLE

    token = uuid.uuid4().hex[:8]
    child = subprocess.Popen([sys.executable, "-m", "grasp_eval.doctor", "--echo", token])
    got: list[PoseEstimate] = []
    t0 = time.monotonic()
    try:
        with node_session(f"grasp_eval_doctor_{token}") as (node, spin):
            pub = node.create_publisher(PoseEstimate, PING.format(token), QOS_RELIABLE)
            node.create_subscription(PoseEstimate, PONG.format(token), got.append, QOS_RELIABLE)
            if not wait_until(lambda: pub.get_subscription_count() > 0
                              and node.count_publishers(PONG.format(token)) > 0, timeout, spin):
                return False, "the echo process never matched (is DDS discovery blocked?)"
            sent = _sample_estimate(token)
            pub.publish(sent)
            if not wait_until(lambda: bool(got), timeout, spin):
                return False, "published, but no reply within the timeout"
            if got[0] != sent:
                return False, f"reply differs from what was sent: {got[0]} != {sent}"
            return True, f"PoseEstimate round trip between two processes in {time.monotonic() - t0:.2f} s"
    finally:
        try:
            child.wait(timeout=10)
        except subprocess.TimeoutExpired:
            child.kill()


def run(args: argparse.Namespace) -> int:
    if args.echo:
        return _echo(args.echo)
    ok = True
    try:
        import rclpy.utilities

        rows = [
            ("python", sys.version.split()[0]),
            ("rclpy", _version("ros-rclpy")),
            ("RMW", rclpy.utilities.get_rmw_implementation_identifier()),
            ("ROS_DOMAIN_ID", os.environ.get("ROS_DOMAIN_ID", "0 (default)")),
            ("discovery range", os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET (default!)")),
            ("mujoco", _mujoco_version()),
            ("grasp_eval_msgs", _msgs_version()),
        ]
    except Exception as exc:  # the point of doctor: say what is broken, in one line
        print(f"doctor: the ROS 2 stack does not import: {exc!r}", file=sys.stderr)
        return 1
    for key, value in rows:
        print(f"{key:>16}: {value}")
    try:
        ok, detail = _round_trip(args.timeout)
    except Exception as exc:
        ok, detail = False, f"round trip raised {exc!r}"
    print(f"{'round trip':>16}: {'ok' if ok else 'FAILED'} - {detail}")
    return 0 if ok else 1


if __name__ == "__main__":  # the echo child
    _p = argparse.ArgumentParser()
    add_arguments(_p)
    sys.exit(run(_p.parse_args()))
