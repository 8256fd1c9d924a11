"""Live mode end to end with real processes: the bridge plays a dataset as a camera, two
example estimators answer on their own topics (one also sends bad estimates), a simulator
worker and the metrics node evaluate; the run ends by itself.

Checked: every visible GT instance of every frame is evaluated exactly once per gripper;
the injected wrong stamps, NaN poses and duplicates are rejected and counted (stats file and
RunStatus); the camera stream carries the dataset's intrinsics, the frame schedule's
stamps and the RGB images where the dataset has them; each PoseEstimate carries its
frame's stamp and camera frame.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest

from grasp_eval.graph import Graph, Proc
from grasp_eval_core.bop import BopDataset
from grasp_eval_core.demo_dataset import make_demo_dataset
from pose_estimate_bridge.live import NS, frame_list, stamp_ns
from grasp_eval_core.trials import read_trials

pytestmark = pytest.mark.ros

FPS = 4.0
MIN_VISIB = 0.9  # the demo dataset (seed 0) then has hidden instances of objects 2 and 4
INJECT = 2
TOPICS = {"/test_live/obj2": 2, "/test_live/obj4": 4}
IMAGE_SIZE = (64, 48)  # small RGB images for scene 48 (the demo dataset has none)


def _add_images(ds: BopDataset, scene_id: int) -> dict[int, np.ndarray]:
    from PIL import Image

    rgb_dir = ds.split_dir / f"{scene_id:06d}" / "rgb"
    rgb_dir.mkdir()
    images = {}
    for im_id in ds.image_ids(scene_id):
        pixels = np.random.default_rng(im_id).integers(0, 256, (IMAGE_SIZE[1], IMAGE_SIZE[0], 3),
                                                        dtype=np.uint8)
        Image.fromarray(pixels).save(rgb_dir / f"{im_id:06d}.png")
        images[im_id] = pixels
    return images


class Listener:
    """The test's own node: records the camera stream, PoseEstimates and RunStatus."""

    def __init__(self, run_id: str) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import CameraInfo, Image

        from grasp_eval_msgs.msg import PoseEstimate, RunStatus
        from grasp_eval_ros.topics import QOS_LATCHED, QOS_RELIABLE, TOPIC_CAMERA_INFO, TOPIC_ESTIMATES, TOPIC_IMAGE, TOPIC_RUN_STATUS

        self.context = rclpy.Context()
        self.context.init()
        self.node = rclpy.create_node("test_live_listener", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.infos: list = []
        self.images: list = []
        self.estimates: dict[str, object] = {}
        self.status = None
        camera_qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE,
                                history=HistoryPolicy.KEEP_LAST)
        self.node.create_subscription(CameraInfo, TOPIC_CAMERA_INFO, self.infos.append, camera_qos)
        self.node.create_subscription(Image, TOPIC_IMAGE, self.images.append, camera_qos)
        self.node.create_subscription(PoseEstimate, TOPIC_ESTIMATES,
                                      lambda m: self.estimates.setdefault(m.pose_pair_id, m), QOS_RELIABLE)

        def on_status(msg: RunStatus) -> None:
            if msg.run_id == run_id:
                self.status = msg

        self.node.create_subscription(RunStatus, TOPIC_RUN_STATUS, on_status, QOS_LATCHED)
        from grasp_eval_ros.readiness import Readiness

        # The bridge waits for this announcement: nobody misses the first estimates.
        self.readiness = Readiness(self.node, run_id, [TOPIC_ESTIMATES, TOPIC_RUN_STATUS])
        self.readiness.announce()

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        self.node.destroy_node()
        self.context.try_shutdown()


