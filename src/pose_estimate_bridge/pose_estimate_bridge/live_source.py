"""Live mode's pair source: ``LiveSource`` plays a BOP dataset as a camera and pairs the
live estimates it receives with the frames' GT (composed into the bridge, node.py).

The rules (pairing, rejection reasons, the counting ``estimates_received == paired +
rejected_total``, load behaviour) are the pure core's, in ``live.py``; this source only maps
ROS messages to its calls: it publishes the frames the ``FramePlayer`` schedules, hands
every received ``PoseStamped`` to ``LivePairing.receive`` and queues the pose pairs it
returns for the simulator workers.

Run: python -m pose_estimate_bridge.node --ros-args -p source:=live -p dataset:=DIR \
        -p estimate_topics:="['/dope/pose_soup=4']" -p fps:=2.0
"""
from __future__ import annotations

import math
import resource
import time
from typing import TYPE_CHECKING

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, Image

from grasp_eval_msgs.msg import RunStatus

from grasp_eval_core.errors import InputError
from grasp_eval_ros.params import declare
from grasp_eval_ros.topics import TOPIC_CAMERA_INFO, TOPIC_IMAGE

from .live import (DRAIN_BATCH, NS, Frame, FramePlayer, LiveEstimate, LivePairing, PairingOutcome,
                   RejectionLog, frame_list, parse_estimate_topics, stamp_ns, stamp_parts,
                   write_stats)
from .params import LiveSourceParams
from .sources import PairSource

if TYPE_CHECKING:
    from .node import BridgeNode


# Camera streams: reliable (so reliable and best-effort subscribers both match, as with
# a camera driver), a short history: an estimator that falls behind loses old frames.
QOS_CAMERA = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                        history=HistoryPolicy.KEEP_LAST)


def estimate_qos(name: str) -> QoSProfile:
    if name == "reliable":
        # KEEP_ALL, not KEEP_LAST: a KEEP_LAST reader acknowledges a sample and then
        # overwrites it if the callback has not taken it yet, so a burst is silently lost
        # (measured: 10 000 estimates at 40 k/s, depth 100: 85 % lost). A KEEP_ALL reader
        # holds what it has not handed over, within Fast DDS's resource limits, and stops
        # acknowledging when they are reached: the publisher keeps the rest and resends
        # (flow control), so nothing is lost and the bridge's memory stays bounded.
        return QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                          history=HistoryPolicy.KEEP_ALL)
    if name == "best_effort":
        return QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT,
                          history=HistoryPolicy.KEEP_LAST)
    raise InputError(f"estimate_qos must be 'reliable' or 'best_effort', got {name!r}",
                     source="estimate_qos")


