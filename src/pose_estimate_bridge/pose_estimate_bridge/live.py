"""Live mode of the bridge: play a BOP dataset as a camera, pair live estimates with its GT.

The bridge plays the dataset's frames, one every ``1 / fps`` seconds, as a camera would:
``sensor_msgs/CameraInfo`` (and ``sensor_msgs/Image`` where the dataset has an RGB image)
stamped ``start + k / fps``. A live estimator (DOPE, or ``example_estimator.py``) answers
with ``geometry_msgs/PoseStamped`` on its own topic, one topic per object, stamped with the
stamp of the frame it looked at. Each estimate is paired with that frame's GT instance of
the object and becomes a pose pair, dispatched to the simulator workers like in dataset mode.

Pairing rules (the pure core, ``LivePairing``), checked in this order; the first that fails
names the rejection reason:

``malformed``        NaN / infinite pose, quaternion norm off by more than 1e-3 (small
                     deviations are normalised), or a frame_id other than the camera's
                     (when one is configured)
``unknown_object``   obj_id not in the dataset, or not in the frame's GT
``unknown_stamp``    no published frame has that stamp (within ``stamp_tol_ns``, 1 µs)
``late``             arrived more than ``late_after_s`` after its frame was published, or
                     after the live input was closed
``below_min_visib``  the nearest GT instance is less visible than ``min_visib``
``duplicate``        the nearest GT instance was already paired (by this estimator)
``overflow``         (node) more than ``max_pending`` pose pairs wait for their results
``error``            (node) anything unexpected in the callback; the node keeps running

Among several GT instances of the object in the frame, the one nearest in translation is
taken, whether or not it is paired already: a second estimate of the same instance is a
duplicate, it never steals another instance (the dataset-mode matching does the same for
hidden instances).

Load: every estimate that reaches the bridge is counted exactly once (``paired`` or one
reason; ``estimates_received == paired + rejected_total``), and under a burst none is
dropped on the way in: the subscriptions are reliable KEEP_ALL (DDS holds back what the
node has not taken yet, the publisher keeps the rest), each callback takes up to
``DRAIN_BATCH`` waiting estimates, and the stats keep counters and at most
``MAX_EXAMPLES`` details per reason, so memory does not grow with the burst (measured: 10 000
and 40 000 estimates, peak RSS 131 and 134 MiB; ``grasp-eval bench live-burst``). An
estimator that publishes faster than the bridge reads (1-5 k/s) needs a KEEP_ALL (or deep
enough) publisher of its own, and estimates still in flight when the run ends are not
counted: ``grace_s`` must cover the burst. The stats file also holds the bridge's peak
RSS, the receive times of the first and last estimate and the camera timer's worst lag.

The core imports no rclpy. ``LiveBridgeNode`` (the ROS node, a ``BridgeNode`` subclass) is
built on first access of ``pose_estimate_bridge.live.LiveBridgeNode`` so that importing
this module for the core (unit tests, the example estimator's schedule) needs no ROS.

Run: python -m pose_estimate_bridge.live --ros-args -p dataset:=DIR \
        -p estimate_topics:="['/dope/pose_soup=4']" -p fps:=2.0
"""
from __future__ import annotations

import bisect
import json
import math
import sys
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .bop import BopDataset, GtInstance
from .errors import InputError
from .se3 import T_from_pos_quat_xyzw
from .trials import TrialRow

NS = 1_000_000_000
MM_PER_M = 1000.0
QUAT_NORM_TOL = 1e-3
# Details kept per rejection reason for the stats file: the first few only, so that a flood
# of bad estimates costs a counter, never a growing list.
MAX_EXAMPLES = 3
# Estimates taken per subscription callback at most (the node's _drain).
DRAIN_BATCH = 100
REJECTION_REASONS: tuple[str, ...] = ("malformed", "unknown_object", "unknown_stamp", "late",
                                      "below_min_visib", "duplicate", "overflow", "error")


# ---------------------------------------------------------------------------- frames


@dataclass(frozen=True)
class Frame:
    """One played image: its place in the schedule and its stamp (ns since the epoch)."""

    index: int
    scene_id: int
    im_id: int
    stamp_ns: int


