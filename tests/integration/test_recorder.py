"""The recorder as a real process against a real publisher process (this session's domain).

Checked: every message of every matching topic is in the bag exactly once, unchanged field
by field, read back by two independent readers (rosbags AnyReader and mcap + mcap_ros2);
a latched /tf_static sent before the recorder subscribed is there; a topic that appears
later is picked up; a non-matching topic is not; the run info is stored three ways; a bag
whose recorder was killed, or whose MCAP was cut at a random byte, is repaired into a
readable bag holding a prefix of what was sent.
"""
from __future__ import annotations

import dataclasses
import itertools
import json
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

pytestmark = pytest.mark.ros

N_POSES, N_ESTIMATES, N_RESULTS = 400, 40, 25

PUBLISHER = r'''
import json, sys, time
import rclpy
from rclpy.executors import SingleThreadedExecutor
from geometry_msgs.msg import PoseStamped, TransformStamped
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage
from grasp_eval_msgs.msg import GraspTrialResult, PoseEstimate
from grasp_eval_ros.messages import msg_to_dict
from grasp_eval_ros.runtime import wait_until
from grasp_eval_ros.topics import (QOS_LATCHED, QOS_RELIABLE, TOPIC_ESTIMATES,
    TOPIC_POSE_ESTIMATED, TOPIC_TF_STATIC, TOPIC_TRIAL_RESULTS)

n_poses, n_estimates, n_results, rate, out = (int(sys.argv[1]), int(sys.argv[2]),
                                              int(sys.argv[3]), float(sys.argv[4]), sys.argv[5])
rclpy.init()
node = rclpy.create_node("test_recorder_publisher")
ex = SingleThreadedExecutor()
ex.add_node(node)
spin = lambda dt: ex.spin_once(timeout_sec=dt)
sent = {}

def publish(pub, topic, msg):
    pub.publish(msg)
    sent.setdefault(topic, []).append(msg_to_dict(msg))

# Latched, sent before anyone listens: the recorder must still get it (transient local).
tf_pub = node.create_publisher(TFMessage, TOPIC_TF_STATIC, QOS_LATCHED)
tf = TFMessage()
for child, z in (("camera", 1.25), ("table", 0.0)):
    t = TransformStamped()
    t.header.frame_id, t.child_frame_id = "sim_world", child
    t.header.stamp.sec, t.header.stamp.nanosec = 7, 123456789
    t.transform.translation.z, t.transform.rotation.x, t.transform.rotation.w = z, 0.6, 0.8
    tf.transforms.append(t)
publish(tf_pub, TOPIC_TF_STATIC, tf)
pose_pub = node.create_publisher(PoseStamped, TOPIC_POSE_ESTIMATED, QOS_RELIABLE)
est_pub = node.create_publisher(PoseEstimate, TOPIC_ESTIMATES, QOS_RELIABLE)
other_pub = node.create_publisher(String, "/not_recorded/chatter", QOS_RELIABLE)
pubs = (pose_pub, est_pub, tf_pub)
if not wait_until(lambda: all(p.get_subscription_count() > 0 for p in pubs), 30, spin):
    sys.exit("recorder did not subscribe")
t0 = time.perf_counter()
for i in range(n_poses):
    m = PoseStamped()
    m.header.frame_id = "camera"
    m.header.stamp.sec, m.header.stamp.nanosec = 1000 + i, 17 * i
    m.pose.position.x, m.pose.position.y, m.pose.position.z = 1e-3 * i, -2e-3 * i, 0.8 + 1e-6 * i
    m.pose.orientation.z, m.pose.orientation.w = 0.6, 0.8
    publish(pose_pub, TOPIC_POSE_ESTIMATED, m)
    if i % (n_poses // n_estimates) == 0 and len(sent.get(TOPIC_ESTIMATES, [])) < n_estimates:
        e = PoseEstimate()
        e.header.frame_id, e.run_id, e.seq = "camera", "rec-test", i
        e.pose_pair_id, e.grippers = f"est/ycbv/48/{i}/5/0", ["parallel", "underactuated"]
        e.scene_id, e.im_id, e.obj_id, e.gt_id, e.score = 48, i, 5, -1, 0.5 + i
        e.camera_k = [1066.778, 0.0, 312.9869, 0.0, 1067.487, 241.3109, 0.0, 0.0, float(i)]
        e.estimate.position.x, e.estimate.orientation.w = 0.01 * i, 1.0
        e.ground_truth.position.z, e.ground_truth.orientation.y = 0.9, 1.0
        publish(est_pub, TOPIC_ESTIMATES, e)
    other_pub.publish(String(data=str(i)))
    while time.perf_counter() < t0 + (i + 1) / rate:
        spin(0.0)
# A topic that appears only now: the recorder's graph polling must find it.
res_pub = node.create_publisher(GraspTrialResult, TOPIC_TRIAL_RESULTS, QOS_RELIABLE)
if not wait_until(lambda: res_pub.get_subscription_count() > 0, 30, spin):
    sys.exit("recorder did not subscribe to the late topic")
for i in range(n_results):
    r = GraspTrialResult()
    r.trial_id, r.seq, r.success, r.final_deviation = f"t{i}/parallel", i, i % 3 == 0, 0.001 * i
    r.fail_stage = "" if r.success else "slipped_on_lift"
    r.planned_hand_pose.position.y, r.planned_hand_pose.orientation.w = 0.1 * i, 1.0
    publish(res_pub, TOPIC_TRIAL_RESULTS, r)
for p in (*pubs, res_pub):
    p.wait_for_all_acked()
with open(out, "w") as f:
    json.dump(sent, f)
node.destroy_node()
rclpy.shutdown()
'''


