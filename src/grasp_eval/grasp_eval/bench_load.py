"""Load benchmarks (``grasp-eval bench live-burst`` and ``grasp-eval bench recorder``).

live-burst  A burst of N (10 000) live estimates, PoseStamped published as fast as publish()
            returns on several estimate topics, at a real ``grasp-eval run --live`` graph
            (recorder, metrics node, a simulator worker, the live bridge) playing a small
            demo dataset (1 scene, 4 frames). The burst is mostly estimates the bridge must
            reject (duplicates, unknown stamps, NaN poses, non-unit quaternions, wrong
            frame_ids, objects not in the frame); the few valid ones are evaluated. Printed:
            published, paired, rejected by reason, unaccounted (published - paired -
            rejected, must be 0), whether each reason's count is the one injected, the
            bridge's receive rate and peak RSS, trials evaluated, wall time.
recorder    A publisher process at 1 kHz for 60 s on a /grasp_eval/ topic (PoseEstimate,
            ``seq`` = 0, 1, ...) and the real recorder (``python -m grasp_eval.recorder
            --all-grasp-eval``, as ``grasp-eval run`` starts it) in its own process. Counted
            from both ends: the publisher's publish() calls, the sequence numbers read back
            from the closed bag and the recorder's own stats. Printed: sent, recorded, lost
            (must be 0), duplicates, achieved rate, recorder peak RSS.

``--repeat R`` runs a benchmark R times and prints the median of each figure. Each
benchmark exits non-zero when its invariant fails (unaccounted or lost estimates).
The two publishers are this module's ``burst-publisher`` and ``seq-publisher``
subcommands (``python -m grasp_eval.bench_load burst-publisher --help``); tests use them too.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path
from typing import Any

BENCH_TOPIC = "/grasp_eval/bench/estimates"
# What the bridge must answer to each kind of injected estimate (live.py's reasons).
EXPECTED_REASON = {"duplicate": "duplicate", "unknown_stamp": "unknown_stamp", "nan": "malformed",
                   "bad_quat": "malformed", "wrong_frame": "malformed",
                   "absent_object": "unknown_object", "valid": "paired", "hidden": "below_min_visib"}
FILLERS = ("duplicate", "unknown_stamp", "nan", "bad_quat", "wrong_frame", "absent_object")


def _env() -> dict[str, str]:
    env = os.environ.copy()
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    return env


def _median(values: list[float]) -> float:
    return statistics.median(values) if values else math.nan


# ================================================================ the burst publisher


class BurstPublisher:
    """Publishes the burst frame by frame at the live bridge; counts everything.

    Rebuilds the bridge's frame schedule from the first CameraInfo it sees (as
    example_estimator does). On each frame it publishes its share of the burst, as fast as
    publish() returns: first one valid estimate per GT instance of each topic's object (the
    GT pose, 2 mm off per axis; ``hidden`` when the instance is less visible than
    min_visib), then fillers round robin over FILLERS and the topics.
    """

    def __init__(self, node: Any, args: argparse.Namespace) -> None:
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import CameraInfo

        from grasp_eval_core.bop import BopDataset
        from pose_estimate_bridge.live import FramePlayer, ScheduleFollower, frame_list, parse_estimate_topics
        from grasp_eval_ros.topics import TOPIC_CAMERA_INFO

        self.node, self.args = node, args
        self.dataset = BopDataset(args.dataset)
        self.topics = parse_estimate_topics(args.object, self.dataset)
        self.player = FramePlayer(frame_list(self.dataset, args.frames, args.max_frames), args.fps)
        self.schedule = ScheduleFollower(self.player, args.idle_exit_s)
        # KEEP_ALL by default: a KEEP_LAST writer drops its own unacknowledged samples when it
        # runs more than `depth` ahead of a reader (measured: 17 % of 10 000 with depth 1000).
        self.qos = (QoSProfile(depth=args.depth, reliability=ReliabilityPolicy.RELIABLE,
                               history=HistoryPolicy.KEEP_LAST) if args.depth > 0 else
                    QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                               history=HistoryPolicy.KEEP_ALL))
        node.create_subscription(CameraInfo, TOPIC_CAMERA_INFO, self._on_camera_info,
                                 QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE,
                                            history=HistoryPolicy.KEEP_LAST))
        self.pubs: dict[str, Any] = {}
        self._held: list[Any] = []  # CameraInfo not answered yet (readers still matching)
        node.create_timer(0.02, self._release)
        self.kinds: Counter[str] = Counter()
        self.published = 0
        self.retries = 0
        self.frames_seen: list[int] = []
        self.frame_delay_max_s = 0.0   # CameraInfo received - its stamp: the bridge's timer lag
        self.t_first: float | None = None
        self.t_last: float | None = None
        self.publish_s = 0.0

    def create_publishers(self) -> None:
        from geometry_msgs.msg import PoseStamped

        self.pubs = {t: self.node.create_publisher(PoseStamped, t, self.qos) for t, _ in self.topics}

    @property
    def finished(self) -> bool:
        return self.schedule.finished

    def _on_camera_info(self, info: Any) -> None:
        # Frames that come before every reader of the burst topics (the bridge, the recorder,
        # which subscribes once it sees a publisher) has matched wait for them: a burst sent
        # earlier would miss the bag, by a race the test must not run.
        self._held.append(info)
        self._release()

    def _release(self) -> None:
        if self._held and self.pubs and all(p.get_subscription_count() >= self.args.wait_readers
                                            for p in self.pubs.values()):
            held, self._held = self._held, []
            for info in held:
                self._on_frame(info)

    def _on_frame(self, info: Any) -> None:
        from pose_estimate_bridge.live import stamp_ns

        stamp = stamp_ns(info.header.stamp.sec, info.header.stamp.nanosec)
        frame = self.schedule.on_stamp(stamp)  # the first frame seen is frame 0, as example_estimator
        if frame is None:
            self.node.get_logger().error(f"CameraInfo stamp {stamp} is not on the schedule")
            return
        self.frames_seen.append(frame.index)
        self.frame_delay_max_s = max(self.frame_delay_max_s, (time.time_ns() - stamp) / 1e9)
        # What is left, spread over the frames left: the total is exactly N.
        quota = math.ceil((self.args.n - self.published) / (len(self.player) - frame.index))
        self._publish(self._plan(frame, info, max(0, quota)))

    def _msg(self, info: Any, T: Any, stamp: int | None = None, frame_id: str | None = None) -> Any:
        from geometry_msgs.msg import PoseStamped

        from pose_estimate_bridge.live import stamp_parts
        from grasp_eval_ros.messages import T_to_pose

        msg = PoseStamped()
        msg.header.frame_id = info.header.frame_id if frame_id is None else frame_id
        if stamp is None:
            msg.header.stamp = info.header.stamp
        else:
            msg.header.stamp.sec, msg.header.stamp.nanosec = stamp_parts(stamp)
        msg.pose = T_to_pose(T)
        return msg

    def _plan(self, frame: Any, info: Any, quota: int) -> list[tuple[str, str, Any]]:
        """(topic, kind, message) for this frame: the valid ones first, then fillers."""
        import numpy as np

        from pose_estimate_bridge.live import NS, stamp_ns
        from grasp_eval_core.se3 import make_T

        gts = self.dataset.gt(frame.scene_id, frame.im_id)
        plan, visible = [], []
        for topic, obj in self.topics:
            for g in gts:
                if g.obj_id == obj:
                    msg = self._msg(info, make_T(g.R, (g.t_mm + 2.0) * 1e-3))
                    ok = g.visib_fract is None or g.visib_fract >= self.args.min_visib
                    plan.append((topic, "valid" if ok else "hidden", msg))
                    if ok:
                        visible.append((topic, msg))
        absent = [t for t, o in self.topics if o not in {g.obj_id for g in gts}]
        kinds = [k for k in FILLERS if (k != "duplicate" or visible) and (k != "absent_object" or absent)]
        half_way = (stamp_ns(info.header.stamp.sec, info.header.stamp.nanosec)
                    + round(NS / (2 * self.player.fps)))   # between two frames: no frame has it
        T = make_T(gts[0].R, gts[0].t_mm * 1e-3) if gts else make_T(np.eye(3), (0.0, 0.0, 0.8))
        for i in range(max(0, quota - len(plan))):
            kind = kinds[i % len(kinds)]
            topic = self.topics[(i // len(kinds)) % len(self.topics)][0]
            if kind == "duplicate":
                topic, msg = visible[i % len(visible)]
            elif kind == "unknown_stamp":
                msg = self._msg(info, T, stamp=half_way)
            elif kind == "wrong_frame":
                msg = self._msg(info, T, frame_id="not_the_camera")
            else:
                msg = self._msg(info, T)
                if kind == "nan":
                    msg.pose.position.y = math.nan
                elif kind == "bad_quat":
                    o = msg.pose.orientation
                    o.x, o.y, o.z, o.w = 2 * o.x, 2 * o.y, 2 * o.z, 2 * o.w
                else:  # absent_object
                    topic = absent[i % len(absent)]
            plan.append((topic, kind, msg))
        return plan

    def _publish(self, plan: list[tuple[str, str, Any]]) -> None:
        t0 = time.perf_counter()
        self.t_first = self.t_first or time.time()
        for topic, kind, msg in plan:
            pub = self.pubs[topic]
            while True:
                try:
                    pub.publish(msg)
                    break
                except Exception:  # noqa: BLE001 - a full KEEP_ALL history timed out: again
                    self.retries += 1
            self.published += 1
            self.kinds[kind] += 1
        self.publish_s += time.perf_counter() - t0
        self.t_last = time.time()

    def report(self, acked: bool) -> dict[str, Any]:
        expected: Counter[str] = Counter()
        for kind, n in self.kinds.items():
            expected[EXPECTED_REASON[kind]] += n
        return {"published": self.published, "kinds": dict(self.kinds), "expected": dict(expected),
                "publish_retries": self.retries, "publish_s": self.publish_s,
                "publish_rate_hz": self.published / self.publish_s if self.publish_s else 0.0,
                "first_publish_at": self.t_first, "last_publish_at": self.t_last,
                "frames_seen": self.frames_seen, "frames_total": len(self.player), "all_acked": acked,
                "frame_delay_max_s": self.frame_delay_max_s,
                "qos": f"keep_last {self.args.depth}" if self.args.depth > 0 else "keep_all"}


def burst_publisher_main(argv: list[str] | None = None) -> int:
    """``burst-publisher``: the burst as its own process; writes its counts as JSON."""
    ap = argparse.ArgumentParser(prog="python -m grasp_eval.bench_load burst-publisher",
                                 description="a burst of PoseStamped at the live bridge")
    ap.add_argument("--dataset", type=Path, required=True, help="the dataset the bridge plays")
    ap.add_argument("--object", action="append", required=True, metavar="TOPIC=OBJ_ID")
    ap.add_argument("--fps", type=float, required=True, help="the bridge's fps")
    ap.add_argument("--frames", choices=("all", "targets"), default="all")
    ap.add_argument("--max-frames", type=int, default=0)
    ap.add_argument("--n", type=int, default=10000, help="estimates in all (default 10000)")
    ap.add_argument("--min-visib", type=float, default=0.0, help="the bridge's min_visib")
    ap.add_argument("--depth", type=int, default=0,
                    help="KEEP_LAST depth of the publishers (default 0: KEEP_ALL)")
    ap.add_argument("--idle-exit-s", type=float, default=20.0,
                    help="give up when no CameraInfo came for this long (default 20)")
    ap.add_argument("--wait-readers", type=int, default=2,
                    help="readers each burst topic needs before the burst starts (default 2: "
                         "the bridge and the recorder)")
    ap.add_argument("--out", type=Path, required=True, help="JSON of what was published")
    args = ap.parse_args(argv)

    import rclpy

    from grasp_eval_ros.runtime import node_session, wait_until
    from grasp_eval_ros.topics import TOPIC_CAMERA_INFO

    with node_session("burst_publisher") as (node, spin):
        burst = BurstPublisher(node, args)
        # The camera subscription first, the estimate publishers once the camera exists: the
        # bridge plays when it sees them, and by then it knows this subscriber (frame 0 is seen).
        if not wait_until(lambda: node.count_publishers(TOPIC_CAMERA_INFO) > 0, 120, spin):
            print("burst-publisher: no camera publisher appeared", file=sys.stderr)
            return 1
        burst.create_publishers()
        wait_until(lambda: burst.finished, 600, spin)
        acked = all(p.wait_for_all_acked(rclpy.duration.Duration(seconds=60))
                    for p in burst.pubs.values())
        rep = burst.report(acked)
        args.out.write_text(json.dumps(rep, indent=2))
        print(f"burst-publisher: {rep['published']} published in {rep['publish_s']:.2f} s "
              f"({rep['publish_rate_hz']:.0f}/s), frames {len(burst.frames_seen)}/{rep['frames_total']}, "
              f"all acknowledged: {acked}", flush=True)
        return 0 if acked and burst.frames_seen else 1


# ================================================================ the 1 kHz publisher


def seq_publisher_main(argv: list[str] | None = None) -> int:
    """``seq-publisher``: PoseEstimates with seq 0, 1, ... at a fixed rate; JSON of the count."""
    ap = argparse.ArgumentParser(prog="python -m grasp_eval.bench_load seq-publisher",
                                 description="PoseEstimate with sequence numbers at a fixed rate")
    ap.add_argument("--topic", default=BENCH_TOPIC)
    ap.add_argument("--rate", type=float, default=1000.0, help="messages per second (default 1000)")
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--wait-subscribers", type=int, default=1,
                    help="start once this many subscriptions matched (default 1: the recorder)")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)

    import rclpy

    from grasp_eval_core.ids import PosePairId
    from grasp_eval_core.study import GRIPPERS
    from grasp_eval_msgs.msg import PoseEstimate
    from grasp_eval_ros.runtime import node_session, wait_until
    from grasp_eval_ros.topics import QOS_RELIABLE

    with node_session("bench_seq_publisher") as (node, spin):
        pub = node.create_publisher(PoseEstimate, args.topic, QOS_RELIABLE)
        if not wait_until(lambda: pub.get_subscription_count() >= args.wait_subscribers, 120, spin):
            print("seq-publisher: the recorder did not subscribe", file=sys.stderr)
            return 1
        msg = PoseEstimate()
        msg.header.frame_id, msg.run_id, msg.grippers = "camera", "bench", list(GRIPPERS)
        msg.estimator, msg.dataset, msg.obj_id, msg.gt_id = "bench", "ycbv", 5, 0
        msg.camera_k = [1066.778, 0.0, 312.9869, 0.0, 1067.487, 241.3109, 0.0, 0.0, 1.0]
        msg.estimate.orientation.w = msg.ground_truth.orientation.w = 1.0
        n_total = round(args.rate * args.seconds)
        sent, late_max = 0, 0.0
        t0 = time.perf_counter()
        while sent < n_total:
            # Publish what is due, then sleep to the next due time (no busy wait: the recorder
            # shares the cores); `late_max` is how far behind the schedule it ever got.
            now = time.perf_counter()
            due = min(n_total, int((now - t0) * args.rate) + 1)
            if due > sent:
                late_max = max(late_max, now - (t0 + sent / args.rate))
            while sent < due:
                msg.seq = sent
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(time.time_ns(), 1_000_000_000)
                msg.im_id = sent
                msg.pose_pair_id = str(PosePairId("bench", "ycbv", 0, sent, 5, 0))
                pub.publish(msg)
                sent += 1
            time.sleep(max(0.0, t0 + sent / args.rate - time.perf_counter()))
        elapsed = time.perf_counter() - t0
        acked = pub.wait_for_all_acked(rclpy.duration.Duration(seconds=30))
        rep = {"sent": sent, "seconds": elapsed, "rate_hz": sent / elapsed, "all_acked": acked,
               "max_behind_schedule_s": late_max}
        args.out.write_text(json.dumps(rep, indent=2))
        print(f"seq-publisher: {sent} sent in {elapsed:.2f} s ({sent / elapsed:.1f}/s), "
              f"all acknowledged: {acked}", flush=True)
        return 0 if acked else 1


# ================================================================ live-burst


def make_burst_dataset(out: Path) -> Path:
    """The small demo dataset of the burst (1 scene, 4 frames), made once under `out`."""
    from grasp_eval_core.demo_dataset import make_demo_dataset

    root = out / "ycbv"
    if not (root / "models" / "models_info.json").exists():
        make_demo_dataset(out, seed=0, n_scenes=1, images_per_scene=4)
    return root


def burst_objects(dataset_dir: Path, min_visib: float) -> list[int]:
    """The burst's topics' objects: two seen in the frames, preferably partly hidden (so
    that some valid-looking estimates fall below min_visib), and one in no frame."""
    from grasp_eval_core.bop import BopDataset

    ds = BopDataset(dataset_dir)
    gts = [g for s in ds.scene_ids() for i in ds.image_ids(s) for g in ds.gt(s, i)]
    seen = sorted({g.obj_id for g in gts})
    hidden = [o for o in seen if any(g.obj_id == o and g.visib_fract is not None and g.visib_fract < min_visib
                                   for g in gts)]
    shown = hidden + [o for o in seen if o not in hidden]
    absent = [o for o in ds.obj_ids() if o not in seen]
    return shown[:2] + absent[:1]


def live_burst_once(work: Path, n: int, fps: float = 4.0, min_visib: float = 0.5,
                    grace_s: float | None = None, depth: int = 0,
                    timeout_s: float = 300.0) -> dict[str, Any]:
    """One burst at a real ``grasp-eval run --live`` graph; returns every figure.

    Starts the burst publisher, then ``python -m grasp_eval.cli run --live`` (one worker,
    the parallel gripper) with bags under `work`; waits for both; reads the bridge's
    live_stats.json, the trials table and the recorder's stats.
    """
    work.mkdir(parents=True, exist_ok=True)
    # The input must stay open until the bridge has taken the whole burst (it reads 1-3 k/s
    # here, the graph's other processes sharing the cores): what comes after it exits is
    # never counted. Measured: 40 000 with a 10 s grace left 29 000 unread.
    grace_s = 10.0 + n / 1000.0 if grace_s is None else grace_s
    dataset = make_burst_dataset(work / "dataset")
    specs = [f"/bench_burst/obj{o}={o}" for o in burst_objects(dataset, min_visib)]
    run_name = f"burst-{time.strftime('%H%M%S')}-{os.getpid()}-{time.monotonic_ns() % 10**6}"
    burst_json = work / f"{run_name}-publisher.json"
    pub_cmd = [sys.executable, "-m", "grasp_eval.bench_load", "burst-publisher", "--dataset", str(dataset),
               "--fps", str(fps), "--n", str(n), "--min-visib", str(min_visib), "--depth", str(depth),
               "--out", str(burst_json), *[a for s in specs for a in ("--object", s)]]
    run_cmd = [sys.executable, "-m", "grasp_eval.cli", "run", "--live", "--dataset", str(dataset),
               *[a for s in specs for a in ("--estimate-topic", s)], "--fps", str(fps),
               "--min-visib", str(min_visib), "--gripper", "parallel", "--workers", "1",
               "--late-after", "120", "--grace", str(grace_s), "--estimator", "burst",
               "--bag", run_name, "--bags-dir", str(work / "bags"), "--quiet",
               "--no-margins", "--no-plots"]  # what is measured is the burst, not the report
    t0 = time.monotonic()
    with open(work / f"{run_name}-publisher.log", "wb") as pub_log, \
            open(work / f"{run_name}-run.log", "wb") as run_log:
        pub = subprocess.Popen(pub_cmd, stdout=pub_log, stderr=subprocess.STDOUT, env=_env())
        run = subprocess.Popen(run_cmd, stdout=run_log, stderr=subprocess.STDOUT, env=_env())
        try:
            run_code = run.wait(timeout=timeout_s)
            pub_code = pub.wait(timeout=90)
        finally:
            for p in (run, pub):
                if p.poll() is None:
                    p.send_signal(signal.SIGINT)
                    try:
                        p.wait(timeout=30)
                    except subprocess.TimeoutExpired:
                        p.kill()
                        p.wait()
    wall = time.monotonic() - t0
    run_dir = work / "bags" / run_name
    res: dict[str, Any] = {"run_dir": str(run_dir), "topics": specs, "run_code": run_code,
                           "publisher_code": pub_code,
                           "wall_s": wall, "logs": [str(work / f"{run_name}-run.log"),
                                                    str(work / f"{run_name}-publisher.log")]}
    try:
        burst = json.loads(burst_json.read_text())
        stats = json.loads((run_dir / "live_stats.json").read_text())
    except (OSError, ValueError) as exc:
        res["error"] = f"no counts: {exc}"
        return res
    from grasp_eval_core.trials import read_trials

    rows = read_trials(run_dir / "trials.csv") if (run_dir / "trials.csv").exists() else []
    rejected = {r: n for r, n in stats["rejected"].items() if n}
    got = {"paired": stats["paired"], **rejected}
    span = (stats["last_estimate_at"] or 0) - (stats["first_estimate_at"] or 0)
    try:
        from grasp_eval_ros.bag import topic_counts

        in_bag = topic_counts(run_dir)
    except Exception as exc:  # noqa: BLE001 - a side figure; the run's own result is above
        in_bag = {}
        res["bag_error"] = repr(exc)
    res.update({
        "published": burst["published"], "publish_s": burst["publish_s"],
        "publish_rate_hz": burst["publish_rate_hz"], "publisher_qos": burst["qos"],
        "frames_seen": len(burst["frames_seen"]), "frames_total": burst["frames_total"],
        "frame_delay_max_s": burst["frame_delay_max_s"], "frame_lag_max_s": stats["frame_lag_max_s"],
        "received": stats["estimates_received"], "paired": stats["paired"],
        "rejected_total": stats["rejected_total"], "rejected": rejected,
        "accounted": stats["paired"] + stats["rejected_total"],
        "unaccounted": burst["published"] - stats["paired"] - stats["rejected_total"],
        "expected": burst["expected"], "as_expected": got == burst["expected"],
        "receive_span_s": span, "receive_rate_hz": stats["estimates_received"] / span if span > 0 else 0.0,
        "bridge_peak_rss_mib": stats.get("peak_rss_mib"), "finished": stats.get("finished"),
        "pose_pairs_done": stats.get("pose_pairs_done"), "trials": len(rows),
        "trials_ok": sum(1 for r in rows if r.success is not None),
        "recorded_burst": sum(n for t, n in in_bag.items() if t.startswith("/bench_burst/")),
    })
    return res


def _print_burst(runs: list[dict[str, Any]]) -> None:
    r = runs[-1]
    med = lambda key: _median([x[key] for x in runs])  # noqa: E731
    rep = f" (median of {len(runs)})" if len(runs) > 1 else ""
    print(f"live burst: {r['published']} PoseStamped on {len(r['topics'])} topics ({r['publisher_qos']} "
          f"reliable) at a 'grasp-eval run --live' graph, {r['frames_total']} frames at 4 fps")
    print(f"  published    {r['published']}   in {med('publish_s'):.2f} s, "
          f"{med('publish_rate_hz'):.0f} msg/s{rep}")
    print(f"  accounted    {r['accounted']}   = paired {r['paired']} + rejected {r['rejected_total']}")
    print(f"  rejected     " + ", ".join(f"{k} {v}" for k, v in r["rejected"].items()))
    print(f"  unaccounted  {r['unaccounted']}   (every run: {[x['unaccounted'] for x in runs]})")
    print(f"  as injected  {'yes' if r['as_expected'] else 'NO: expected ' + json.dumps(r['expected'])}")
    print(f"  bridge       received {r['received']} in {med('receive_span_s'):.2f} s: "
          f"{med('receive_rate_hz'):.0f} msg/s{rep}; peak RSS {med('bridge_peak_rss_mib'):.0f} MiB{rep}")
    print(f"  camera       {r['frames_total']} frames played during the burst, at most "
          f"{med('frame_lag_max_s') * 1e3:.0f} ms after their stamps{rep}")
    print(f"  evaluated    {r['pose_pairs_done']} pose pairs, {r['trials_ok']} trials in trials.csv; "
          f"run finished: {r['finished']} (exit {r['run_code']})")
    print(f"  recorder     {r['recorded_burst']} of the burst's messages in the bag")
    print(f"  wall         {med('wall_s'):.1f} s for the whole run{rep}")


def live_burst_main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="grasp-eval bench live-burst",
                                 description="a burst of live estimates at a live graph")
    ap.add_argument("--n", type=int, default=10000, help="estimates in the burst (default 10000)")
    ap.add_argument("--repeat", type=int, default=1, help="runs; figures are medians (default 1)")
    ap.add_argument("--depth", type=int, default=0,
                    help="publisher KEEP_LAST depth (default 0: KEEP_ALL)")
    ap.add_argument("--work", type=Path, help="where dataset, bags and logs go (default: a temp dir)")
    ap.add_argument("--out", type=Path, help="write the figures as JSON")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench_burst_") as tmp:
        work = args.work or Path(tmp)
        runs = []
        for i in range(args.repeat):
            res = live_burst_once(work, args.n, depth=args.depth)
            if "error" in res:
                print(f"live burst: run {i + 1} failed: {res['error']}; logs: {', '.join(res['logs'])}",
                      file=sys.stderr)
                return 1
            runs.append(res)
        _print_burst(runs)
    if args.out:
        args.out.write_text(json.dumps(runs, indent=2))
    ok = all(r["unaccounted"] == 0 and r["as_expected"] and r["run_code"] == 0 for r in runs)
    return 0 if ok else 1


# ================================================================ recorder


def _wait4(popen: subprocess.Popen, timeout_s: float) -> Any:
    """Wait for a child and return its own resource usage (ru_maxrss: its peak RSS, KiB)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        pid, status, usage = os.wait4(popen.pid, os.WNOHANG)
        if pid:
            popen.returncode = os.waitstatus_to_exitcode(status)
            return usage
        time.sleep(0.05)
    popen.kill()
    _, status, usage = os.wait4(popen.pid, 0)
    popen.returncode = os.waitstatus_to_exitcode(status)
    return usage


