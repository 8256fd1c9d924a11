"""The bag layer without ROS processes: typestore registration of our own message types,
schemas as Foxglove needs them, CDR compatible with rclpy's, QoS matching, and repair of
a bag written by the recorder's writer and cut short."""
from __future__ import annotations

import json
import random
from pathlib import Path

import numpy as np
import pytest
import yaml

from grasp_eval_ros import bag as bagmod
from grasp_eval_core.errors import InputError

REPO_ROOT = Path(__file__).resolve().parents[2]
OWN_TYPES = [f"grasp_eval_msgs/msg/{p.stem}"
             for p in sorted((REPO_ROOT / "src" / "grasp_eval_msgs" / "msg").glob("*.msg"))]


def test_own_types_are_registered_with_definitions() -> None:
    ts = bagmod.open_typestore()
    assert len(OWN_TYPES) >= 7
    for msgtype in [*OWN_TYPES, "tf2_msgs/msg/TFMessage"]:
        assert msgtype in ts.fielddefs, msgtype
        text = bagmod.schema_text(msgtype)
        assert text.strip(), msgtype
    # The .msg field names, in order, are the typestore's fields.
    for msgtype in OWN_TYPES:
        src = (REPO_ROOT / "src" / "grasp_eval_msgs" / "msg" / f"{msgtype.split('/')[-1]}.msg")
        names = [line.split("#")[0].split()[1] for line in src.read_text().splitlines()
                 if line.split("#")[0].strip() and "=" not in line.split("#")[0]]
        assert [f for f, _ in ts.fielddefs[msgtype][1]] == names, msgtype


def test_schema_text_carries_dependencies_and_constants() -> None:
    text = bagmod.schema_text("grasp_eval_msgs/msg/GraspTrialResult")
    assert "uint8 STATUS_ERROR=1" in text.replace(" = ", "=")
    for dep in ("std_msgs/Header", "builtin_interfaces/Time", "geometry_msgs/Pose",
                "geometry_msgs/Point", "geometry_msgs/Quaternion"):
        assert f"MSG: {dep}\n" in text, dep
    summary = bagmod.schema_text("grasp_eval_msgs/msg/EvalSummary")
    assert "MSG: grasp_eval_msgs/EvalSummaryRow\n" in summary


def test_type_hashes_match_the_built_interfaces() -> None:
    """rosbags' RIHS01 of each type equals the one rosidl generated (metadata.yaml and
    `ros2 bag play` rely on it)."""
    share = REPO_ROOT / "ros2_ws" / "install" / "share"
    ts = bagmod.open_typestore()
    for msgtype in [*OWN_TYPES, "tf2_msgs/msg/TFMessage"]:
        pkg, _, name = msgtype.split("/")
        desc = json.loads((share / pkg / "msg" / f"{name}.json").read_text())
        built = {h["type_name"]: h["hash_string"] for h in desc["type_hashes"]}
        assert ts.hash_rihs01(msgtype) == built[msgtype], msgtype


def test_cdr_of_rclpy_decodes_with_the_typestore() -> None:
    from rclpy.serialization import deserialize_message, serialize_message

    from grasp_eval_msgs.msg import PoseEstimate

    msg = PoseEstimate()
    msg.header.frame_id, msg.header.stamp.sec, msg.header.stamp.nanosec = "camera", 12, 345
    msg.pose_pair_id, msg.seq, msg.grippers = "a/b/1/2/3/0", 2**40 + 3, ["parallel", "underactuated"]
    msg.gt_id, msg.score, msg.camera_k = -1, 0.25, [float(i) + 0.5 for i in range(9)]
    msg.estimate.position.y, msg.ground_truth.orientation.z = -0.125, 1.0
    raw = serialize_message(msg)
    ts = bagmod.open_typestore()
    dec = ts.deserialize_cdr(raw, "grasp_eval_msgs/msg/PoseEstimate")
    assert (dec.header.frame_id, dec.header.stamp.sec, dec.header.stamp.nanosec) == ("camera", 12, 345)
    assert (dec.pose_pair_id, dec.seq, dec.grippers, dec.gt_id, dec.score) == (
        msg.pose_pair_id, msg.seq, msg.grippers, -1, 0.25)
    assert np.array_equal(dec.camera_k, msg.camera_k)
    assert dec.estimate.position.y == -0.125 and dec.ground_truth.orientation.z == 1.0
    # And back: typestore CDR is what rclpy reads.
    again = deserialize_message(bytes(ts.serialize_cdr(dec, "grasp_eval_msgs/msg/PoseEstimate")),
                                PoseEstimate)
    assert again == msg


def test_unknown_type_is_an_input_error() -> None:
    with pytest.raises(InputError, match="no_such_pkg/msg/Nope"):
        bagmod.ensure_type("no_such_pkg/msg/Nope")


def test_subscription_qos_matches_every_publisher() -> None:
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    from grasp_eval.recorder import subscription_qos
    from grasp_eval_ros.topics import QOS_BEST_EFFORT, QOS_LATCHED, QOS_RELIABLE

    latched = subscription_qos([QOS_LATCHED, QOS_LATCHED])
    assert latched.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert latched.reliability == ReliabilityPolicy.RELIABLE
    mixed = subscription_qos([QOS_LATCHED, QOS_RELIABLE])
    assert mixed.durability == DurabilityPolicy.VOLATILE
    assert mixed.reliability == ReliabilityPolicy.RELIABLE
    lossy = subscription_qos([QOS_RELIABLE, QOS_BEST_EFFORT])
    assert lossy.reliability == ReliabilityPolicy.BEST_EFFORT