def _plain(obj: object) -> object:
    """A decoded message (rosbags dataclass, mcap_ros2 namespace) as plain data."""
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if dataclasses.is_dataclass(obj):
        # rosbags: constants (upper case; ROS 2 field names are lower case) and
        # __msgtype__ are dataclass fields too.
        return {f.name: _plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)
                if not f.name.startswith("_") and not f.name.isupper()}
    fields = getattr(obj, "__slots__", None)  # mcap_ros2's dynamic classes
    if fields is not None and not isinstance(obj, (str, bytes)):
        return {k: _plain(getattr(obj, k)) for k in fields if not k.startswith("_")}
    return obj


_STARTED: list[subprocess.Popen] = []


def _start_recorder(bag: Path, meta: Path | None, *extra: str) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "grasp_eval.recorder", "--bag", str(bag), "--all-grasp-eval",
           "--flush-period", "0.2", *extra]
    if meta is not None:
        cmd += ["--metadata-json", str(meta)]
    _STARTED.append(subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True))
    return _STARTED[-1]


@pytest.fixture(autouse=True)
def _no_recorder_left_behind():
    """A test that fails half-way leaves no recorder running (it would record the next
    test's traffic, and outlive the session)."""
    yield
    while _STARTED:
        proc = _STARTED.pop()
        if proc.poll() is None:
            proc.kill()
            proc.communicate(timeout=30)


# The recorder records its own readiness announcement too (latched, once).
OWN_ANNOUNCEMENT = {"/grasp_eval/ready": 1}


def recorded_counts(sent: dict[str, list]) -> dict[str, int]:
    """What a bag of `sent` holds per topic: what was sent and the recorder's announcement."""
    return {**{t: len(v) for t, v in sent.items()}, **OWN_ANNOUNCEMENT}