def recorder_once(work: Path, seconds: float, rate: float = 1000.0) -> dict[str, Any]:
    """The real recorder process against a seq publisher process; counted from both ends."""
    from grasp_eval_ros.bag import read_messages

    work.mkdir(parents=True, exist_ok=True)
    name = f"rec-{os.getpid()}-{time.monotonic_ns() % 10**9}"
    bag, pub_json = work / name, work / f"{name}-publisher.json"
    (work / f"{name}-run.json").write_text(json.dumps({"bench": "recorder", "rate_hz": rate}))
    rec_log = open(work / f"{name}-recorder.log", "wb")
    rec = subprocess.Popen([sys.executable, "-u", "-m", "grasp_eval.recorder", "--bag", str(bag),
                            "--all-grasp-eval", "--metadata-json", str(work / f"{name}-run.json")],
                           stdout=rec_log, stderr=subprocess.STDOUT, env=_env())
    try:
        pub = subprocess.run([sys.executable, "-m", "grasp_eval.bench_load", "seq-publisher",
                              "--rate", str(rate), "--seconds", str(seconds), "--out", str(pub_json)],
                             capture_output=True, text=True, env=_env(), timeout=seconds + 240)
    finally:
        if rec.poll() is None:
            rec.send_signal(signal.SIGINT)   # the recorder drains, then closes the bag
        usage = _wait4(rec, 120)
        rec_log.close()
    res: dict[str, Any] = {"publisher_code": pub.returncode, "recorder_code": rec.returncode,
                           "recorder_peak_rss_mib": usage.ru_maxrss / 1024, "bag": str(bag)}
    if pub.returncode != 0 or not pub_json.exists():
        res["error"] = f"publisher failed: {pub.stdout[-500:]} {pub.stderr[-1500:]}"
        return res
    sent = json.loads(pub_json.read_text())
    seqs = [m.seq for t, _, _, m in read_messages(bag, [BENCH_TOPIC])]
    unique = set(seqs)
    stats = json.loads((bag / "recorder_stats.json").read_text())
    res.update({"sent": sent["sent"], "publish_s": sent["seconds"], "rate_hz": sent["rate_hz"],
                "max_behind_schedule_s": sent["max_behind_schedule_s"], "all_acked": sent["all_acked"],
                "recorded": len(unique), "in_bag": len(seqs), "duplicates": len(seqs) - len(unique),
                "lost": len(set(range(sent["sent"])) - unique),
                "foreign": len(unique - set(range(sent["sent"]))),
                "recorder_count": stats["topics"].get(BENCH_TOPIC, 0),
                "in_order": seqs == sorted(seqs)})
    return res