def _pose_cdr(ts, i: int) -> bytes:
    T = ts.types
    msg = T["geometry_msgs/msg/PoseStamped"](
        header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=i, nanosec=0),
                                        frame_id="camera"),
        pose=T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=float(i), y=0.0, z=0.0),
            orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)))
    return bytes(ts.serialize_cdr(msg, "geometry_msgs/msg/PoseStamped"))


def _write_bag(path: Path, n: int, flush_every: int) -> None:
    from grasp_eval.recorder import BagWriter

    writer = BagWriter(path, {"seed": 7})
    writer.add_topic("/grasp_eval/pose/estimated", "geometry_msgs/msg/PoseStamped")
    for i in range(n):
        writer.write("/grasp_eval/pose/estimated", _pose_cdr(writer.typestore, i), 10**18 + i)
        if (i + 1) % flush_every == 0:
            writer.flush()
    writer.close()


def test_bag_writer_round_trip_and_run_info(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    _write_bag(bag, 50, 10)
    msgs = list(bagmod.read_messages(bag, ["/grasp_eval/pose/estimated"]))
    assert [m.header.stamp.sec for _, _, _, m in msgs] == list(range(50))
    assert [t for _, _, t, _ in msgs] == [10**18 + i for i in range(50)]
    assert bagmod.topic_counts(bag) == {"/grasp_eval/pose/estimated": 50, "/grasp_eval/run_info": 1}
    assert bagmod.run_info(bag) == {"seed": 7}
    (bag / "run.json").unlink()  # falls back to metadata.yaml's custom_data
    assert bagmod.run_info(bag) == {"seed": 7}
    assert json.loads((bag / "recorder_stats.json").read_text())["messages"] == 51


def test_repair_of_a_cut_bag_keeps_a_prefix(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    _write_bag(bag, 200, 20)  # 10 flushed chunks
    data = next(bag.glob("*.mcap")).read_bytes()
    rng = random.Random(5)
    kept_counts = []
    for k in range(5):
        cut = rng.randrange(len(data) // 4, len(data))
        broken = tmp_path / f"b{k}" / "bag"
        broken.mkdir(parents=True)
        (broken / "bag.mcap").write_bytes(data[:cut])
        with pytest.raises(InputError, match="repair"):
            list(bagmod.read_messages(broken))
        bagmod.repair(broken)
        secs = [m.header.stamp.sec for _, _, _, m in bagmod.read_messages(
            broken, ["/grasp_eval/pose/estimated"])]
        assert secs == list(range(len(secs)))
        kept_counts.append(len(secs))
        bagmod.repair(broken)  # repairing twice starts again from the original file
        assert sum(bagmod.topic_counts(broken).values()) == len(secs) + 1
    assert max(kept_counts) > 0
    # A cut after the data section (in the summary) loses nothing.
    full = tmp_path / "full" / "bag"
    full.mkdir(parents=True)
    (full / "bag.mcap").write_bytes(data[:-20])
    out = tmp_path / "full_repaired"
    bagmod.repair(full, out)
    assert bagmod.topic_counts(out)["/grasp_eval/pose/estimated"] == 200


def test_repair_without_mcap_is_an_input_error(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no .mcap"):
        bagmod.repair(tmp_path)


def test_segments_merge_into_one_bag_even_after_a_cut_off_merge(tmp_path: Path) -> None:
    """Each recorder (re)start writes a segment; merging moves them into one split bag.
    A merge cut off after moving the file, or after rewriting metadata.yaml, is done again
    next time without losing or listing anything twice; a segment whose recorder died is
    repaired first."""
    from grasp_eval.run_bag import mcap_files, merge_segments

    run = tmp_path / "myrun"
    _write_bag(run / ".segment_0", 30, 10)
    merge_segments(run)
    _write_bag(run / ".segment_1", 20, 10)
    # Cut off after the move: the file is in the run dir, the segment still lists it.
    (seg1_file,) = (run / ".segment_1").glob("*.mcap")
    seg1_file.rename(run / "myrun_1.mcap")
    merge_segments(run)
    # Cut off after metadata.yaml was rewritten, before the segment was removed.
    _write_bag(run / ".segment_2", 10, 10)
    import shutil

    saved = tmp_path / "seg2_copy"
    shutil.copytree(run / ".segment_2", saved)
    merge_segments(run)
    shutil.copytree(saved, run / ".segment_2")
    for f in (run / ".segment_2").glob("*.mcap"):
        f.unlink()
    merge_segments(run)
    # A recorder killed mid-write: no metadata.yaml, a truncated MCAP.
    _write_bag(run / ".segment_3", 40, 10)
    (seg3_file,) = (run / ".segment_3").glob("*.mcap")
    data = seg3_file.read_bytes()
    (run / ".segment_3" / "metadata.yaml").unlink()
    seg3_file.write_bytes(data[: len(data) // 2])
    events = merge_segments(run)
    assert any(e.startswith("repaired .segment_3") for e in events), events

    assert not list(run.glob(".segment_*"))
    assert [p.name for p in mcap_files(run)] == [f"myrun_{k}.mcap" for k in range(4)]
    info = yaml.safe_load((run / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["relative_file_paths"] == [f"myrun_{k}.mcap" for k in range(4)]
    secs = [m.header.stamp.sec for _, _, _, m in bagmod.read_messages(run, ["/grasp_eval/pose/estimated"])]
    assert secs[:60] == list(range(30)) + list(range(20)) + list(range(10))
    assert 0 < len(secs) - 60 < 40 and secs[60:] == list(range(len(secs) - 60))  # a prefix of the cut one
    assert bagmod.topic_counts(run)["/grasp_eval/pose/estimated"] == len(secs)
