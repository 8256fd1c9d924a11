"""The Foxglove relay as a real process: a WebSocket client (the Foxglove protocol, as the
app speaks it) sees the graph's topics advertised with ROS 2 schemas and receives their
messages as CDR, including a latched /tf_static sent before the client connected; the
server listens on 127.0.0.1 only."""
from __future__ import annotations

import json
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros

PUBLISHER = r'''
import sys, time
import rclpy
from rclpy.executors import SingleThreadedExecutor
from geometry_msgs.msg import PoseStamped, TransformStamped
from tf2_msgs.msg import TFMessage
from grasp_eval_ros.topics import QOS_LATCHED, QOS_RELIABLE, TOPIC_POSE_ESTIMATED, TOPIC_TF_STATIC

rclpy.init()
node = rclpy.create_node("test_foxglove_publisher")
ex = SingleThreadedExecutor()
ex.add_node(node)
tf_pub = node.create_publisher(TFMessage, TOPIC_TF_STATIC, QOS_LATCHED)
t = TransformStamped()
t.header.frame_id, t.child_frame_id = "sim_world", "camera"
t.transform.translation.z, t.transform.rotation.w = 1.25, 1.0
tf_pub.publish(TFMessage(transforms=[t]))
pub = node.create_publisher(PoseStamped, TOPIC_POSE_ESTIMATED, QOS_RELIABLE)
end = time.monotonic() + float(sys.argv[1])
i = 0
while time.monotonic() < end:
    m = PoseStamped()
    m.header.frame_id, m.header.stamp.sec = "camera", i
    m.pose.position.x, m.pose.orientation.w = 0.5, 1.0
    pub.publish(m)
    i += 1
    ex.spin_once(timeout_sec=0.02)
node.destroy_node()
rclpy.shutdown()
'''


def _listening_addresses(port: int) -> list[str]:
    """Local addresses (hex, as in /proc/net/tcp*) of sockets listening on `port`."""
    found = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            fields = line.split()
            addr, hexport = fields[1].split(":")
            if int(hexport, 16) == port and fields[3] == "0A":  # 0A: LISTEN
                found.append(addr)
    return found


def _non_loopback_ip() -> str | None:
    """This machine's address on its default route, if it has one."""
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.connect(("192.0.2.1", 9))  # no packet is sent for a UDP connect
            ip = s.getsockname()[0]
    except OSError:
        return None
    return None if ip.startswith("127.") else ip


@pytest.fixture()
def relay(tmp_path: Path):
    log = open(tmp_path / "server.log", "w")
    proc = subprocess.Popen([sys.executable, "-m", "grasp_eval.foxglove_server", "--port", "0"],
                            stdout=subprocess.PIPE, stderr=log, text=True)
    line = proc.stdout.readline()  # printed once the server listens
    assert "listening on ws://127.0.0.1:" in line, (line, (tmp_path / "server.log").read_text())
    port = int(line.split("ws://127.0.0.1:")[1].split()[0])
    yield proc, port
    proc.send_signal(2)
    assert proc.wait(timeout=30) == 0
    log.close()