class LiveSource(PairSource):
    """Live mode's pair source: plays the dataset as a camera, pairs live estimates.

    Its parameters are LiveSourceParams (params.py); the bridge's own (dataset, grippers,
    min_visib, window, ...) are BridgeParams.
    """

    def attach(self, bridge: "BridgeNode") -> None:
        self.bridge = bridge
        self.p = p = declare(bridge, LiveSourceParams)
        if bridge.dataset is None:
            raise InputError("live mode needs a BOP dataset to play (parameter dataset)",
                             source="dataset")
        self.dataset = bridge.dataset
        self.topics = parse_estimate_topics(list(p.estimate_topics), self.dataset)
        self.player = FramePlayer(frame_list(self.dataset, p.frames, p.max_frames), p.fps)
        self.pairing = LivePairing(self.dataset, self.player, late_after_s=p.late_after_s,
                                   min_visib=bridge.params.min_visib,
                                   frame_id=p.camera_frame if p.check_frame_id else None)
        self.rejection_log = RejectionLog()
        self.pub_camera_info = bridge.create_publisher(CameraInfo, TOPIC_CAMERA_INFO, QOS_CAMERA)
        self.pub_image = bridge.create_publisher(Image, TOPIC_IMAGE, QOS_CAMERA)
        qos = estimate_qos(p.estimate_qos)
        for topic, obj_id in self.topics:
            self._subscribe(topic, obj_id, qos)
        self.next_frame = 0
        self._play_after: float | None = None   # monotonic time playing may begin
        self._last_frame_at: float | None = None
        self._waiting_logged = -math.inf   # when "waiting for ..." was last logged
        self.closed = False
        self.first_estimate_ns = 0   # wall clock of the first and last estimate received
        self.last_estimate_ns = 0
        bridge.create_timer(1.0 / p.fps, self._play)
        bridge.get_logger().info(
            f"live: {len(self.player)} frames of {self.dataset.name} at {p.fps:g} fps; "
            f"estimates from {', '.join(f'{t} (object {o})' for t, o in self.topics)} "
            f"as estimator {p.estimator!r}")

    # -- the camera ------------------------------------------------------------------
    def _play(self) -> None:
        try:
            self._play_step()
        except Exception as exc:  # noqa: BLE001 - a frame failing must not end the run
            self.bridge.get_logger().error(f"live: frame {self.next_frame} not published: {exc!r}")
            self.next_frame += 1

    def _play_step(self) -> None:
        if not self.bridge.running or self.closed:
            return
        now = time.monotonic()
        if self.next_frame >= len(self.player):
            if now - (self._last_frame_at or now) >= self.p.grace_s:
                self._close_input()
            return
        waiting = self._waiting_for()
        if waiting:
            if now - self._waiting_logged >= 10.0:  # every 10 s, not every tick
                self.bridge.get_logger().info(f"live: not playing yet: waiting for {waiting}")
                self._waiting_logged = now
            return
        if self._play_after is None:
            self._play_after = now + self.p.start_delay_s
        if now < self._play_after:
            return
        now_ns = self.bridge.get_clock().now().nanoseconds
        if self.player.start_ns is None:
            self.player.start(now_ns)
        frame = self.player.frame(self.next_frame)
        self.next_frame += 1
        self._publish_frame(frame)
        self.pairing.mark_published(frame.index, now_ns)
        self._last_frame_at = now

    def _waiting_for(self) -> str:
        """What playing still waits for ("" = nothing): estimators and camera subscribers."""
        missing = []
        if self.p.wait_for_estimators:
            missing += [f"a publisher on {t}" for t, _ in self.topics
                        if self.bridge.count_publishers(t) < 1]
        subs = self.pub_camera_info.get_subscription_count()
        if subs < self.p.min_camera_subscribers:
            missing.append(f"{self.p.min_camera_subscribers} subscribers on {TOPIC_CAMERA_INFO} "
                           f"(have {subs})")
        return ", ".join(missing)

    def _publish_frame(self, frame: Frame) -> None:
        sec, nanosec = stamp_parts(frame.stamp_ns)
        image = None
        path = self.dataset.image_path(frame.scene_id, frame.im_id)
        if path is not None:
            image = self._image_msg(path)
        info = CameraInfo()
        info.header.stamp.sec, info.header.stamp.nanosec = sec, nanosec
        info.header.frame_id = self.p.camera_frame
        info.width, info.height = ((image.width, image.height) if image is not None
                                   else (self.p.image_width, self.p.image_height))
        K = np.asarray(self.dataset.camera(frame.scene_id, frame.im_id).K, dtype=float)
        info.k = [float(v) for v in K.reshape(9)]
        info.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
        info.p = [float(v) for v in np.hstack([K, np.zeros((3, 1))]).reshape(12)]
        info.distortion_model, info.d = "plumb_bob", [0.0] * 5  # BOP images are undistorted
        if image is not None:
            image.header = info.header
            self.pub_image.publish(image)
        self.pub_camera_info.publish(info)

    def _image_msg(self, path: Path) -> Image:
        from PIL import Image as PilImage  # only when the dataset has images

        with PilImage.open(path) as img:
            rgb = np.asarray(img.convert("RGB"))
        msg = Image()
        msg.height, msg.width = int(rgb.shape[0]), int(rgb.shape[1])
        msg.encoding, msg.is_bigendian, msg.step = "rgb8", 0, 3 * msg.width
        msg.data = rgb.tobytes()
        return msg

    def _close_input(self) -> None:
        self.closed = True
        self.bridge.close_input()
        for line in self.rejection_log.flush():
            self.bridge.get_logger().warning(f"live: {line}")
        s = self.pairing.stats()
        self.bridge.get_logger().info(
            f"live: input closed: {s['frames_published']} frames played, "
            f"{s['estimates_received']} estimates, {s['paired']} paired, "
            f"{s['rejected_total']} rejected {_nonzero(s['rejected'])}")
        if s["paired"] == 0:
            self.bridge.get_logger().warning(
                "live: no estimate was paired: is the estimator publishing PoseStamped on "
                f"{', '.join(t for t, _ in self.topics)}, stamped with the frames' stamps?")
        self._write_stats()

    # -- estimates -------------------------------------------------------------------
    def _subscribe(self, topic: str, obj_id: int, qos: QoSProfile) -> None:
        subs: list = []

        # Two positional parameters: rclpy passes the message info (reception time).
        def on_message(msg: PoseStamped, info: dict) -> None:
            self._on_live_estimate(msg, obj_id, topic, info)
            self._drain(subs[0], obj_id, topic)

        subs.append(self.bridge.create_subscription(PoseStamped, topic, on_message, qos))

    def _drain(self, sub, obj_id: int, topic: str) -> None:
        """Take up to DRAIN_BATCH more waiting estimates of `sub` in this callback.

        rclpy's executor takes one message per subscription per wait, and each wait
        costs about 0.3 ms here: a burst of 10 000 took 3-5 s. Taking what is waiting
        directly (the call the executor itself makes) made it 1.5-2 times faster
        (measured, grasp-eval bench live-burst); the batch is bounded, so the camera
        timer and the other callbacks still run between batches.
        """
        for _ in range(DRAIN_BATCH):
            try:
                with sub.handle:
                    taken = sub.handle.take_message(sub.msg_type, sub.raw)
            except Exception:  # noqa: BLE001 - InvalidHandle: being destroyed; stop
                return
            if taken is None:
                return
            self._on_live_estimate(taken[0], obj_id, topic, taken[1])

    def _on_live_estimate(self, msg: PoseStamped, obj_id: int, topic: str,
                          info: dict | None = None) -> None:
        # The core counts the message once and ends it paired (and queued) or under one
        # reason, whatever fails in between: estimates_received == paired + rejected_total.
        now_ns = time.time_ns()
        self.first_estimate_ns = self.first_estimate_ns or now_ns
        self.last_estimate_ns = now_ns
        outcome = self.pairing.receive(lambda: self._estimate(msg, obj_id), self._received_ns(info),
                                       refused=self._refusal(), accept=self._queue, source=topic)
        if not outcome.paired:
            # An error's detail names the topic already (it is the one in the stats file).
            self._log_rejection(outcome.reason, outcome.detail if outcome.reason == "error"
                                else f"{topic}: {outcome.detail}")
        self.bridge.rejected = self.pairing.rejected

    def _received_ns(self, info: dict | None) -> int:
        """When DDS received the message (the bridge's clock), else now.

        Lateness is the estimator's, counted at reception: a backlog in this node's own
        queue (after a burst) must not make estimates late.
        """
        now_ns = self.bridge.get_clock().now().nanoseconds
        rx = int((info or {}).get("received_timestamp") or 0)
        return rx if 0 < rx <= now_ns + NS else now_ns   # a clock from elsewhere: now

    def _refusal(self) -> tuple[str, str] | None:
        """The node's own reason to reject an estimate before pairing it, or None."""
        if self.closed:
            return ("late", "the live input is closed (all frames played "
                    f"and grace_s {self.p.grace_s:g} s passed)")
        backlog = self.bridge.dispatcher.total - self.bridge.dispatcher.completed
        if backlog >= self.p.max_pending:
            return ("overflow", f"{backlog} pose pairs wait for results "
                    f"(max_pending {self.p.max_pending})")
        return None

    def _estimate(self, msg: PoseStamped, obj_id: int) -> LiveEstimate:
        """The message as the core's LiveEstimate."""
        pos, q = msg.pose.position, msg.pose.orientation
        return LiveEstimate(obj_id=obj_id, position_m=(pos.x, pos.y, pos.z),
                            quat_xyzw=(q.x, q.y, q.z, q.w),
                            stamp_ns=stamp_ns(msg.header.stamp.sec, msg.header.stamp.nanosec),
                            estimator=self.p.estimator, frame_id=msg.header.frame_id)

    def _queue(self, outcome: PairingOutcome) -> None:
        """A pose pair: queue it for the simulator workers, stamped with its frame's stamp."""
        sec, nanosec = stamp_parts(outcome.frame.stamp_ns)
        K = self.dataset.camera(outcome.frame.scene_id, outcome.frame.im_id).K
        pid = self.bridge.add_pair(outcome.pose_pair, K, stamp=Time(sec=sec, nanosec=nanosec))
        self.bridge.messages[pid].header.frame_id = self.p.camera_frame

    def _log_rejection(self, reason: str, detail: str) -> None:
        line = self.rejection_log.note(reason, detail, time.monotonic())
        if line is not None:
            self.bridge.get_logger().warning(f"live: {line}")

    # -- the end ---------------------------------------------------------------------
    def progress(self) -> str:
        # Live progress in RunStatus.message: the total of pose pairs is not known ahead.
        s = self.pairing.stats()
        return (f"live: frame {s['frames_published']}/{s['frames_total']}, "
                f"{s['paired']} paired, {s['rejected_total']} rejected, "
                f"{self.bridge.dispatcher.in_flight} in flight")

    def _write_stats(self) -> None:
        if not self.p.stats_file:
            return
        stats = {**self.pairing.stats(), "run_id": self.bridge.run_id, "fps": self.p.fps,
                 "estimator": self.p.estimator, "dataset": self.dataset.name,
                 "topics": {t: o for t, o in self.topics},
                 "pose_pairs_done": self.bridge.dispatcher.completed,
                 "finished": self.bridge.state == RunStatus.STATE_DONE,
                 "first_estimate_at": self.first_estimate_ns / NS or None,
                 "last_estimate_at": self.last_estimate_ns / NS or None,
                 # Linux reports ru_maxrss in KiB: the bridge's peak resident memory so far.
                 "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}
        try:
            write_stats(self.p.stats_file, stats)
        except OSError as exc:
            self.bridge.get_logger().error(f"live: cannot write {self.p.stats_file}: {exc}")

    def close(self) -> None:
        # Every way out of the bridge's main loop passes here: the stats file holds the
        # final counters.
        self._write_stats()

def _nonzero(counts: dict[str, int]) -> str:
    items = [f"{r} {n}" for r, n in counts.items() if n]
    return f"({', '.join(items)})" if items else ""