def _publish(tmp_path: Path, rate: float = 400.0,
             counts: tuple[int, int, int] = (N_POSES, N_ESTIMATES, N_RESULTS)) -> dict[str, list[dict]]:
    script, out = tmp_path / "publisher.py", tmp_path / "sent.json"
    script.write_text(PUBLISHER)
    proc = subprocess.run([sys.executable, str(script), *(str(n) for n in counts), str(rate), str(out)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return json.loads(out.read_text())


def _stop(proc: subprocess.Popen, sig: int = signal.SIGINT) -> str:
    proc.send_signal(sig)
    out, _ = proc.communicate(timeout=30)
    return out


def _by_topic(messages: list[tuple[str, object]]) -> dict[str, list]:
    out: dict[str, list] = {}
    for topic, msg in messages:
        out.setdefault(topic, []).append(_plain(msg))
    return out


def _read_rosbags(bag: Path) -> dict[str, list]:
    from rosbags.highlevel import AnyReader

    from grasp_eval_ros.bag import open_typestore

    ts = open_typestore()
    with AnyReader([bag], default_typestore=ts) as reader:
        return _by_topic([(c.topic, ts.deserialize_cdr(raw, c.msgtype))
                          for c, _, raw in reader.messages()])


def _read_mcap(mcap_path: Path) -> dict[str, list]:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(mcap_path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        return _by_topic([(ch.topic, dec) for _, ch, _, dec in reader.iter_decoded_messages()])


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict, dict, str]:
    """One real recording shared by the checks below: (bag dir, sent, run info, stdout)."""
    tmp = tmp_path_factory.mktemp("rec")
    run_info = {"seed": 1234, "estimators": ["cosypose", "gdrnet"], "hold_s": 15.0}
    meta = tmp / "meta.json"
    meta.write_text(json.dumps(run_info))
    bag = tmp / "bag"
    rec = _start_recorder(bag, meta)
    sent = _publish(tmp)
    out = _stop(rec)
    assert rec.returncode == 0, out
    return bag, sent, run_info, out


def test_every_message_once_field_by_field_with_two_readers(recorded) -> None:
    bag, sent, _, _ = recorded
    expected_counts = {"/grasp_eval/pose/estimated": N_POSES, "/grasp_eval/estimates": N_ESTIMATES,
                       "/grasp_eval/trial_results": N_RESULTS, "/tf_static": 1}
    assert {t: len(v) for t, v in sent.items()} == expected_counts
    mcaps = list(bag.glob("*.mcap"))
    assert len(mcaps) == 1
    for decoded in (_read_rosbags(bag), _read_mcap(mcaps[0])):
        run_info_msgs = decoded.pop("/grasp_eval/run_info")
        assert len(run_info_msgs) == 1
        assert "/not_recorded/chatter" not in decoded
        assert {t: len(v) for t, v in decoded.items()} == {**expected_counts, **OWN_ANNOUNCEMENT}
        for topic, msgs in sent.items():
            # One publisher per topic, reliable: the order is kept, so compare in order.
            assert decoded[topic] == msgs, topic


def test_metadata_counts_stats_and_qos(recorded) -> None:
    from grasp_eval_ros.bag import topic_counts

    bag, sent, _, out = recorded
    counts = topic_counts(bag)
    assert counts == {**recorded_counts(sent), "/grasp_eval/run_info": 1}
    stats = json.loads((bag / "recorder_stats.json").read_text())
    assert stats["topics"] == counts
    assert f"/grasp_eval/pose/estimated  {N_POSES}" in out  # printed on exit
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    qos = {t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"][0]
           for t in info["topics_with_message_count"]}
    assert qos["/tf_static"]["durability"] == "transient_local"
    assert qos["/grasp_eval/pose/estimated"]["durability"] == "volatile"
    assert qos["/grasp_eval/pose/estimated"]["reliability"] == "reliable"


def test_log_times_are_receive_times_in_order(recorded) -> None:
    from grasp_eval_ros.bag import read_messages

    bag, _, _, _ = recorded
    times = [t for topic, _, t, _ in read_messages(bag, ["/grasp_eval/pose/estimated"])]
    assert times == sorted(times)
    created = bag.stat().st_mtime_ns
    # Receive times of this test run (wall clock), not the header stamps (1000 s + i).
    assert abs(times[-1] - created) < 120e9
    assert times[-1] - times[0] > 0.5e9  # N_POSES at 400/s: about a second of recording


def test_run_info_in_custom_data_run_json_and_topic(recorded) -> None:
    from grasp_eval_ros.bag import RUN_INFO_KEY, read_messages, run_info

    bag, _, info, _ = recorded
    assert run_info(bag) == info
    assert json.loads((bag / "run.json").read_text()) == info
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert json.loads(meta["custom_data"][RUN_INFO_KEY]) == info
    [(_, msgtype, _, msg)] = list(read_messages(bag, ["/grasp_eval/run_info"]))
    assert msgtype == "std_msgs/msg/String" and json.loads(msg.data) == info


def test_replay_helper_gives_rclpy_messages(recorded) -> None:
    from geometry_msgs.msg import PoseStamped

    from grasp_eval_ros.bag import read_ros_messages
    from grasp_eval_ros.messages import msg_to_dict

    bag, sent, _, _ = recorded
    msgs = [m for _, _, _, m in read_ros_messages(bag, ["/grasp_eval/pose/estimated"])]
    assert all(isinstance(m, PoseStamped) for m in msgs)
    assert [msg_to_dict(m) for m in msgs] == sent["/grasp_eval/pose/estimated"]


def _assert_prefix(repaired: dict[str, list], full: dict[str, list]) -> int:
    kept = 0
    for topic, msgs in repaired.items():
        assert msgs == full[topic][:len(msgs)], topic
        kept += len(msgs)
    return kept


def test_truncated_bag_is_repaired_to_a_prefix(recorded, tmp_path: Path) -> None:
    from grasp_eval_ros.bag import read_messages, repair, run_info

    bag, sent, info, _ = recorded
    full = _read_rosbags(bag)
    data = next(bag.glob("*.mcap")).read_bytes()
    rng = random.Random(20261213)
    cuts = [rng.randrange(len(data) // 3, len(data) - 1) for _ in range(3)] + [len(data) // 2]
    for k, cut in enumerate(cuts):
        broken = tmp_path / f"cut{k}" / "bag"
        broken.mkdir(parents=True)
        (broken / "bag.mcap").write_bytes(data[:cut])
        shutil.copy(bag / "run.json", broken / "run.json")
        summary = repair(broken)
        assert (broken / "metadata.yaml").is_file() and (broken / "broken" / "bag.mcap").is_file()
        repaired = _by_topic([(t, m) for t, _, _, m in read_messages(broken)])
        kept = _assert_prefix(repaired, full)
        assert kept == sum(summary["topics"].values())
        assert run_info(broken) == info
        if cut > len(data) // 2:
            # With chunks flushed every 0.2 s, half a file holds whole chunks.
            assert kept > 0, (cut, len(data), summary)


def test_killed_recorder_leaves_a_repairable_bag(tmp_path: Path) -> None:
    from grasp_eval_ros.bag import read_messages, repair

    bag = tmp_path / "bag"
    rec = _start_recorder(bag, None)
    sent = _publish(tmp_path, rate=800.0)
    # The publisher is done (all acknowledged by DDS). Kill once the recorder's flush timer
    # has put every message on disk (without it, nothing would get there), however long a
    # busy machine makes that take.
    want = recorded_counts(sent)
    deadline = time.monotonic() + 60
    for k in itertools.count():
        on_disk = repair(bag, out_dir=tmp_path / f"probe{k}")["topics"]
        if on_disk == want or time.monotonic() > deadline:
            break
        assert rec.poll() is None, rec.communicate()[0]
        time.sleep(0.2)
    assert on_disk == want, (on_disk, want)
    rec.kill()
    rec.communicate(timeout=30)
    assert not (bag / "metadata.yaml").exists()
    summary = repair(bag)
    repaired = _by_topic([(t, m) for t, _, _, m in read_messages(bag)])
    assert {t: len(v) for t, v in repaired.items()} == recorded_counts(sent), summary
    for topic, msgs in sent.items():
        assert repaired[topic] == msgs, topic


def test_existing_bag_is_not_overwritten(recorded) -> None:
    bag = recorded[0]
    proc = subprocess.run([sys.executable, "-m", "grasp_eval.recorder", "--bag", str(bag)],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert "exists already" in proc.stderr and str(bag) in proc.stderr


def test_sigterm_closes_the_bag_cleanly(tmp_path: Path) -> None:
    from grasp_eval_ros.bag import topic_counts

    bag = tmp_path / "bag"
    rec = _start_recorder(bag, None)
    sent = _publish(tmp_path, rate=1000.0, counts=(50, 5, 3))
    out = _stop(rec, signal.SIGTERM)
    assert rec.returncode == 0, out
    assert topic_counts(bag) == recorded_counts(sent)
    assert json.loads((bag / "recorder_stats.json").read_text())["messages"] == 50 + 5 + 3 + 1 + 1