def test_client_gets_advertised_topics_and_cdr_messages(relay, tmp_path: Path) -> None:
    from websockets.sync.client import connect

    from grasp_eval_ros.bag import open_typestore

    proc, port = relay
    script = tmp_path / "publisher.py"
    script.write_text(PUBLISHER)
    pub = subprocess.Popen([sys.executable, str(script), "40"])
    try:
        channels: dict[int, dict] = {}
        received: dict[str, list[bytes]] = {}
        advertised: dict[int, float] = {}  # channel id -> when advertised, not subscribed yet
        with connect(f"ws://127.0.0.1:{port}", open_timeout=10,
                     subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"]) as ws:
            assert ws.subprotocol in ("foxglove.sdk.v1", "foxglove.websocket.v1")
            deadline = time.monotonic() + 30
            while time.monotonic() < deadline and not (
                    len(received.get("/grasp_eval/pose/estimated", [])) >= 3
                    and received.get("/tf_static")):
                # Subscribe a moment after the advertisement, as the app does when a panel
                # asks for a topic (foxglove-sdk may not know a channel it just advertised).
                for cid, since in list(advertised.items()):
                    if time.monotonic() - since > 0.2:
                        ws.send(json.dumps({"op": "subscribe",
                                            "subscriptions": [{"id": cid, "channelId": cid}]}))
                        del advertised[cid]
                try:
                    frame = ws.recv(timeout=0.1)
                except TimeoutError:
                    continue
                if isinstance(frame, str):
                    op = json.loads(frame)
                    if op["op"] == "advertise":
                        for ch in op["channels"]:
                            channels[ch["id"]] = ch
                            advertised[ch["id"]] = time.monotonic()
                else:
                    opcode, sub_id, _ = struct.unpack_from("<BIQ", frame)
                    assert opcode == 1  # MessageData
                    received.setdefault(channels[sub_id]["topic"], []).append(frame[13:])
    finally:
        pub.terminate()
        pub.wait(timeout=30)

    by_topic = {ch["topic"]: ch for ch in channels.values()}
    pose = by_topic["/grasp_eval/pose/estimated"]
    assert (pose["encoding"], pose["schemaEncoding"], pose["schemaName"]) == (
        "cdr", "ros2msg", "geometry_msgs/msg/PoseStamped")
    # The schema carries its dependencies, as Foxglove needs to decode without a ROS install.
    assert "MSG: geometry_msgs/Pose" in pose["schema"] and "MSG: std_msgs/Header" in pose["schema"]
    ts = open_typestore()
    msgs = [ts.deserialize_cdr(raw, "geometry_msgs/msg/PoseStamped")
            for raw in received["/grasp_eval/pose/estimated"]]
    assert all(m.header.frame_id == "camera" and m.pose.position.x == 0.5 for m in msgs)
    stamps = [m.header.stamp.sec for m in msgs]
    assert stamps == sorted(stamps)
    # Latched: published before the client connected, still delivered.
    [tf] = [ts.deserialize_cdr(raw, "tf2_msgs/msg/TFMessage") for raw in received["/tf_static"][:1]]
    assert tf.transforms[0].child_frame_id == "camera"
    assert tf.transforms[0].transform.translation.z == 1.25


def test_server_listens_on_loopback_only(relay) -> None:
    _, port = relay
    addrs = _listening_addresses(port)
    assert addrs == ["0100007F"], addrs  # 127.0.0.1, and nothing on tcp6 or 0.0.0.0
    ip = _non_loopback_ip()
    if ip is not None:
        with pytest.raises(OSError):
            socket.create_connection((ip, port), timeout=2).close()


def _panel_ids(node: object) -> list[str]:
    """Panel ids of a Foxglove layout tree (a panel id, or a split with first/second)."""
    if isinstance(node, str):
        return [node]
    return _panel_ids(node["first"]) + _panel_ids(node["second"])


def test_layout_panels_and_topics_match_the_graph() -> None:
    """The layout is in Foxglove's export format and names only topics and fields that
    exist: a renamed topic or field breaks this test, not the user's view."""
    from grasp_eval_ros.bag import open_typestore
    from grasp_eval.foxglove_server import LAYOUT_PATH
    from grasp_eval_ros import topics as ros_topics

    layout = json.loads(LAYOUT_PATH.read_text())
    assert {"configById", "layout", "globalVariables", "userNodes", "playbackConfig"} <= set(layout)
    configs = layout["configById"]
    used = _panel_ids(layout["layout"])
    for pid in list(used):
        if pid.startswith("Tab!"):
            for tab in configs[pid]["tabs"]:
                used += _panel_ids(tab["layout"])
    assert sorted(used) == sorted(configs)  # every panel placed once, none dangling
    kinds = {pid.split("!")[0] for pid in configs}
    assert {"3D", "Image", "Plot", "Table", "RawMessages"} <= kinds

    graph_topics = {v for k, v in vars(ros_topics).items() if k.startswith("TOPIC_")}
    topic_types = {ros_topics.TOPIC_TRIAL_RESULTS: "grasp_eval_msgs/msg/GraspTrialResult",
                   ros_topics.TOPIC_SUMMARY: "grasp_eval_msgs/msg/EvalSummary",
                   ros_topics.TOPIC_TRIAL_METRICS: "grasp_eval_msgs/msg/TrialMetrics",
                   ros_topics.TOPIC_RUN_STATUS: "grasp_eval_msgs/msg/RunStatus",
                   ros_topics.TOPIC_LEADERBOARD: "grasp_eval_msgs/msg/Leaderboard"}
    ts = open_typestore()

    def check_path(path: str) -> None:
        topic, *fields = path.split(".")
        assert topic in graph_topics, path
        if fields:
            names = [f for f, _ in ts.fielddefs[topic_types[topic]][1]]
            assert fields[0] in names, path

    for pid, cfg in configs.items():
        for topic in cfg.get("topics", {}):
            assert topic in graph_topics, (pid, topic)
        for key in ("imageTopic", "calibrationTopic"):
            if cfg.get("imageMode", {}).get(key):
                check_path(cfg["imageMode"][key])
        if "topicPath" in cfg:
            check_path(cfg["topicPath"])
        for series in cfg.get("paths", []):
            check_path(series["value"])
    world = configs["3D!grasp_eval_world"]
    assert world["followTf"] == "sim_world"
    assert {ros_topics.TOPIC_MARKERS, ros_topics.TOPIC_POSE_ESTIMATED,
            ros_topics.TOPIC_POSE_GROUND_TRUTH} <= set(world["topics"])
    plot = [s["value"] for s in configs["Plot!grasp_eval_trials"]["paths"]]
    assert plot == ["/grasp_eval/trial_results.success", "/grasp_eval/trial_results.final_deviation"]