def test_live_run_evaluates_each_frame_once_and_counts_rejections(tmp_path: Path) -> None:
    root = make_demo_dataset(tmp_path / "data")
    ds = BopDataset(root)
    images = _add_images(ds, 48)
    frames = frame_list(ds)
    run_id, run_dir = "live-test", tmp_path / "run"
    trials_csv, stats_file = run_dir / "trials.csv", run_dir / "live_stats.json"

    graph = Graph(run_dir)
    graph.add(Proc("metrics", "metrics_node.node",
                   {"run_id": run_id, "dataset": str(root), "trials_csv": str(trials_csv),
                    "report_dir": str(run_dir / "report"), "wait_for_nodes": ["test_live_listener"]}))
    graph.add(Proc("worker", "mujoco_grasp_sim.node",
                   {"worker_name": "w0", "run_id": run_id, "dataset": str(root),
                    "grippers": ["parallel"], "capacity": 1, "wait_for_nodes": ["metrics", "bridge"]}))
    for i, (topic, obj_id) in enumerate(TOPICS.items()):
        extra = ["--dataset", str(root), "--topic", topic, "--obj-id", str(obj_id), "--fps", str(FPS),
                 "--noise-mm", "3", "--noise-deg", "1", "--seed", str(i)]
        if i == 0:
            extra += ["--inject-bad", str(INJECT)]
        graph.add(Proc(f"estimator_{obj_id}", "pose_estimate_bridge.example_estimator", {},
                       extra_args=extra, ros_args=False))
    graph.add(Proc("bridge", "pose_estimate_bridge.node",
                   {"source": "live", "run_id": run_id, "dataset": str(root), "grippers": ["parallel"],
                    "estimator": "example", "min_visib": MIN_VISIB, "window": 2,
                    "estimate_topics": [f"{t}={o}" for t, o in TOPICS.items()],
                    "fps": FPS, "grace_s": 2.0, "start_delay_s": 0.5,
                    # the metrics node and this test announce themselves, so that nobody
                    # misses an estimate; both estimators and this test on the camera, so
                    # that nobody misses frame 0.
                    "wait_for_nodes": ["metrics", "test_live_listener"],
                    "min_camera_subscribers": 3,
                    "stats_file": str(stats_file)}))
    graph.write_params()

    listener = Listener(run_id)
    t0 = time.monotonic()
    try:
        for name in graph.procs:
            graph.start(name)
        bridge, metrics = graph.procs["bridge"], graph.procs["metrics"]
        while time.monotonic() - t0 < 80 and (bridge.alive or metrics.alive):
            listener.spin(0.2)
            for name in ("worker", "estimator_2", "estimator_4"):
                assert graph.procs[name].returncode in (None, 0), graph.procs[name].tail()
        listener.spin(0.5)
        elapsed = time.monotonic() - t0
        assert bridge.returncode == 0, bridge.tail(40)
        assert metrics.returncode == 0, metrics.tail(40)
        for name in ("estimator_2", "estimator_4"):
            assert graph.procs[name].popen.wait(timeout=15) == 0, graph.procs[name].tail()
    finally:
        graph.stop(list(graph.procs), timeout_s=10)
        graph.close()
        listener.close()
    print(f"live run: {len(frames)} frames at {FPS} fps, finished in {elapsed:.1f} s")

    # -- every visible GT instance of each estimated object: one trial per gripper ----------
    expected, hidden = set(), 0
    for scene_id, im_id in frames:
        for g in ds.gt(scene_id, im_id):
            if g.obj_id in TOPICS.values():
                if g.visib_fract >= MIN_VISIB:
                    expected.add((scene_id, im_id, g.obj_id, g.gt_id, "parallel"))
                else:
                    hidden += 1
    assert len(expected) >= 10
    rows = read_trials(trials_csv)
    keys = [(r.scene_id, r.im_id, r.obj_id, r.gt_id, r.gripper) for r in rows]
    assert len(keys) == len(set(keys)), "a trial was evaluated twice"
    assert set(keys) == expected
    assert all(r.estimator == "example" and r.success is not None for r in rows)
    for r in rows:  # the estimate is the GT plus the example's small noise, in mm
        assert 0 < np.linalg.norm(r.est_t - r.gt_t) < 30

    # -- rejections: the injected ones, and estimates of hidden instances -------------------
    first_obj2 = [(s, i) for s, i in frames if any(g.obj_id == 2 for g in ds.gt(s, i))][:INJECT]
    dup_hidden = sum(1 for s, i in first_obj2
                     if [g for g in ds.gt(s, i) if g.obj_id == 2][0].visib_fract < MIN_VISIB)
    stats = json.loads(stats_file.read_text())
    assert stats["finished"] and stats["frames_published"] == len(frames)
    assert stats["paired"] == len(expected) == stats["pose_pairs_done"]
    assert stats["rejected"]["unknown_stamp"] == INJECT
    assert stats["rejected"]["malformed"] == INJECT
    assert stats["rejected"]["duplicate"] == INJECT - dup_hidden
    assert stats["rejected"]["below_min_visib"] == hidden + dup_hidden
    assert stats["rejected_total"] == 3 * INJECT + hidden
    assert stats["estimates_received"] == stats["paired"] + stats["rejected_total"]
    assert listener.status is not None and listener.status.state == 2  # STATE_DONE
    assert listener.status.estimates_rejected == stats["rejected_total"]

    # -- the camera stream ---------------------------------------------------------------------
    assert len(listener.infos) == len(frames)
    stamps = [stamp_ns(m.header.stamp.sec, m.header.stamp.nanosec) for m in listener.infos]
    assert [s - stamps[0] for s in stamps] == [round(k * NS / FPS) for k in range(len(frames))]
    by_stamp = dict(zip(stamps, frames))
    for info, (scene_id, im_id) in zip(listener.infos, frames):
        assert info.header.frame_id == "camera"
        np.testing.assert_allclose(np.asarray(info.k).reshape(3, 3), ds.camera(scene_id, im_id).K)
        assert (info.width, info.height) == (IMAGE_SIZE if scene_id == 48 else (640, 480))
    assert len(listener.images) == len(images)
    for img in listener.images:
        scene_id, im_id = by_stamp[stamp_ns(img.header.stamp.sec, img.header.stamp.nanosec)]
        assert scene_id == 48 and img.encoding == "rgb8" and (img.width, img.height) == IMAGE_SIZE
        pixels = np.frombuffer(bytes(img.data), dtype=np.uint8).reshape(IMAGE_SIZE[1], IMAGE_SIZE[0], 3)
        np.testing.assert_array_equal(pixels, images[im_id])

    # -- each PoseEstimate carries its frame's stamp and camera frame --------------------------
    assert len(listener.estimates) == len(expected)
    for msg in listener.estimates.values():
        frame = by_stamp[stamp_ns(msg.header.stamp.sec, msg.header.stamp.nanosec)]
        assert frame == (msg.scene_id, msg.im_id) and msg.header.frame_id == "camera"