def frame_list(dataset: BopDataset, source: str = "all", max_frames: int = 0) -> list[tuple[int, int]]:
    """The (scene_id, im_id) images to play, in order.

    ``source``: ``"all"`` every image of every scene (scene, then image order), or
    ``"targets"`` the images named in test_targets_bop19.json (first appearance order).
    ``max_frames`` > 0 keeps only the first ones.
    """
    if source == "all":
        frames = [(s, i) for s in dataset.scene_ids() for i in dataset.image_ids(s)]
    elif source == "targets":
        targets = dataset.targets()
        if targets is None:
            raise InputError("frames 'targets' needs test_targets_bop19.json", source=dataset.root)
        frames = list(dict.fromkeys((s, i) for s, i, _, _ in targets))
    else:
        raise InputError(f"frames must be 'all' or 'targets', got {source!r}", source="frames")
    if max_frames > 0:
        frames = frames[:max_frames]
    if not frames:
        raise InputError("no images to play", source=dataset.root)
    return frames


def stamp_ns(sec: int, nanosec: int) -> int:
    """builtin_interfaces/Time fields -> integer nanoseconds (exact, no float rounding)."""
    return int(sec) * NS + int(nanosec)


def stamp_parts(ns: int) -> tuple[int, int]:
    """Integer nanoseconds -> (sec, nanosec) of builtin_interfaces/Time."""
    return divmod(int(ns), NS)


class FramePlayer:
    """The camera schedule: frame k is stamped ``start + k / fps``.

    The start is fixed when playing begins (``start(now_ns)``); a client that knows the
    frame list and the fps (the example estimator) can rebuild the same schedule from the
    first stamp it sees. Stamps are integer nanoseconds, rounded once, so the bridge and a
    client compute identical values.
    """

    def __init__(self, frames: list[tuple[int, int]], fps: float,
                 stamp_tol_ns: int = 1000) -> None:
        if not (math.isfinite(fps) and fps > 0):
            raise InputError(f"fps must be positive, got {fps}", source="fps")
        self.frames = list(frames)
        self.fps = float(fps)
        self.stamp_tol_ns = int(stamp_tol_ns)
        self.start_ns: int | None = None
        self._stamps: list[int] = []

    def __len__(self) -> int:
        return len(self.frames)

    def start(self, start_ns: int) -> None:
        """Fix the schedule: frame 0 is stamped ``start_ns``."""
        self.start_ns = int(start_ns)
        self._stamps = [self.start_ns + round(k * NS / self.fps) for k in range(len(self.frames))]

    def frame(self, k: int) -> Frame:
        """Frame k of the schedule (needs ``start``)."""
        if self.start_ns is None:
            raise RuntimeError("FramePlayer.start() was not called")
        scene_id, im_id = self.frames[k]
        return Frame(k, scene_id, im_id, self._stamps[k])

    def nearest(self, stamp: int) -> Frame | None:
        """The frame whose stamp is nearest to ``stamp`` (any distance), or None before start."""
        if self.start_ns is None or not self._stamps:
            return None
        i = bisect.bisect_left(self._stamps, stamp)
        near = [j for j in (i - 1, i) if 0 <= j < len(self._stamps)]
        return self.frame(min(near, key=lambda j: abs(self._stamps[j] - stamp)))

    def lookup(self, stamp: int) -> Frame | None:
        """The frame whose stamp is within ``stamp_tol_ns`` of ``stamp``, or None."""
        if self.start_ns is None or not self._stamps:
            return None
        i = bisect.bisect_left(self._stamps, stamp)
        # The nearest stamp is at i or i - 1; frames are 1/fps apart, far more than the tolerance.
        for j in (i - 1, i):
            if 0 <= j < len(self._stamps) and abs(self._stamps[j] - stamp) <= self.stamp_tol_ns:
                return self.frame(j)
        return None


class ScheduleFollower:
    """An estimator's copy of the bridge's schedule, rebuilt from the CameraInfo stamps it
    sees (the first one is frame 0): which frame a stamp is, and whether the bridge is done
    (the schedule's last frame came, or the camera has been quiet for `idle_exit_s`)."""

    def __init__(self, player: FramePlayer, idle_exit_s: float) -> None:
        self.player, self.idle_exit_s = player, float(idle_exit_s)
        self.last_index = -1
        self.last_info_at: float | None = None

    def on_stamp(self, stamp: int) -> Frame | None:
        """The frame of a CameraInfo stamp (None: not on the schedule)."""
        self.last_info_at = time.monotonic()
        if self.player.start_ns is None:
            self.player.start(stamp)
        frame = self.player.lookup(stamp)
        if frame is not None:
            self.last_index = frame.index
        return frame

    @property
    def finished(self) -> bool:
        if self.last_index == len(self.player) - 1:
            return True
        return self.last_info_at is not None and time.monotonic() - self.last_info_at > self.idle_exit_s