def _print_recorder(runs: list[dict[str, Any]], seconds: float, rate: float) -> None:
    r = runs[-1]
    med = lambda key: _median([x[key] for x in runs])  # noqa: E731
    rep = f" (median of {len(runs)})" if len(runs) > 1 else ""
    print(f"recorder: PoseEstimate at {rate:g} Hz for {seconds:g} s on {BENCH_TOPIC}, "
          "the real recorder process (--all-grasp-eval)")
    print(f"  sent        {r['sent']}   (publisher's publish() calls; all acknowledged: {r['all_acked']})")
    print(f"  recorded    {r['recorded']}   (distinct seq in the closed bag; recorder's own count "
          f"{r['recorder_count']})")
    print(f"  lost        {r['lost']}   (every run: {[x['lost'] for x in runs]})")
    print(f"  duplicates  {r['duplicates']}, in order: {r['in_order']}")
    print(f"  rate        {med('rate_hz'):.1f} msg/s achieved{rep}; publisher at most "
          f"{med('max_behind_schedule_s') * 1e3:.1f} ms behind schedule")
    print(f"  recorder    peak RSS {med('recorder_peak_rss_mib'):.0f} MiB{rep}")


def recorder_main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="grasp-eval bench recorder",
                                 description="the recorder at 1 kHz, counted from both ends")
    ap.add_argument("--seconds", type=float, default=60.0, help="how long to publish (default 60)")
    ap.add_argument("--rate", type=float, default=1000.0, help="messages per second (default 1000)")
    ap.add_argument("--repeat", type=int, default=1, help="runs; figures are medians (default 1)")
    ap.add_argument("--work", type=Path, help="where the bag goes (default: a temp dir)")
    ap.add_argument("--out", type=Path, help="write the figures as JSON")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench_recorder_") as tmp:
        work = args.work or Path(tmp)
        runs = []
        for i in range(args.repeat):
            res = recorder_once(work, args.seconds, args.rate)
            if "error" in res:
                print(f"recorder bench: run {i + 1} failed: {res['error']}", file=sys.stderr)
                return 1
            runs.append(res)
        _print_recorder(runs, args.seconds, args.rate)
    if args.out:
        args.out.write_text(json.dumps(runs, indent=2))
    ok = all(r["lost"] == 0 and r["duplicates"] == 0 and r["recorder_code"] == 0 for r in runs)
    return 0 if ok else 1


# ================================================================ entry point

COMMANDS = {"live-burst": live_burst_main, "recorder": recorder_main,
            "burst-publisher": burst_publisher_main, "seq-publisher": seq_publisher_main}


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in COMMANDS:
        print(f"usage: python -m grasp_eval.bench_load {{{','.join(COMMANDS)}}} [options]\n\n{__doc__}",
              file=sys.stderr)
        return 2
    return COMMANDS[argv[0]](argv[1:])


if __name__ == "__main__":
    sys.exit(main())
