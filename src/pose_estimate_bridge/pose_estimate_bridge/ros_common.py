"""ROS-side conventions shared by every grasp_eval node: topic names, QoS, conversions.

The one place for them; node modules of all packages import from here. Importing this
module needs rclpy (its QoS classes, imported at the top) and the ROS message packages, so
pure cores never import it.
"""
from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Callable

import numpy as np
from geometry_msgs.msg import Pose
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from grasp_eval_core.se3 import T_from_pos_quat_xyzw, pos_quat_xyzw

# Topics of the graph (see DESIGN.md). Relative names would let a user remap by namespace,
# but fixed absolute names keep bags and the Foxglove layout unambiguous.
TOPIC_POSE_ESTIMATED = "/grasp_eval/pose/estimated"
TOPIC_POSE_GROUND_TRUTH = "/grasp_eval/pose/ground_truth"
TOPIC_ESTIMATES = "/grasp_eval/estimates"
TOPIC_TRIAL_RESULTS = "/grasp_eval/trial_results"
TOPIC_TRIAL_METRICS = "/grasp_eval/trial_metrics"
TOPIC_SUMMARY = "/grasp_eval/summary"
TOPIC_LEADERBOARD = "/grasp_eval/leaderboard"
# The metrics node acknowledges each trial it has recorded (row flushed) or counted as errored.
TOPIC_TRIALS_RECORDED = "/grasp_eval/trials_recorded"
TOPIC_WORKERS = "/grasp_eval/workers"
TOPIC_RUN_STATUS = "/grasp_eval/run_status"
TOPIC_CAMERA_INFO = "/grasp_eval/camera/camera_info"
TOPIC_IMAGE = "/grasp_eval/camera/image_raw"
TOPIC_MARKERS = "/grasp_eval/markers"
TOPIC_TF = "/tf"
TOPIC_TF_STATIC = "/tf_static"
TOPIC_RUN_INFO = "/grasp_eval/run_info"

# Trial traffic: reliable and never silently overwritten. Flow control (a bounded window of
# trials in flight) keeps the queues far below Fast DDS's resource limits. The metrics node's
# acknowledgements (/grasp_eval/trials_recorded, one per result) use it too.
QOS_RELIABLE = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                          history=HistoryPolicy.KEEP_LAST, durability=DurabilityPolicy.VOLATILE)
# Latest-state topics (summary, run status, /tf_static): a late subscriber gets the last one.
QOS_LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
# Visualisation streams: losing a frame is fine, blocking the simulator is not.
QOS_BEST_EFFORT = QoSProfile(depth=50, reliability=ReliabilityPolicy.BEST_EFFORT,
                             history=HistoryPolicy.KEEP_LAST)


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


@contextmanager
def node_session(name: str) -> Iterator[tuple[object, Callable[[float], None]]]:
    """rclpy up with one node in a single-threaded executor, for a short-lived tool (doctor,
    benchmark publishers); yields the node and ``spin(seconds)``, and tears both down."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    rclpy.init(args=[])
    node = rclpy.create_node(name)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        yield node, lambda dt: executor.spin_once(timeout_sec=dt)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def wait_until(predicate: Callable[[], bool], timeout_s: float, spin: Callable[[float], None]) -> bool:
    """Spin until `predicate()` holds or `timeout_s` passes; returns whether it held.

    Used to wait for publisher/subscription matching instead of sleeping a guessed time.
    """
    deadline = time.monotonic() + timeout_s
    while not predicate():
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            return False
        spin(min(0.05, remaining))
    return True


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


def run_node(make_node: Callable[[], object], name: str, argv: list[str] | None = None, *,
             done: Callable[[object], bool] = lambda node: False,
             on_done: Callable[[object], None] | None = None,
             on_interrupt: Callable[[object], None] | None = None) -> int:
    """The main loop shared by the graph's nodes (the demo_nodes_py shape, once).

    Bad input while the node sets up is one line on stderr and exit 2; the node spins until
    `done(node)` (exit 0, after `on_done`, e.g. waiting for acknowledgements) or until
    SIGINT/shutdown (exit 130, after `on_interrupt`).
    """
    import sys

    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    from grasp_eval_core.errors import InputError

    rclpy.init(args=argv)
    try:
        node = make_node()
    except InputError as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while rclpy.ok() and not done(node):
            try:
                executor.spin_once(timeout_sec=0.1)
            except Exception:  # noqa: BLE001 - see below
                # A signal's shutdown landing between the ok() check and the wait set makes
                # rclpy raise RCLError ("context is not valid"): that is the shutdown, too.
                if rclpy.ok():
                    raise
                raise ExternalShutdownException() from None
        if rclpy.ok() and on_done is not None:
            on_done(node)
        return 0 if rclpy.ok() else 130
    except (KeyboardInterrupt, ExternalShutdownException):
        if on_interrupt is not None:
            on_interrupt(node)
        return 130
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