# ---------------------------------------------------------------------------- pairing


@dataclass(frozen=True, eq=False)
class LiveEstimate:
    """One estimate as it arrived: camera-from-model pose in metres, ROS quaternion order."""

    obj_id: int
    position_m: ArrayLike
    quat_xyzw: ArrayLike
    stamp_ns: int
    estimator: str
    frame_id: str = ""
    score: float | None = None


@dataclass(frozen=True, eq=False)
class PairingOutcome:
    """A pose pair (``row``, of ``frame``) or a rejection (``reason`` and a detail)."""

    row: TrialRow | None = None
    frame: Frame | None = None
    gt: GtInstance | None = None
    reason: str | None = None
    detail: str = ""

    @property
    def paired(self) -> bool:
        return self.row is not None


class LivePairing:
    """Pairs live estimates with the GT of the frames played so far (see module doc)."""

    def __init__(self, dataset: BopDataset, player: FramePlayer, *, late_after_s: float = 5.0,
                 min_visib: float = 0.0, frame_id: str | None = None) -> None:
        self.dataset = dataset
        self.player = player
        self.late_after_ns = int(late_after_s * NS)
        self.min_visib = float(min_visib)
        self.frame_id = frame_id or None   # None / "": frame_id not checked
        self.published_ns: dict[int, int] = {}             # frame index -> when it went out
        self._paired: set[tuple[str, int, int, int]] = set()  # (estimator, frame, obj, gt_id)
        self.counts: Counter[str] = Counter()               # "paired" and each reason
        self.examples: dict[str, list[str]] = {}            # reason -> first MAX_EXAMPLES details
        self.received = 0

    # -- frames --------------------------------------------------------------------------
    def mark_published(self, k: int, now_ns: int) -> None:
        """Frame k was published at ``now_ns`` (lateness is counted from here)."""
        self.published_ns[k] = int(now_ns)

    # -- estimates -----------------------------------------------------------------------
    def reject(self, reason: str, detail: str = "") -> PairingOutcome:
        """Count a rejection (also used by the node for its own reasons)."""
        if reason not in REJECTION_REASONS:
            raise ValueError(f"unknown rejection reason {reason!r}")
        self.counts[reason] += 1
        examples = self.examples.setdefault(reason, [])
        if len(examples) < MAX_EXAMPLES:
            examples.append(detail)
        return PairingOutcome(reason=reason, detail=detail)

    @property
    def rejected(self) -> int:
        return sum(self.counts[r] for r in REJECTION_REASONS)

    def pair(self, est: LiveEstimate, now_ns: int) -> PairingOutcome:
        """Pair one estimate (arrived at ``now_ns``) or say why not; every call is counted."""
        self.received += 1
        pos = np.asarray(est.position_m, dtype=float).reshape(-1)
        quat = np.asarray(est.quat_xyzw, dtype=float).reshape(-1)
        if pos.shape != (3,) or quat.shape != (4,):
            return self.reject("malformed", "pose needs 3 position and 4 quaternion values")
        if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(quat))):
            return self.reject("malformed", "NaN or infinite value in the pose")
        norm = float(np.linalg.norm(quat))
        if abs(norm - 1.0) > QUAT_NORM_TOL:
            return self.reject("malformed", f"quaternion norm {norm:.6g} is not 1")
        if self.frame_id is not None and est.frame_id != self.frame_id:
            return self.reject("malformed", f"frame_id {est.frame_id!r}, expected {self.frame_id!r}")
        if est.obj_id not in self.dataset.models_info:
            return self.reject("unknown_object", f"object {est.obj_id} is not in the dataset")

        frame = self.player.lookup(est.stamp_ns)
        if frame is None or frame.index not in self.published_ns:
            return self.reject("unknown_stamp", self._unknown_stamp_detail(est.stamp_ns))
        age_ns = now_ns - self.published_ns[frame.index]
        if age_ns > self.late_after_ns:
            return self.reject("late", f"frame {frame.index} was published {age_ns / NS:.2f} s ago")

        insts = [g for g in self.dataset.gt(frame.scene_id, frame.im_id) if g.obj_id == est.obj_id]
        if not insts:
            return self.reject("unknown_object", f"object {est.obj_id} is not in scene "
                               f"{frame.scene_id} image {frame.im_id}")
        t_mm = pos * MM_PER_M
        gt = min(insts, key=lambda g: float(np.linalg.norm(g.t_mm - t_mm)))
        if gt.visib_fract is not None and gt.visib_fract < self.min_visib:
            return self.reject("below_min_visib", f"GT instance {gt.gt_id} is {gt.visib_fract:.2f} "
                               f"visible (< {self.min_visib})")
        key = (est.estimator, frame.index, est.obj_id, gt.gt_id)
        if key in self._paired:
            return self.reject("duplicate", f"GT instance {gt.gt_id} of object {est.obj_id} in "
                               f"frame {frame.index} is already paired")
        self._paired.add(key)
        self.counts["paired"] += 1
        R = T_from_pos_quat_xyzw(pos, quat / norm)[:3, :3]
        row = TrialRow(estimator=est.estimator, dataset=self.dataset.name, scene_id=frame.scene_id,
                       im_id=frame.im_id, obj_id=est.obj_id, gt_id=gt.gt_id, gripper="",
                       score=est.score, visib_fract=gt.visib_fract, gt_R=gt.R, gt_t=gt.t_mm,
                       est_R=R, est_t=t_mm)
        return PairingOutcome(row=row, frame=frame, gt=gt)

    def _unknown_stamp_detail(self, stamp: int) -> str:
        # Say how far off it is: an estimator stamping with its own clock is the usual cause.
        text = f"no published frame has stamp {_fmt_stamp(stamp)}"
        near = self.player.nearest(stamp)
        if near is not None:
            text += f" (nearest: frame {near.index}, {(stamp - near.stamp_ns) / NS:+.6f} s; " \
                    "copy the stamp of the CameraInfo/Image the estimate is for)"
        return text

    def stats(self) -> dict[str, Any]:
        """Counters for the user and the stats file."""
        # How late the camera timer published a frame after its stamp: a flood of estimates
        # must not starve the timer (the schedule would drift from the stamps' promise).
        lag_ns = max((t - self.player.frame(k).stamp_ns for k, t in self.published_ns.items()), default=0)
        return {"frames_total": len(self.player), "frames_published": len(self.published_ns),
                "frame_lag_max_s": lag_ns / NS,
                "estimates_received": self.received, "paired": self.counts["paired"],
                "rejected_total": self.rejected,
                "rejected": {r: self.counts[r] for r in REJECTION_REASONS},
                "rejected_examples": {r: list(v) for r, v in self.examples.items()}}


