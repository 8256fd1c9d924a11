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
``error``            anything unexpected while reading, pairing or queueing the estimate;
                     the node keeps running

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

This module is the pure core and imports no rclpy (unit tests and the example estimator's
schedule need no ROS); the counting is ``LivePairing.receive``'s. The ROS side,
``LiveSource`` (``python -m pose_estimate_bridge.node --ros-args -p source:=live``), is in
``live_source.py``; it only maps messages to the core's calls.
"""
from __future__ import annotations

import bisect
import json
import math
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from grasp_eval_core.bop import BopDataset, GtInstance
from grasp_eval_core.errors import InputError
from grasp_eval_core.se3 import T_from_pos_quat_xyzw
from grasp_eval_core.trials import PosePair

NS = 1_000_000_000
MM_PER_M = 1000.0
QUAT_NORM_TOL = 1e-3
# Details kept per rejection reason for the stats file: the first few only, so that a flood
# of bad estimates costs a counter, never a growing list.
MAX_EXAMPLES = 3
# Estimates taken per subscription callback at most (live_source's _drain).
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
    """A pose pair (``pose_pair``, of ``frame``) or a rejection (``reason`` and a detail)."""

    pose_pair: PosePair | None = None
    frame: Frame | None = None
    gt: GtInstance | None = None
    reason: str | None = None
    detail: str = ""

    @property
    def paired(self) -> bool:
        return self.pose_pair is not None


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
    def _reject(self, reason: str, detail: str = "") -> PairingOutcome:
        """Count a rejection of an estimate ``receive`` has counted as received."""
        if reason not in REJECTION_REASONS:
            raise ValueError(f"unknown rejection reason {reason!r}")
        self.counts[reason] += 1
        _keep_example(self.examples.setdefault(reason, []), detail)
        return PairingOutcome(reason=reason, detail=detail)

    @property
    def rejected(self) -> int:
        return sum(self.counts[r] for r in REJECTION_REASONS)

    def receive(self, estimate: Callable[[], LiveEstimate], now_ns: int, *,
                refused: tuple[str, str] | None = None,
                accept: Callable[[PairingOutcome], object] | None = None,
                source: str = "") -> PairingOutcome:
        """One estimate reached the bridge (at ``now_ns``): count it once and end it paired or
        under exactly one reason, whatever fails on the way, so that ``received == paired +
        rejected`` always holds.

        ``estimate()`` builds the LiveEstimate (the node: from the message; if it raises,
        the estimate is an ``error``). ``refused`` (reason, detail): the node rejects it
        before pairing (``late``: the input is closed; ``overflow``). ``accept(outcome)``
        hands a pose pair on (the node queues it); if it raises, the estimate is an
        ``error``, not paired. ``source`` (the node: the topic) starts an error's detail.
        """
        if refused is not None and refused[0] not in REJECTION_REASONS:
            raise ValueError(f"unknown rejection reason {refused[0]!r}")
        self.received += 1
        paired = False
        try:
            if refused is not None:
                return self._reject(*refused)
            outcome = self._match(estimate(), now_ns)
            if outcome.paired:
                paired = True
                if accept is not None:
                    accept(outcome)
            return outcome
        except Exception as exc:  # noqa: BLE001 - one bad estimate must not end the run
            if paired:  # paired but never handed on: the instance is still free to pair
                self.counts["paired"] -= 1
                self._paired.discard(_pair_key(outcome))
            return self._reject("error", f"{source}: {exc!r}" if source else repr(exc))

    def pair(self, est: LiveEstimate, now_ns: int) -> PairingOutcome:
        """Pair one estimate (arrived at ``now_ns``) or say why not; every call is counted."""
        return self.receive(lambda: est, now_ns)

    def _match(self, est: LiveEstimate, now_ns: int) -> PairingOutcome:
        """The pairing rules (module doc) for one estimate; counts only a paired one."""
        pos = np.asarray(est.position_m, dtype=float).reshape(-1)
        quat = np.asarray(est.quat_xyzw, dtype=float).reshape(-1)
        if pos.shape != (3,) or quat.shape != (4,):
            return self._reject("malformed", "pose needs 3 position and 4 quaternion values")
        if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(quat))):
            return self._reject("malformed", "NaN or infinite value in the pose")
        norm = float(np.linalg.norm(quat))
        if abs(norm - 1.0) > QUAT_NORM_TOL:
            return self._reject("malformed", f"quaternion norm {norm:.6g} is not 1")
        if self.frame_id is not None and est.frame_id != self.frame_id:
            return self._reject("malformed", f"frame_id {est.frame_id!r}, expected {self.frame_id!r}")
        if est.obj_id not in self.dataset.models_info:
            return self._reject("unknown_object", f"object {est.obj_id} is not in the dataset")

        frame = self.player.lookup(est.stamp_ns)
        if frame is None or frame.index not in self.published_ns:
            return self._reject("unknown_stamp", self._unknown_stamp_detail(est.stamp_ns))
        age_ns = now_ns - self.published_ns[frame.index]
        if age_ns > self.late_after_ns:
            return self._reject("late", f"frame {frame.index} was published {age_ns / NS:.2f} s ago")

        insts = [g for g in self.dataset.gt(frame.scene_id, frame.im_id) if g.obj_id == est.obj_id]
        if not insts:
            return self._reject("unknown_object", f"object {est.obj_id} is not in scene "
                                f"{frame.scene_id} image {frame.im_id}")
        t_mm = pos * MM_PER_M
        gt = min(insts, key=lambda g: float(np.linalg.norm(g.t_mm - t_mm)))
        if gt.visib_fract is not None and gt.visib_fract < self.min_visib:
            return self._reject("below_min_visib", f"GT instance {gt.gt_id} is {gt.visib_fract:.2f} "
                                f"visible (< {self.min_visib})")
        key = (est.estimator, frame.index, est.obj_id, gt.gt_id)  # = _pair_key of the outcome
        if key in self._paired:
            return self._reject("duplicate", f"GT instance {gt.gt_id} of object {est.obj_id} in "
                                f"frame {frame.index} is already paired")
        R = T_from_pos_quat_xyzw(pos, quat / norm)[:3, :3]
        pair = PosePair(estimator=est.estimator, dataset=self.dataset.name, scene_id=frame.scene_id,
                        im_id=frame.im_id, obj_id=est.obj_id, gt_id=gt.gt_id,
                        score=est.score, visib_fract=gt.visib_fract, gt_R=gt.R, gt_t=gt.t_mm,
                        est_R=R, est_t=t_mm)
        self._paired.add(key)   # counted once the pair exists: a failure above is an error only
        self.counts["paired"] += 1
        return PairingOutcome(pose_pair=pair, frame=frame, gt=gt)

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


def _keep_example(examples: list[str], detail: str) -> None:
    """Keep up to MAX_EXAMPLES details of one reason, each kind of problem (a detail's first
    word: "NaN", "quaternion", "frame_id" ...) before a second of the same kind, whatever
    order a flood arrives in: a new kind replaces the latest repeat of an earlier one."""
    if len(examples) < MAX_EXAMPLES:
        examples.append(detail)
        return
    kinds = [e.split(" ", 1)[0] for e in examples]
    if detail.split(" ", 1)[0] in kinds:
        return
    repeats = [i for i, k in enumerate(kinds) if kinds.count(k) > 1]
    if repeats:
        examples[repeats[-1]] = detail


def _pair_key(outcome: PairingOutcome) -> tuple[str, int, int, int]:
    """What makes a pose pair unique in live mode: (estimator, frame, object, GT instance)."""
    pair = outcome.pose_pair
    return (pair.estimator, outcome.frame.index, pair.obj_id, pair.gt_id)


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
