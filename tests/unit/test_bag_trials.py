"""The trials table rebuilt from a bag: a result whose estimate is not in the bag (recorder
started late or cut off) is reported from the pose pair the result carries; a bag recorded
before the pose pair id fields were renamed reads as a bag of today."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from grasp_eval_ros.topics import TOPIC_ESTIMATES, TOPIC_TRIAL_METRICS, TOPIC_TRIAL_RESULTS
from grasp_eval_core.ids import PosePairId
from grasp_eval_core.trials import PosePair

K = np.array([[1066.8, 0.0, 312.99], [0.0, 1067.5, 241.31], [0.0, 0.0, 1.0]])


def pair(im_id: int) -> PosePair:
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    return PosePair(estimator="est", dataset="ycbv", scene_id=48, im_id=im_id, obj_id=2, gt_id=0,
                    score=-1.5, visib_fract=0.75, gt_R=R, gt_t=[10.0, -20.0, 800.0],
                    est_R=R, est_t=[12.0, -19.0, 800.0 + im_id])


def write_bag(path: Path, estimates: list, results: list) -> None:
    from rclpy.serialization import serialize_message

    from grasp_eval.recorder import BagWriter

    writer = BagWriter(path)
    writer.add_topic(TOPIC_ESTIMATES, "grasp_eval_msgs/msg/PoseEstimate")
    writer.add_topic(TOPIC_TRIAL_RESULTS, "grasp_eval_msgs/msg/GraspTrialResult")
    t = 10**18
    for topic, msgs in ((TOPIC_ESTIMATES, estimates), (TOPIC_TRIAL_RESULTS, results)):
        for msg in msgs:
            t += 1
            writer.write(topic, serialize_message(msg), t)
    writer.close()


def result(estimate, gripper: str, success: bool, *, carry_pair: bool = True):
    from grasp_eval_msgs.msg import GraspTrialResult

    out = GraspTrialResult()
    out.run_id, out.pose_pair_id, out.seq = estimate.run_id, estimate.pose_pair_id, estimate.seq
    out.trial_id, out.gripper = str(PosePairId.parse(estimate.pose_pair_id).trial(gripper)), gripper
    out.status, out.success = GraspTrialResult.STATUS_OK, success
    out.fail_stage = "" if success else "nothing_grasped"
    out.final_deviation = 0.002
    if carry_pair:
        out.pose_pair = estimate
    return out


def test_result_without_its_estimate_uses_its_own_pose_pair(tmp_path: Path) -> None:
    from grasp_eval.bag_trials import trials_from_bag
    from grasp_eval_ros.messages import pose_estimate_msg

    est = [pose_estimate_msg(pair(i), K, run_id="r", seq=i, grippers=["parallel"]) for i in range(3)]
    # Only pair 1's estimate was recorded; pair 2's result carries no pose pair (nothing to
    # report it with).
    write_bag(tmp_path / "bag", [est[1]],
              [result(est[0], "parallel", True), result(est[1], "parallel", False),
               result(est[2], "parallel", True, carry_pair=False)])
    rows = trials_from_bag(tmp_path / "bag")
    assert [r.im_id for r in rows] == [0, 1]  # the run's order: by sequence number
    assert rows[0] == pair(0).trial("parallel", success=True, fail_stage=None,
                                    final_dev_mm=rows[0].final_dev_mm)
    assert rows[0].final_dev_mm == 0.002 / 1e-3
    assert rows[1].success is False and rows[1].fail_stage == "nothing_grasped"


# -- bags recorded before grasp_eval_msgs 0.2.0 (PoseEstimate/TrialMetrics.trial_id) ----------

OLD_NAMED = ("PoseEstimate", "TrialMetrics")  # their pose_pair_id was named trial_id


def old_typestore():
    """Jazzy's types plus our messages as they were before the rename (GraspTrialResult
    only changed through the PoseEstimate it carries)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    from grasp_eval_ros import bag as bagmod

    ts = get_typestore(Stores.ROS2_JAZZY)
    for name in OLD_NAMED + ("GraspTrialResult",):
        text = bagmod.find_msg_file(f"grasp_eval_msgs/msg/{name}").read_text(encoding="utf-8")
        if name in OLD_NAMED:
            assert text.count("string pose_pair_id ") == 1, name
            text = text.replace("string pose_pair_id ", "string trial_id     ")
        ts.register(get_types_from_msg(text, f"grasp_eval_msgs/msg/{name}"))
    return ts