def _fmt_stamp(ns: int) -> str:
    sec, nsec = stamp_parts(ns)
    return f"{sec}.{nsec:09d}"


class RejectionLog:
    """Rate-limited log lines for rejections: never one line per message in a flood.

    The first rejection of each reason is logged at once with its detail; later ones are
    summed and logged at most every ``interval_s`` per reason, with the latest detail.
    """

    def __init__(self, interval_s: float = 5.0) -> None:
        self.interval_s = interval_s
        self._last: dict[str, float] = {}
        self._held: Counter[str] = Counter()

    def note(self, reason: str, detail: str, now_s: float) -> str | None:
        """A line to log now, or None (the rejection is held for a later summary)."""
        self._held[reason] += 1
        last = self._last.get(reason)
        if last is not None and now_s - last < self.interval_s:
            return None
        n, self._held[reason] = self._held[reason], 0
        self._last[reason] = now_s
        more = "" if n == 1 else f" ({n} since the last line)"
        return f"estimate rejected ({reason}){more}: {detail}"

    def flush(self) -> list[str]:
        """Lines for rejections held back so far (at the end of the run)."""
        lines = [f"{n} more estimates rejected ({r})" for r, n in self._held.items() if n]
        self._held.clear()
        return lines


def parse_estimate_topics(specs: list[str], dataset: BopDataset | None = None) -> list[tuple[str, int]]:
    """``["TOPIC=OBJ_ID", ...]`` -> [(topic, obj_id)]; bad entries raise InputError."""
    out: list[tuple[str, int]] = []
    for spec in specs:
        spec = spec.strip()
        if not spec:
            continue
        topic, sep, obj = spec.rpartition("=")
        if not sep or not topic or not topic.startswith("/"):
            raise InputError(f"{spec!r}: expected /TOPIC=OBJ_ID, e.g. /dope/pose_soup=4",
                             source="estimate_topics")
        try:
            obj_id = int(obj)
        except ValueError:
            raise InputError(f"{spec!r}: object id {obj!r} is not an integer",
                             source="estimate_topics") from None
        if dataset is not None and obj_id not in dataset.models_info:
            raise InputError(f"{spec!r}: object {obj_id} is not in the dataset (known: "
                             f"{', '.join(map(str, dataset.obj_ids()))})", source="estimate_topics")
        if any(t == topic for t, _ in out):
            raise InputError(f"{spec!r}: topic {topic} given twice", source="estimate_topics")
        out.append((topic, obj_id))
    if not out:
        raise InputError("no estimate topics given (TOPIC=OBJ_ID)", source="estimate_topics")
    return out


