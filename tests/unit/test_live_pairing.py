"""Live mode's pure core: the frame schedule, estimate-to-GT pairing and its rejections."""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from grasp_eval_core.bop import BopDataset
from grasp_eval_core.errors import InputError
from pose_estimate_bridge.live import (NS, FramePlayer, LiveEstimate, LivePairing, RejectionLog,
                                       frame_list, parse_estimate_topics, stamp_ns, stamp_parts,
                                       write_stats)
from grasp_eval_core.se3 import pos_quat_xyzw, make_T

I9 = [1, 0, 0, 0, 1, 0, 0, 0, 1]
K9 = [1066.778, 0, 312.9869, 0, 1067.487, 241.3109, 0, 0, 1]
START = 1_700_000_000 * NS + 123_456_789
IDENTITY_Q = (0.0, 0.0, 0.0, 1.0)


def make_dataset(root: Path, scenes: dict[int, dict[int, list[tuple[int, tuple, float]]]],
                 targets: list[tuple[int, int, int]] | None = None) -> BopDataset:
    """scenes {scene_id: {im_id: [(obj_id, t_mm, visib_fract), ...]}}; objects 1-3 exist."""
    (root / "models").mkdir(parents=True)
    info = {str(o): {"diameter": 100.0, "min_x": -10, "min_y": -10, "min_z": -10,
                     "size_x": 20, "size_y": 20, "size_z": 20} for o in (1, 2, 3)}
    (root / "models" / "models_info.json").write_text(json.dumps(info))
    for scene_id, images in scenes.items():
        d = root / "test" / f"{scene_id:06d}"
        d.mkdir(parents=True)
        gt = {str(i): [{"cam_R_m2c": I9, "cam_t_m2c": list(t), "obj_id": o} for o, t, _ in insts]
              for i, insts in images.items()}
        gi = {str(i): [{"visib_fract": v} for *_, v in insts] for i, insts in images.items()}
        cam = {str(i): {"cam_K": K9} for i in images}
        for name, data in (("scene_gt", gt), ("scene_gt_info", gi), ("scene_camera", cam)):
            (d / f"{name}.json").write_text(json.dumps(data))
    if targets is not None:
        (root / "test_targets_bop19.json").write_text(json.dumps(
            [{"scene_id": s, "im_id": i, "obj_id": o, "inst_count": 1} for s, i, o in targets]))
    return BopDataset(root)


@pytest.fixture
def dataset(tmp_path: Path) -> BopDataset:
    # Scene 1: image 1 has object 1 twice (far apart) and a barely visible object 2;
    # image 2 has object 1 once. Scene 2: image 5 has object 3.
    return make_dataset(tmp_path / "ds", {
        1: {1: [(1, (0, 0, 800), 0.9), (1, (300, 0, 800), 0.8), (2, (0, 200, 900), 0.1)],
            2: [(1, (10, 0, 700), 1.0)]},
        2: {5: [(3, (0, 0, 600), 0.7)]},
    })


def started(dataset: BopDataset, fps: float = 2.0, publish: bool = True) -> tuple[FramePlayer, LivePairing]:
    player = FramePlayer(frame_list(dataset), fps)
    player.start(START)
    pairing = LivePairing(dataset, player, late_after_s=5.0, min_visib=0.5, frame_id="camera")
    if publish:
        for k in range(len(player)):
            pairing.mark_published(k, player.frame(k).stamp_ns)
    return player, pairing


def est(obj_id: int, t_mm, stamp: int, quat=IDENTITY_Q, frame_id: str = "camera",
        estimator: str = "live") -> LiveEstimate:
    return LiveEstimate(obj_id=obj_id, position_m=np.asarray(t_mm, dtype=float) / 1000.0,
                        quat_xyzw=quat, stamp_ns=stamp, estimator=estimator, frame_id=frame_id)


# -- the schedule -------------------------------------------------------------------------------

def test_frame_list_all_images_in_scene_then_image_order(dataset: BopDataset) -> None:
    assert frame_list(dataset) == [(1, 1), (1, 2), (2, 5)]
    assert frame_list(dataset, max_frames=2) == [(1, 1), (1, 2)]