def write_schema_bag(path: Path, typestore, messages: list[tuple[str, str, object]], t0: int) -> None:
    """A bag whose schemas and type hashes are `typestore`'s; each rclpy message is stored
    as that typestore's CDR of it (what a recorder of that version wrote)."""
    from rclpy.serialization import serialize_message
    from rosbags.rosbag2 import StoragePlugin, Writer

    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    conns = {}
    for i, (topic, name, msg) in enumerate(messages):
        msgtype = f"grasp_eval_msgs/msg/{name}"
        if topic not in conns:
            conns[topic] = writer.add_connection(topic, msgtype, typestore=typestore)
        decoded = typestore.deserialize_cdr(serialize_message(msg), msgtype)
        writer.write(conns[topic], t0 + i, bytes(typestore.serialize_cdr(decoded, msgtype)))
    writer.close()


def one_run(im_id: int, te_m: float) -> list[tuple[str, str, object]]:
    from grasp_eval_msgs.msg import TrialMetrics
    from grasp_eval_ros.messages import pose_estimate_msg

    est = pose_estimate_msg(pair(im_id), K, run_id="r", seq=im_id, grippers=["parallel"])
    metrics = TrialMetrics()
    metrics.run_id, metrics.pose_pair_id, metrics.translation_error = "r", est.pose_pair_id, te_m
    return [(TOPIC_ESTIMATES, "PoseEstimate", est), (TOPIC_TRIAL_METRICS, "TrialMetrics", metrics),
            (TOPIC_TRIAL_RESULTS, "GraspTrialResult", result(est, "parallel", True))]


def test_a_bag_with_the_old_field_names_reads_as_today(tmp_path: Path) -> None:
    from rosbags.highlevel import AnyReader

    from grasp_eval_ros import bag as bagmod
    from grasp_eval.bag_trials import trials_from_bag
    from pose_estimate_bridge.replay import replay_queue

    ts = old_typestore()
    assert "trial_id" in ts.types["grasp_eval_msgs/msg/PoseEstimate"].__dataclass_fields__
    assert "pose_pair_id" not in ts.types["grasp_eval_msgs/msg/TrialMetrics"].__dataclass_fields__
    bag = tmp_path / "old"
    write_schema_bag(bag, ts, one_run(1, 0.004) + one_run(2, 0.006), 10**18)
    with AnyReader([bag]) as reader:  # the bag really is of the old schema
        schemas = {c.msgtype: c.msgdef.data for c in reader.connections}
    assert "string trial_id" in schemas["grasp_eval_msgs/msg/PoseEstimate"]
    assert "string pose_pair_id" not in schemas["grasp_eval_msgs/msg/TrialMetrics"]

    # report / bag tools: pose pairs, outcomes and metrics found by their ids.
    rows = trials_from_bag(bag)
    assert [str(r.id) for r in rows] == ["est/ycbv/48/1/2/0/parallel", "est/ycbv/48/2/2/0/parallel"]
    assert [r.te_mm for r in rows] == [4.0, 6.0] and rows[0].success is True
    assert rows[1].pose_pair == pair(2)
    # replay: the recorded estimates, as rclpy messages of today's type, keyed by their id.
    queue = replay_queue((t, m) for _, _, t, m in bagmod.read_ros_messages(bag, [TOPIC_ESTIMATES]))
    assert [m.pose_pair_id for _, _, m in queue] == ["est/ycbv/48/1/2/0", "est/ycbv/48/2/2/0"]
    # the typestore reader (no rclpy): today's field names too.
    decoded = [m for _, _, _, m in bagmod.read_messages(bag, [TOPIC_TRIAL_METRICS])]
    assert [m.pose_pair_id for m in decoded] == ["est/ycbv/48/1/2/0", "est/ycbv/48/2/2/0"]


def test_an_old_run_resumed_after_the_rename_reads_whole(tmp_path: Path) -> None:
    """Segment 0 recorded with the old schema, segment 1 with today's, merged into one bag."""
    from grasp_eval_ros import bag as bagmod
    from grasp_eval.bag_trials import trials_from_bag
    from grasp_eval.run_bag import merge_segments

    run = tmp_path / "run"
    run.mkdir()
    write_schema_bag(run / ".segment_0", old_typestore(), one_run(1, 0.004), 10**18)
    merge_segments(run)
    write_schema_bag(run / ".segment_1", bagmod.open_typestore(), one_run(2, 0.006), 10**18 + 100)
    merge_segments(run)
    rows = trials_from_bag(run)
    assert [str(r.id) for r in rows] == ["est/ycbv/48/1/2/0/parallel", "est/ycbv/48/2/2/0/parallel"]
    assert [r.te_mm for r in rows] == [4.0, 6.0]
