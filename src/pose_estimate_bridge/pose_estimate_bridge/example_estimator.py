"""An example live estimator: how to plug a pose estimator into grasp_eval's live mode.

A live estimator is any ROS 2 node that, for each camera frame the bridge plays, publishes a
``geometry_msgs/PoseStamped`` of one object on its own topic, the way DOPE does:

* header.stamp    = the stamp of the frame it looked at (copy it from the CameraInfo/Image),
* header.frame_id = the camera frame (copy it from the CameraInfo/Image),
* pose            = camera-from-model, metres, ROS quaternion order.

The bridge is told which topic carries which object: ``estimate_topics:="['/dope/pose_soup=4']"``
(``./grasp-eval run --live --estimate-topic /dope/pose_soup=4``).

This example cheats: instead of looking at the image it reads the dataset's ground truth
and adds noise. To know which dataset image a CameraInfo belongs to (CameraInfo stays
standard: it carries no scene/image ids), it rebuilds the bridge's frame schedule:
the same frame list (``--frames``, ``--max-frames``, as given to the bridge) and ``--fps``;
the first CameraInfo it sees is taken as frame 0 (its stamp fixes the schedule's start),
frame k is then the one stamped ``start + k / fps``. So start it before the bridge begins
playing (the bridge's ``min_camera_subscribers`` parameter makes the bridge wait for it).
A frame whose intrinsics differ from the dataset's for that image means the schedule was
joined late: it is reported and skipped, never answered with a wrong GT.

Run:
  python -m pose_estimate_bridge.example_estimator --dataset DIR --topic /dope/pose_soup \
      --obj-id 4 [--noise-mm 5] [--noise-deg 2] [--drop 0.1] [--seed 0] [--fps 2]

``--inject-bad N`` also publishes, on each of the first N frames that show the object, three
estimates the bridge must reject: one with a stamp no frame has, one with a NaN position,
and one duplicate of the good estimate (for tests of the rejection counters).
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import CameraInfo

from grasp_eval_core.bop import BopDataset
from grasp_eval_core.errors import InputError
from .live import NS, FramePlayer, ScheduleFollower, frame_list, parse_estimate_topics, stamp_ns, stamp_parts
from grasp_eval_ros.messages import T_to_pose
from grasp_eval_ros.runtime import run_node
from grasp_eval_ros.topics import TOPIC_CAMERA_INFO
from grasp_eval_core.se3 import MM, make_T



def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="python -m pose_estimate_bridge.example_estimator",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--dataset", type=Path, required=True, help="BOP dataset the bridge plays")
    ap.add_argument("--topic", help="PoseStamped topic to publish, e.g. /dope/pose_soup")
    ap.add_argument("--obj-id", type=int, help="BOP object id this topic estimates")
    ap.add_argument("--object", action="append", default=[], metavar="TOPIC=OBJ_ID",
                    help="estimate several objects, one topic each (repeatable)")
    ap.add_argument("--profile", default=None,
                    help="error statistics of a synthetic estimator (grasp_eval_core.synthetic: "
                         "refinedpose, densepose, keypointpose) instead of --noise-mm/--noise-deg")
    ap.add_argument("--fps", type=float, default=2.0, help="the bridge's fps (default 2)")
    ap.add_argument("--frames", choices=("all", "targets"), default="all",
                    help="the bridge's frame list (default all)")
    ap.add_argument("--max-frames", type=int, default=0, help="the bridge's max_frames (default 0: all)")
    ap.add_argument("--noise-mm", type=float, default=5.0, help="translation noise, std per axis (mm)")
    ap.add_argument("--noise-deg", type=float, default=0.0, help="rotation noise, std of the angle (deg)")
    ap.add_argument("--drop", type=float, default=0.0, help="probability of publishing nothing for a frame")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--inject-bad", type=int, default=0, metavar="N",
                    help="on the first N frames with the object, also publish a wrong stamp, a NaN "
                         "pose and a duplicate")
    ap.add_argument("--idle-exit-s", type=float, default=30.0,
                    help="exit when no CameraInfo came for this long after the first one (default 30)")
    return ap.parse_args(argv)


class ExampleEstimator(Node):
    """Answers each CameraInfo with the noisy GT pose of one object."""

    def __init__(self, args: argparse.Namespace) -> None:
        super().__init__("example_estimator")
        self.args = args
        self.dataset = BopDataset(args.dataset)
        specs = list(args.object) + ([f"{args.topic}={args.obj_id}"] if args.topic else [])
        if not specs:
            raise InputError("give --topic and --obj-id, or --object TOPIC=OBJ_ID")
        self.topics = parse_estimate_topics(specs, self.dataset)
        self.profile = None
        if args.profile:
            from grasp_eval_core.synthetic import DEMO_PROFILES

            by_name = {p.name: p for p in DEMO_PROFILES}
            if args.profile not in by_name:
                raise InputError(f"unknown --profile {args.profile!r} (known: {', '.join(by_name)})")
            self.profile = by_name[args.profile]
        self.schedule = ScheduleFollower(
            FramePlayer(frame_list(self.dataset, args.frames, args.max_frames), args.fps), args.idle_exit_s)
        self.rng = np.random.default_rng(args.seed)
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
        self.pubs = {obj: self.create_publisher(PoseStamped, topic, qos) for topic, obj in self.topics}
        self.pub = next(iter(self.pubs.values()))
        self.create_subscription(
            CameraInfo, TOPIC_CAMERA_INFO, self._on_camera_info,
            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST))
        self.injected = 0
        self.published = 0

    @property
    def finished(self) -> bool:
        """The schedule's last frame was answered, or the camera went quiet."""
        return self.schedule.finished

    def _on_camera_info(self, info: CameraInfo) -> None:
        stamp = stamp_ns(info.header.stamp.sec, info.header.stamp.nanosec)
        frame = self.schedule.on_stamp(stamp)  # the first frame seen is frame 0 (see module doc)
        if frame is None:
            self.get_logger().warning(f"CameraInfo stamp {stamp} is not on the schedule "
                                      f"(--fps/--frames differ from the bridge's?)")
            return
        K = self.dataset.camera(frame.scene_id, frame.im_id).K
        if not np.allclose(np.asarray(info.k).reshape(3, 3), K):
            self.get_logger().error(f"frame {frame.index}: intrinsics differ from scene "
                                    f"{frame.scene_id} image {frame.im_id}: schedule joined late; skipped")
            return
        for obj_id, pub in self.pubs.items():
            insts = [g for g in self.dataset.gt(frame.scene_id, frame.im_id) if g.obj_id == obj_id]
            if not insts or self.rng.random() < self.args.drop:
                continue  # object not in view (a detector finds nothing) or dropped on purpose
            msgs = [self._pose_msg(info, self._noisy(gt.R, gt.t_mm)) for gt in insts]
            for msg in msgs:
                pub.publish(msg)
            self.published += len(msgs)
            if self.injected < self.args.inject_bad:
                self._inject_bad(pub, msgs[0])
                self.injected += 1

    def _noisy(self, R: np.ndarray, t_mm: np.ndarray) -> np.ndarray:
        """The GT pose with this estimator's error (metres out)."""
        if self.profile is not None:
            from grasp_eval_core.synthetic import perturb

            R, t = perturb(self.rng, R, t_mm, self.profile)
            return make_T(R, t * MM)
        t = (t_mm + self.rng.normal(0.0, self.args.noise_mm, 3)) * MM
        if self.args.noise_deg > 0:
            axis = self.rng.normal(size=3)
            angle = math.radians(self.rng.normal(0.0, self.args.noise_deg))
            R = Rotation.from_rotvec(axis / np.linalg.norm(axis) * angle).as_matrix() @ R
        return make_T(R, t)

    def _pose_msg(self, info: CameraInfo, T: np.ndarray) -> PoseStamped:
        msg = PoseStamped()
        msg.header = info.header          # the frame's stamp and camera frame: how to pair it
        msg.pose = T_to_pose(T)
        return msg

    def _inject_bad(self, pub, good: PoseStamped) -> None:
        wrong_stamp = PoseStamped()
        wrong_stamp.header.frame_id, wrong_stamp.pose = good.header.frame_id, good.pose
        half_way = round(NS / (2 * self.schedule.player.fps))   # between two frames: no frame has it
        wrong_stamp.header.stamp.sec, wrong_stamp.header.stamp.nanosec = stamp_parts(
            stamp_ns(good.header.stamp.sec, good.header.stamp.nanosec) + half_way)
        nan_pose = PoseStamped()
        nan_pose.header = good.header
        nan_pose.pose.position.x, nan_pose.pose.orientation.w = math.nan, 1.0
        for msg in (wrong_stamp, nan_pose, good):   # `good` again: a duplicate
            pub.publish(msg)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)

    def finish(node: ExampleEstimator, _spin: object) -> None:
        for pub in node.pubs.values():
            pub.wait_for_all_acked(rclpy.duration.Duration(seconds=5))
        node.get_logger().info(f"published {node.published} estimates ({node.injected} frames with "
                               "injected bad ones)")

    return run_node(lambda: ExampleEstimator(args), "example_estimator", [],
                    done=lambda node: node.finished, on_done=finish)


if __name__ == "__main__":
    sys.exit(main())