def test_frame_list_targets_keeps_first_appearance_order(tmp_path: Path) -> None:
    ds = make_dataset(tmp_path / "t", {1: {1: [(1, (0, 0, 800), 1.0)], 2: [(1, (0, 0, 800), 1.0)],
                                           3: [(2, (0, 0, 800), 1.0)]}},
                      targets=[(1, 3, 2), (1, 1, 1), (1, 3, 1)])
    assert frame_list(ds, "targets") == [(1, 3), (1, 1)]


def test_frame_list_targets_without_targets_file_is_an_input_error(dataset: BopDataset) -> None:
    with pytest.raises(InputError, match="test_targets_bop19.json"):
        frame_list(dataset, "targets")
    with pytest.raises(InputError, match="'all' or 'targets'"):
        frame_list(dataset, "some")


def test_stamps_are_start_plus_k_over_fps_in_integer_ns(dataset: BopDataset) -> None:
    player = FramePlayer(frame_list(dataset), fps=3.0)
    player.start(START)
    assert [player.frame(k).stamp_ns - START for k in range(3)] == [0, 333_333_333, 666_666_667]
    assert stamp_ns(*stamp_parts(player.frame(2).stamp_ns)) == player.frame(2).stamp_ns


def test_lookup_matches_within_one_microsecond_only(dataset: BopDataset) -> None:
    player = FramePlayer(frame_list(dataset), fps=2.0)
    assert player.lookup(START) is None  # not started: no frame has a stamp yet
    player.start(START)
    s1 = player.frame(1).stamp_ns
    assert player.lookup(s1).index == 1
    assert player.lookup(s1 + 1000).index == 1 and player.lookup(s1 - 1000).index == 1
    assert player.lookup(s1 + 1001) is None
    assert player.lookup(START - NS) is None and player.lookup(START + 10 * NS) is None
    # An estimator that turned the stamp into float seconds and back is still matched.
    as_float = float(s1) / NS
    assert player.lookup(round(as_float * NS)).index == 1


@pytest.mark.parametrize("fps", [0.0, -1.0, math.nan])
def test_bad_fps_is_an_input_error(dataset: BopDataset, fps: float) -> None:
    with pytest.raises(InputError, match="fps"):
        FramePlayer(frame_list(dataset), fps)


# -- pairing -------------------------------------------------------------------------------------