def write_stats(path: Path | str, stats: dict[str, Any]) -> None:
    """The counters as JSON (written atomically: a reader never sees half a file)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(stats, indent=2, sort_keys=True))
    tmp.replace(path)


# ---------------------------------------------------------------------------- the node


def _define_node_class() -> type:
    """Build LiveBridgeNode; imports rclpy and the messages (only when the node is used)."""
    import resource
    import time

    from builtin_interfaces.msg import Time
    from geometry_msgs.msg import PoseStamped
    from grasp_eval_msgs.msg import RunStatus
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import CameraInfo, Image

    from .node import BridgeNode
    from .ros_common import TOPIC_CAMERA_INFO, TOPIC_IMAGE

    # Camera streams: reliable (so reliable and best-effort subscribers both match, as with
    # a camera driver), a short history: an estimator that falls behind loses old frames.
    qos_camera = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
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

    class LiveBridgeNode(BridgeNode):
        """The bridge in live mode: plays the dataset as a camera, pairs live estimates.

        Parameters (besides BridgeNode's run_id, dataset, grippers, min_visib, window,
        worker_timeout, resume_from, min_subscribers):
          estimate_topics  ["TOPIC=OBJ_ID", ...]: PoseStamped topics, one object each
          estimator        name of the estimator in the results ("live")
          fps              frames per second played (2.0)
          frames           "all" images of every scene, or "targets" (test_targets_bop19)
          max_frames       play only the first N frames (0: all)
          camera_frame     frame_id of the camera messages ("camera")
          check_frame_id   reject estimates whose frame_id is not camera_frame (true)
          late_after_s     reject estimates arriving later than this after their frame (5.0)
          grace_s          after the last frame, wait this long before closing the input (3.0)
          max_pending      pose pairs waiting for results at most; more are rejected (1000)
          start_delay_s    wait this long once everything is matched, before frame 0 (1.0)
          wait_for_estimators  play only once every estimate topic has a publisher (true)
          min_camera_subscribers  ... and the camera_info topic this many subscribers (0)
          estimate_qos     "reliable" (KEEP_ALL: a burst is held back, never dropped) or
                           "best_effort" (KEEP_LAST 100: drops what it cannot keep up with)
          image_width/image_height  CameraInfo size when the dataset has no image (640x480)
          stats_file       JSON of the counters, written when the input closes and at exit
        """

        def load_pairs(self) -> None:
            p = self.declare_parameter
            self.fps = float(p("fps", 2.0).value)
            self.estimator_name = p("estimator", "live").value
            self.late_after_s = float(p("late_after_s", 5.0).value)
            self.grace_s = float(p("grace_s", 3.0).value)
            self.max_pending = int(p("max_pending", 1000).value)
            self.start_delay_s = float(p("start_delay_s", 1.0).value)
            self.camera_frame = p("camera_frame", "camera").value
            self.check_frame_id = bool(p("check_frame_id", True).value)
            self.frames_source = p("frames", "all").value
            self.max_frames = int(p("max_frames", 0).value)
            self.min_camera_subscribers = int(p("min_camera_subscribers", 0).value)
            self.wait_for_estimators = bool(p("wait_for_estimators", True).value)
            self.stats_file = p("stats_file", "").value
            self.image_size = (int(p("image_width", 640).value), int(p("image_height", 480).value))
            topics_param = list(p("estimate_topics", [""]).value)
            qos_name = p("estimate_qos", "reliable").value

            self.dataset = BopDataset(Path(self.dataset_dir))
            self.topics = parse_estimate_topics(topics_param, self.dataset)
            self.player = FramePlayer(frame_list(self.dataset, self.frames_source, self.max_frames),
                                      self.fps)
            self.pairing = LivePairing(self.dataset, self.player, late_after_s=self.late_after_s,
                                       min_visib=self.min_visib,
                                       frame_id=self.camera_frame if self.check_frame_id else None)
            self.rejection_log = RejectionLog()
            self.pub_camera_info = self.create_publisher(CameraInfo, TOPIC_CAMERA_INFO, qos_camera)
            self.pub_image = self.create_publisher(Image, TOPIC_IMAGE, qos_camera)
            qos = estimate_qos(qos_name)
            for topic, obj_id in self.topics:
                self._subscribe(topic, obj_id, qos)
            self.next_frame = 0
            self._play_after: float | None = None   # monotonic time playing may begin
            self._last_frame_at: float | None = None
            self._waiting_logged = -math.inf   # when "waiting for ..." was last logged
            self.input_done = False
            self.first_estimate_ns = 0   # wall clock of the first and last estimate received
            self.last_estimate_ns = 0
            self.create_timer(1.0 / self.fps, self._play)
            self.get_logger().info(
                f"live: {len(self.player)} frames of {self.dataset.name} at {self.fps:g} fps; "
                f"estimates from {', '.join(f'{t} (object {o})' for t, o in self.topics)} "
                f"as estimator {self.estimator_name!r}")

        # -- the camera ------------------------------------------------------------------
        def _play(self) -> None:
            try:
                self._play_step()
            except Exception as exc:  # noqa: BLE001 - a frame failing must not end the run
                self.get_logger().error(f"live: frame {self.next_frame} not published: {exc!r}")
                self.next_frame += 1

        def _play_step(self) -> None:
            if self.state != RunStatus.STATE_RUNNING or self.input_done:
                return
            now = time.monotonic()
            if self.next_frame >= len(self.player):
                if now - (self._last_frame_at or now) >= self.grace_s:
                    self._close_input()
                return
            waiting = self._waiting_for()
            if waiting:
                if now - self._waiting_logged >= 10.0:  # every 10 s, not every tick
                    self.get_logger().info(f"live: not playing yet: waiting for {waiting}")
                    self._waiting_logged = now
                return
            if self._play_after is None:
                self._play_after = now + self.start_delay_s
            if now < self._play_after:
                return
            now_ns = self.get_clock().now().nanoseconds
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
            if self.wait_for_estimators:
                missing += [f"a publisher on {t}" for t, _ in self.topics
                            if self.count_publishers(t) < 1]
            subs = self.pub_camera_info.get_subscription_count()
            if subs < self.min_camera_subscribers:
                missing.append(f"{self.min_camera_subscribers} subscribers on {TOPIC_CAMERA_INFO} "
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
            info.header.frame_id = self.camera_frame
            info.width, info.height = ((image.width, image.height) if image is not None
                                       else self.image_size)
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
            self.input_done = True
            for line in self.rejection_log.flush():
                self.get_logger().warning(f"live: {line}")
            s = self.pairing.stats()
            self.get_logger().info(
                f"live: input closed: {s['frames_published']} frames played, "
                f"{s['estimates_received']} estimates, {s['paired']} paired, "
                f"{s['rejected_total']} rejected {_nonzero(s['rejected'])}")
            if s["paired"] == 0:
                self.get_logger().warning(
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

            subs.append(self.create_subscription(PoseStamped, topic, on_message, qos))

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
            # Every message ends as exactly one of: paired (and queued) or one rejection, so
            # estimates_received == paired + rejected_total whatever goes wrong in between.
            now_ns = time.time_ns()
            self.first_estimate_ns = self.first_estimate_ns or now_ns
            self.last_estimate_ns = now_ns
            received = self.pairing.received
            paired = False
            try:
                outcome = self._pair(msg, obj_id, self._received_ns(info))
                paired = outcome.paired
                if paired:
                    sec, nanosec = stamp_parts(outcome.frame.stamp_ns)
                    stamp = Time(sec=sec, nanosec=nanosec)
                    K = self.dataset.camera(outcome.frame.scene_id, outcome.frame.im_id).K
                    pid = self.add_pair(outcome.row, K, stamp=stamp)
                    self.messages[pid].header.frame_id = self.camera_frame
                else:
                    self._log_rejection(outcome.reason, f"{topic}: {outcome.detail}")
            except Exception as exc:  # noqa: BLE001 - one bad message must not end the run
                if self.pairing.received == received:
                    self.pairing.received += 1   # it failed before the pairing counted it
                if paired:
                    self.pairing.counts["paired"] -= 1   # paired but never queued
                self.pairing.reject("error", f"{topic}: {exc!r}")
                self._log_rejection("error", f"{topic}: {exc!r}")
            self.rejected = self.pairing.rejected

        def _received_ns(self, info: dict | None) -> int:
            """When DDS received the message (the bridge's clock), else now.

            Lateness is the estimator's, counted at reception: a backlog in this node's own
            queue (after a burst) must not make estimates late.
            """
            now_ns = self.get_clock().now().nanoseconds
            rx = int((info or {}).get("received_timestamp") or 0)
            return rx if 0 < rx <= now_ns + NS else now_ns   # a clock from elsewhere: now

        def _pair(self, msg: PoseStamped, obj_id: int, received_ns: int) -> PairingOutcome:
            if self.input_done:
                self.pairing.received += 1
                return self.pairing.reject("late", "the live input is closed (all frames played "
                                           f"and grace_s {self.grace_s:g} s passed)")
            backlog = self.dispatcher.total - self.dispatcher.completed
            if backlog >= self.max_pending:
                self.pairing.received += 1
                return self.pairing.reject("overflow", f"{backlog} pose pairs wait for results "
                                           f"(max_pending {self.max_pending})")
            pos, q = msg.pose.position, msg.pose.orientation
            est = LiveEstimate(obj_id=obj_id, position_m=(pos.x, pos.y, pos.z),
                               quat_xyzw=(q.x, q.y, q.z, q.w),
                               stamp_ns=stamp_ns(msg.header.stamp.sec, msg.header.stamp.nanosec),
                               estimator=self.estimator_name, frame_id=msg.header.frame_id)
            return self.pairing.pair(est, received_ns)

        def _log_rejection(self, reason: str, detail: str) -> None:
            line = self.rejection_log.note(reason, detail, time.monotonic())
            if line is not None:
                self.get_logger().warning(f"live: {line}")

        # -- the end ---------------------------------------------------------------------
        def _publish_status(self, message: str = "") -> None:
            # Live progress in RunStatus.message: the total of pose pairs is not known ahead.
            if not message and hasattr(self, "pairing"):
                s = self.pairing.stats()
                message = (f"live: frame {s['frames_published']}/{s['frames_total']}, "
                           f"{s['paired']} paired, {s['rejected_total']} rejected, "
                           f"{self.dispatcher.in_flight} in flight")
            super()._publish_status(message)

        def _write_stats(self) -> None:
            if not self.stats_file:
                return
            stats = {**self.pairing.stats(), "run_id": self.run_id, "fps": self.fps,
                     "estimator": self.estimator_name, "dataset": self.dataset.name,
                     "topics": {t: o for t, o in self.topics},
                     "pose_pairs_done": self.dispatcher.completed,
                     "finished": self.state == RunStatus.STATE_DONE,
                     "first_estimate_at": self.first_estimate_ns / NS or None,
                     "last_estimate_at": self.last_estimate_ns / NS or None,
                     # Linux reports ru_maxrss in KiB: the bridge's peak resident memory so far.
                     "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}
            try:
                write_stats(self.stats_file, stats)
            except OSError as exc:
                self.get_logger().error(f"live: cannot write {self.stats_file}: {exc}")

        def destroy_node(self) -> None:
            # Every way out of main() passes here: the stats file holds the final counters.
            self._write_stats()
            super().destroy_node()

    return LiveBridgeNode


def _nonzero(counts: dict[str, int]) -> str:
    items = [f"{r} {n}" for r, n in counts.items() if n]
    return f"({', '.join(items)})" if items else ""


_node_class: type | None = None


def __getattr__(name: str) -> Any:
    # PEP 562: `from pose_estimate_bridge.live import LiveBridgeNode` builds the node class
    # (and imports rclpy) only then; the core above stays importable without ROS.
    global _node_class
    if name == "LiveBridgeNode":
        if _node_class is None:
            _node_class = _define_node_class()
        return _node_class
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def main(argv: list[str] | None = None) -> int:
    """Entry point: the bridge's main loop with the live node."""
    from .node import main as bridge_main

    return bridge_main(argv, node_class=__getattr__("LiveBridgeNode"))


if __name__ == "__main__":
    sys.exit(main())