def test_estimate_pairs_with_the_nearest_gt_instance_of_its_frame(dataset: BopDataset) -> None:
    player, pairing = started(dataset)
    s0 = player.frame(0).stamp_ns
    q = pos_quat_xyzw(make_T(np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]]), [0, 0, 0]))[1]
    out = pairing.pair(est(1, (290, 5, 810), s0, quat=q), now_ns=s0 + NS)
    assert out.paired and out.reason is None
    row = out.pose_pair
    assert str(row.id) == f"live/{dataset.name}/1/1/1/1" and not hasattr(row, "gripper")
    np.testing.assert_allclose(row.est_t, [290, 5, 810])          # mm in the row
    np.testing.assert_allclose(row.gt_t, [300, 0, 800])
    np.testing.assert_allclose(row.est_R, [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)
    assert row.visib_fract == 0.8 and row.estimator == "live" and row.dataset == dataset.name
    assert out.frame.index == 0
    # The other instance is still free for a second estimate near it.
    assert pairing.pair(est(1, (5, 0, 800), s0), s0 + NS).pose_pair.gt_id == 0
    assert pairing.counts["paired"] == 2 and pairing.rejected == 0


def test_same_instance_twice_is_a_duplicate(dataset: BopDataset) -> None:
    player, pairing = started(dataset)
    s1 = player.frame(1).stamp_ns
    assert pairing.pair(est(1, (10, 0, 700), s1), s1).paired
    out = pairing.pair(est(1, (12, 0, 700), s1), s1)
    assert out.reason == "duplicate" and not out.paired
    # Another estimator may pair the same instance (its own pose pair).
    assert pairing.pair(est(1, (12, 0, 700), s1, estimator="other"), s1).paired
    assert pairing.counts["duplicate"] == 1 and pairing.counts["paired"] == 2


def test_duplicate_never_steals_the_other_instance(dataset: BopDataset) -> None:
    player, pairing = started(dataset)
    s0 = player.frame(0).stamp_ns
    assert pairing.pair(est(1, (0, 0, 800), s0), s0).pose_pair.gt_id == 0
    assert pairing.pair(est(1, (40, 0, 800), s0), s0).reason == "duplicate"


def test_unknown_stamp(dataset: BopDataset) -> None:
    player, pairing = started(dataset)
    out = pairing.pair(est(1, (0, 0, 800), player.frame(0).stamp_ns + NS // 4), START)
    assert out.reason == "unknown_stamp" and "nearest: frame 0, +0.250000 s" in out.detail
    assert pairing.counts["unknown_stamp"] == 1
    assert player.nearest(player.frame(2).stamp_ns + 10 * NS).index == 2
    assert player.nearest(START - NS).index == 0


def test_a_frame_not_published_yet_has_an_unknown_stamp(dataset: BopDataset) -> None:
    player, pairing = started(dataset, publish=False)
    pairing.mark_published(0, START)
    s1 = player.frame(1).stamp_ns
    assert pairing.pair(est(1, (10, 0, 700), s1), s1).reason == "unknown_stamp"
    pairing.mark_published(1, s1)
    assert pairing.pair(est(1, (10, 0, 700), s1), s1).paired


def test_late_counts_from_when_the_frame_was_published(dataset: BopDataset) -> None:
    player, pairing = started(dataset, publish=False)
    s0 = player.frame(0).stamp_ns
    pairing.mark_published(0, s0 + 2 * NS)  # went out 2 s after its nominal stamp
    assert pairing.pair(est(1, (0, 0, 800), s0), s0 + 7 * NS).paired           # 5 s: in time
    out = pairing.pair(est(1, (300, 0, 800), s0), s0 + 7 * NS + 1)             # just over 5 s
    assert out.reason == "late" and pairing.counts["late"] == 1


@pytest.mark.parametrize("obj_id, why", [(3, "not in scene 1 image 1"), (7, "not in the dataset")])
def test_unknown_object(dataset: BopDataset, obj_id: int, why: str) -> None:
    player, pairing = started(dataset)
    s0 = player.frame(0).stamp_ns
    out = pairing.pair(est(obj_id, (0, 0, 800), s0), s0)
    assert out.reason == "unknown_object" and why in out.detail


@pytest.mark.parametrize("pos, quat, why", [
    ((math.nan, 0, 0.8), IDENTITY_Q, "NaN"),
    ((0, 0, 0.8), (0, 0, math.inf, 1), "NaN"),
    ((0, 0, 0.8), (0, 0, 0, 1.01), "norm"),
    ((0, 0, 0.8), (0, 0, 0, 0), "norm"),
])
def test_malformed_pose(dataset: BopDataset, pos, quat, why: str) -> None:
    player, pairing = started(dataset)
    s0 = player.frame(0).stamp_ns
    e = LiveEstimate(obj_id=1, position_m=pos, quat_xyzw=quat, stamp_ns=s0, estimator="live",
                     frame_id="camera")
    out = pairing.pair(e, s0)
    assert out.reason == "malformed" and why in out.detail
    assert pairing.counts["malformed"] == 1 and pairing.counts["paired"] == 0


def test_examples_of_a_reason_show_each_kind_of_problem_whatever_the_order(dataset: BopDataset) -> None:
    # A flood of one kind first (as a burst over several topics may arrive) must not hide
    # the other kinds of the same reason from the examples.
    player, pairing = started(dataset)
    s0 = player.frame(0).stamp_ns
    for _ in range(5):
        pairing.pair(est(1, (math.nan, 0, 800), s0), s0)
    pairing.pair(est(1, (0, 0, 800), s0, quat=(0, 0, 0, 2.0)), s0)
    pairing.pair(est(1, (0, 0, 800), s0, frame_id="elsewhere"), s0)
    examples = pairing.examples["malformed"]
    assert len(examples) == 3 and pairing.counts["malformed"] == 7
    assert sorted(e.split(" ", 1)[0] for e in examples) == ["NaN", "frame_id", "quaternion"]


def test_slightly_off_quaternion_is_normalised(dataset: BopDataset) -> None:
    player, pairing = started(dataset)
    s0 = player.frame(0).stamp_ns
    out = pairing.pair(est(1, (0, 0, 800), s0, quat=(0, 0, 0, 1.0009)), s0)
    assert out.paired
    np.testing.assert_allclose(out.pose_pair.est_R, np.eye(3), atol=1e-12)


def test_wrong_frame_id_is_malformed_only_when_checked(dataset: BopDataset) -> None:
    player, pairing = started(dataset)
    s0 = player.frame(0).stamp_ns
    out = pairing.pair(est(1, (0, 0, 800), s0, frame_id="base_link"), s0)
    assert out.reason == "malformed" and "base_link" in out.detail
    unchecked = LivePairing(dataset, player, frame_id=None)
    unchecked.mark_published(0, s0)
    assert unchecked.pair(est(1, (0, 0, 800), s0, frame_id="base_link"), s0).paired


def test_below_min_visib(dataset: BopDataset) -> None:
    player, pairing = started(dataset)
    s0 = player.frame(0).stamp_ns
    out = pairing.pair(est(2, (0, 200, 900), s0), s0)
    assert out.reason == "below_min_visib" and pairing.counts["below_min_visib"] == 1


def test_stats_count_every_estimate_once(dataset: BopDataset) -> None:
    player, pairing = started(dataset)
    s0, s2 = player.frame(0).stamp_ns, player.frame(2).stamp_ns
    outcomes = [pairing.pair(e, s2) for e in (
        est(1, (0, 0, 800), s0), est(1, (0, 0, 800), s0), est(3, (0, 0, 600), s2),
        est(3, (0, 0, 600), s2 + 7), est(2, (0, 200, 900), s0), est(1, (0, 0, 800), s0 + NS // 3))]
    reasons = [o.reason for o in outcomes]
    assert reasons == [None, "duplicate", None, "duplicate", "below_min_visib", "unknown_stamp"]
    out = pairing.receive(lambda: est(1, (0, 0, 800), s0), s2, refused=("overflow", "10 wait"))
    assert out.reason == "overflow" and out.detail == "10 wait"
    s = pairing.stats()
    assert s["estimates_received"] == 7 and s["paired"] == 2 and s["rejected_total"] == 5
    assert s["rejected"]["duplicate"] == 2 and s["rejected"]["overflow"] == 1
    assert s["frames_total"] == 3 and s["frames_published"] == 3
    with pytest.raises(ValueError):
        pairing.receive(lambda: est(1, (0, 0, 800), s0), s2, refused=("whatever", ""))
    assert pairing.received == 7   # a programming error is raised, not counted


def test_received_is_paired_plus_rejected_on_mixed_input(dataset: BopDataset) -> None:
    # What the node does with each message, without ROS: every estimate received ends
    # paired or under exactly one reason, also when reading or queueing it fails.
    player, pairing = started(dataset, publish=False)
    s0, s1, s2 = (player.frame(k).stamp_ns for k in range(3))
    pairing.mark_published(0, s0)
    pairing.mark_published(1, s1)
    queued = []

    def bad_message():
        raise AttributeError("'NoneType' object has no attribute 'pose'")

    def queue(outcome):
        if outcome.pose_pair.gt_id == 1:
            raise RuntimeError("queue full")
        queued.append(outcome.pose_pair.id)

    inputs = [
        (lambda: est(1, (0, 0, 800), s0), s0, None),                          # good
        (lambda: est(1, (5, 0, 800), s0), s0, None),                          # duplicate
        (lambda: est(1, (0, 0, 800), s0 + NS // 4), s0, None),                # unknown stamp
        (lambda: est(1, (10, 0, 700), s2), s2, None),                         # frame not played
        (lambda: est(1, (10, 0, 700), s1), s1 + 6 * NS, None),                # late
        (lambda: est(1, (0, 0, 800), s0, quat=(0, 0, 0, 2)), s0, None),       # malformed
        (lambda: est(1, (0, 0, 800), s0, frame_id="base_link"), s0, None),    # malformed
        (lambda: est(2, (0, 200, 900), s0), s0, None),                        # below min_visib
        (lambda: est(7, (0, 0, 800), s0), s0, None),                          # unknown object
        (bad_message, s0, None),                                              # error (reading)
        (lambda: est(1, (300, 0, 800), s0), s0, None),                        # error (queueing)
        (lambda: est(1, (10, 0, 700), s1), s1, None),                         # good
        (lambda: est(1, (10, 0, 700), s1), s1, ("late", "the live input is closed")),
        (lambda: est(1, (10, 0, 700), s1), s1, ("overflow", "1000 pose pairs wait")),
    ]
    outcomes = [pairing.receive(build, now, refused=refused, accept=queue, source="/t")
                for build, now, refused in inputs]
    assert [o.reason for o in outcomes] == [
        None, "duplicate", "unknown_stamp", "unknown_stamp", "late", "malformed", "malformed",
        "below_min_visib", "unknown_object", "error", "error", None, "late", "overflow"]
    assert outcomes[9].detail.startswith("/t: AttributeError(")
    assert outcomes[10].detail == "/t: RuntimeError('queue full')" and not outcomes[10].paired
    s = pairing.stats()
    assert s["estimates_received"] == len(inputs) == 14
    assert s["paired"] == len(queued) == 2
    assert s["rejected_total"] == sum(s["rejected"].values()) == 12
    assert s["estimates_received"] == s["paired"] + sum(s["rejected"].values())
    assert s["rejected"]["error"] == 2 and s["rejected"]["unknown_stamp"] == 2
    assert s["rejected"]["late"] == 2 and s["rejected"]["malformed"] == 2


def test_an_estimate_whose_queueing_failed_leaves_its_instance_free(dataset: BopDataset) -> None:
    # The instance was never evaluated: the next estimate of it pairs, not "duplicate".
    player, pairing = started(dataset, publish=False)
    s0 = player.frame(0).stamp_ns
    pairing.mark_published(0, s0)

    def full(outcome):
        raise RuntimeError("queue full")

    first = pairing.receive(lambda: est(1, (0, 0, 800), s0), s0, accept=full)
    again = pairing.receive(lambda: est(1, (0, 0, 800), s0), s0)
    assert first.reason == "error" and again.paired
    assert pairing.stats()["paired"] == 1 and pairing.stats()["rejected"]["error"] == 1


def test_importing_the_core_imports_no_ros() -> None:
    code = ("import sys, pose_estimate_bridge.live as live; "
            "ros = sorted(m for m in sys.modules if m.split('.')[0] in "
            "('rclpy', 'geometry_msgs', 'sensor_msgs', 'builtin_interfaces', 'grasp_eval_msgs')); "
            "assert not ros, ros; "
            "assert not hasattr(live, 'LiveBridgeNode') and '__getattr__' not in vars(live)")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


# -- helpers --------------------------------------------------------------------------------------

def test_rejection_log_is_rate_limited_per_reason() -> None:
    log = RejectionLog(interval_s=5.0)
    first = log.note("late", "frame 0", now_s=0.0)
    assert first is not None and "late" in first and "frame 0" in first
    lines = [log.note("late", f"frame {i}", now_s=0.001 * i) for i in range(1, 1000)]
    assert lines.count(None) == 999                               # a flood: no line each
    assert log.note("malformed", "NaN", now_s=1.0) is not None    # another reason: its own line
    summary = log.note("late", "frame 1000", now_s=5.0)
    assert summary is not None and "1000 since the last line" in summary
    assert log.flush() == []
    log.note("late", "x", now_s=6.0)
    assert log.flush() == ["1 more estimates rejected (late)"]


def test_parse_estimate_topics(dataset: BopDataset) -> None:
    assert parse_estimate_topics(["/dope/pose_soup=1", "", "/a/b=3"], dataset) == [
        ("/dope/pose_soup", 1), ("/a/b", 3)]
    for bad, why in ((["pose=1"], "expected /TOPIC=OBJ_ID"), (["/a=x"], "not an integer"),
                     (["/a=9"], "not in the dataset"), (["/a=1", "/a=2"], "twice"), ([""], "no estimate")):
        with pytest.raises(InputError, match=why):
            parse_estimate_topics(bad, dataset)


def test_write_stats_round_trips(tmp_path: Path) -> None:
    path = tmp_path / "sub" / "stats.json"
    write_stats(path, {"paired": 3, "rejected": {"late": 1}})
    assert json.loads(path.read_text()) == {"paired": 3, "rejected": {"late": 1}}
    assert not list(path.parent.glob("*.tmp"))
