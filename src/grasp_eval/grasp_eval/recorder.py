"""The recorder: every graph topic, as CDR bytes, into a rosbag2 directory with MCAP storage.

    python -m grasp_eval.recorder --bag bags/run1 [--topics T ...] [--all-grasp-eval]
                                  [--metadata-json run.json]

Subscriptions are raw (`raw=True`): the callback gets the serialized bytes and writes them
as they are, with the receive time as log time, so a Python recorder keeps up with kHz
topics. Topics that appear later are picked up by polling the ROS graph (`GraphTap`, shared
with the Foxglove relay); each is subscribed with its publishers' QoS (transient local for
latched topics such as /tf_static, best effort where a publisher is best effort).

Crash safety: the MCAP file is written in chunks of at most 1 MiB that are closed and
flushed to disk at least once a second, so a recorder killed with SIGKILL leaves a file
readable up to its last complete chunk; `grasp_eval_ros.bag.repair` turns that into a bag.
SIGINT and SIGTERM close the bag cleanly (summary, metadata.yaml, recorder_stats.json).
"""
from __future__ import annotations

import argparse
import fnmatch
import json
import signal
import sys
import time
from collections import deque
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

from grasp_eval_ros import bag as bagmod
from grasp_eval_core.errors import InputError

# The topics of the graph (grasp_eval_ros.topics' TOPIC_* all live under /grasp_eval/) plus the
# transforms. fnmatch's `*` also matches `/`, so "/grasp_eval/*" covers nested names.
GRASP_EVAL_PATTERNS = ("/grasp_eval/*", "/tf", "/tf_static")
POLL_PERIOD_S = 0.5
FLUSH_PERIOD_S = 1.0
# Deep enough for a 1 kHz topic to ride out a slow callback or a chunk write; memory
# stays small (samples are only held while unread).
SUBSCRIPTION_DEPTH = 1000


def subscription_qos(publisher_qos: Sequence[Any]) -> Any:
    """A QoS that matches every publisher: reliable only if all are, transient local only
    if all are (a stricter subscriber would not match a weaker publisher)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    reliable = bool(publisher_qos) and all(
        q.reliability == ReliabilityPolicy.RELIABLE for q in publisher_qos)
    latched = bool(publisher_qos) and all(
        q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in publisher_qos)
    # Reliable topics KEEP_ALL: a KEEP_LAST reader acknowledges samples and then overwrites
    # the ones not yet taken, so a burst faster than this process (10 000 estimates in 0.3 s)
    # lost 15 % in the bag; a KEEP_ALL reader holds them (within Fast DDS's resource limits)
    # and otherwise stops acknowledging, so the writer keeps and resends them.
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL if reliable else HistoryPolicy.KEEP_LAST,
        depth=SUBSCRIPTION_DEPTH,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def import_message_class(msgtype: str) -> type:
    """`pkg/msg/Name` -> the rclpy message class (needed to create a subscription)."""
    return bagmod.ros_message_class(msgtype)


class GraphTap:
    """Watches the ROS graph and subscribes raw to every topic matching `patterns`.

    `on_topic(topic, msgtype, qos)` is called once per new topic, before its first
    message; `on_message(topic, cdr_bytes, receive_time_ns)` for every message. Both run
    in the node's executor thread. Used by the recorder and the Foxglove relay.
    """

    def __init__(self, node: Any, patterns: Iterable[str],
                 on_topic: Callable[[str, str, Any], None],
                 on_message: Callable[[str, bytes, int], None],
                 poll_period_s: float = POLL_PERIOD_S) -> None:
        self.node = node
        self.patterns = tuple(patterns)
        self.on_topic = on_topic
        self.on_message = on_message
        self.topics: dict[str, str] = {}  # topic -> message type
        self.skipped: dict[str, str] = {}  # topic -> why it is not recorded
        self._subscriptions: list[Any] = []
        self.poll()
        self._timer = node.create_timer(poll_period_s, self.poll)

    def matches(self, topic: str) -> bool:
        return any(fnmatch.fnmatchcase(topic, p) for p in self.patterns)

    def poll(self) -> None:
        """Subscribe to matching topics that have a publisher and are not subscribed yet."""
        for topic, types in self.node.get_topic_names_and_types():
            if topic in self.topics or not self.matches(topic):
                continue
            infos = self.node.get_publishers_info_by_topic(topic)
            if not infos:
                continue  # only subscribers so far: wait for a publisher (and its QoS)
            if len(types) != 1:
                self._skip(topic, f"several types on one topic: {types}")
                continue
            qos = subscription_qos([i.qos_profile for i in infos])
            try:
                cls = import_message_class(types[0])
                # The sink may not know the type (no .msg definition found): skip, don't die.
                self.on_topic(topic, types[0], qos)
            except InputError as exc:
                self._skip(topic, str(exc))
                continue
            self.topics[topic] = types[0]
            on_message = self.on_message
            # time.time_ns as default argument: a local lookup in the hot path.
            self._subscriptions.append(self.node.create_subscription(
                cls, topic, lambda data, t=topic, now=time.time_ns: on_message(t, data, now()),
                qos, raw=True))

    def _skip(self, topic: str, why: str) -> None:
        if self.skipped.get(topic) != why:
            self.skipped[topic] = why
            self.node.get_logger().warning(f"not subscribing to {topic}: {why}")

    def destroy(self) -> None:
        self.node.destroy_timer(self._timer)
        for sub in self._subscriptions:
            self.node.destroy_subscription(sub)
        self._subscriptions.clear()


def _bag_qos(qos: Any) -> Any:
    """rclpy QoSProfile -> rosbags Qos (stored in metadata.yaml for `ros2 bag play`)."""
    from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                    QosReliability, QosTime)

    zero = QosTime(0, 0)
    return Qos(QosHistory(int(qos.history)), int(qos.depth),
               QosReliability(int(qos.reliability)), QosDurability(int(qos.durability)),
               zero, zero, QosLiveliness(int(qos.liveliness)), zero, False)


class BagWriter:
    """A rosbag2 (version 9, MCAP) writer that takes CDR bytes and survives a SIGKILL.

    Wraps rosbags' Writer. Chunks are closed on size (rosbags: 1 MiB) and by `flush()`
    (called about once a second), then flushed to the OS, so the file on disk always ends
    at most one flush period after the last message, at a chunk boundary or mid-chunk.
    """

    def __init__(self, bag_dir: Path | str, run_info: dict | None = None) -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer

        self.path = Path(bag_dir)
        if self.path.is_dir() and not any(self.path.iterdir()):
            self.path.rmdir()  # an empty directory made by a caller is fine to reuse
        if self.path.exists():
            raise InputError("bag directory exists already; not overwriting", source=str(self.path))
        self.typestore = bagmod.open_typestore()
        self.writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self.run_info = run_info or {}
        if self.run_info:
            self.writer.set_custom_data(bagmod.RUN_INFO_KEY, json.dumps(self.run_info, sort_keys=True))
        self.writer.open()
        self.connections: dict[str, Any] = {}
        self.counts: dict[str, int] = {}
        self.started_ns = time.time_ns()
        self._dirty = False
        if self.run_info:
            # Beside the MCAP at once (survives a crash) and as a topic inside it.
            (self.path / bagmod.RUN_INFO_FILE).write_text(
                json.dumps(self.run_info, indent=2, sort_keys=True) + "\n")
            self._write_run_info_topic()

    def _write_run_info_topic(self) -> None:
        """The run info as a latched std_msgs/String (JSON) at the start of the bag."""
        from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                        QosReliability, QosTime)

        String = self.typestore.types["std_msgs/msg/String"]
        data = self.typestore.serialize_cdr(String(data=json.dumps(self.run_info, sort_keys=True)),
                                            "std_msgs/msg/String")
        zero = QosTime(0, 0)
        latched = Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL,
                      zero, zero, QosLiveliness.AUTOMATIC, zero, False)
        self.add_topic(bagmod.RUN_INFO_TOPIC, "std_msgs/msg/String", bag_qos=latched)
        self.write(bagmod.RUN_INFO_TOPIC, bytes(data), self.started_ns)

    def add_topic(self, topic: str, msgtype: str, qos: Any = None, bag_qos: Any = None) -> None:
        """Register a topic (its schema: the type's ros2msg definition with dependencies)."""
        if topic in self.connections:
            return
        bagmod.ensure_type(msgtype, self.typestore)
        offered = [bag_qos] if bag_qos is not None else ([_bag_qos(qos)] if qos is not None else [])
        self.connections[topic] = self.writer.add_connection(
            topic, msgtype, typestore=self.typestore, offered_qos_profiles=offered)
        self.counts[topic] = 0

    def write(self, topic: str, data: bytes, log_time_ns: int) -> None:
        """Append one message (CDR bytes as received)."""
        self.writer.write(self.connections[topic], log_time_ns, data)
        self.counts[topic] += 1
        self._dirty = True

    def flush(self) -> None:
        """Close the pending chunk (if it holds messages) and push it to the OS."""
        storage = self.writer.storage
        if not self._dirty or storage is None:
            return
        # rosbags' McapWriter has no public flush; its chunk API is stable across 0.9-0.11
        # (and tests/integration/test_recorder.py kills a recorder to keep us honest).
        storage.close_chunk()
        storage.bio.flush()
        self._dirty = False

    def stats(self) -> dict:
        return {"bag": str(self.path), "duration_s": (time.time_ns() - self.started_ns) / 1e9,
                "messages": sum(self.counts.values()), "topics": dict(sorted(self.counts.items()))}

    def close(self) -> dict:
        """Write the MCAP summary and metadata.yaml, and recorder_stats.json; returns the stats."""
        stats = self.stats()
        if self.writer.storage is not None:
            self.writer.close()
        (self.path / bagmod.STATS_FILE).write_text(json.dumps(stats, indent=2) + "\n")
        return stats


class Recorder:
    """Records matching graph topics into a bag; a node in the caller's rclpy context.

    Use from Python: `rclpy.init()`; `rec = Recorder(dir, patterns)`; spin `rec.node` in an
    executor; `rec.close()` returns the per-topic counts. `main()` does all of that.
    """

    def __init__(self, bag_dir: Path | str, patterns: Iterable[str] = GRASP_EVAL_PATTERNS,
                 run_info: dict | None = None, node_name: str = "grasp_eval_recorder",
                 flush_period_s: float = FLUSH_PERIOD_S) -> None:
        import rclpy

        self.bag = BagWriter(bag_dir, run_info)
        self.node = rclpy.create_node(node_name)
        self.tap = GraphTap(self.node, patterns, self._on_topic, self.bag.write)
        self._flush_timer = self.node.create_timer(flush_period_s, self.bag.flush)
        # Ready at once: it subscribes to each matching topic as its publisher appears, so a
        # node that waits for it waits for its publisher to be matched (grasp_eval_core.ready).
        from grasp_eval_ros.readiness import Readiness

        self.readiness = Readiness(self.node, "", list(patterns))
        self.readiness.announce()

    def _on_topic(self, topic: str, msgtype: str, qos: Any) -> None:
        self.node.get_logger().info(f"recording {topic} [{msgtype}]")
        self.bag.add_topic(topic, msgtype, qos)

    def close(self) -> dict:
        """Stop subscribing, close the bag; returns the stats (also in recorder_stats.json)."""
        self.tap.destroy()
        self.node.destroy_timer(self._flush_timer)
        stats = self.bag.close()
        self.node.destroy_node()
        return stats


def drain(executor: Any, bag: BagWriter, quiet_s: float = 0.2, limit_s: float = 30.0) -> None:
    """Handle what is still queued (messages acknowledged by DDS but not yet written).

    Spins until the queues are empty: no message for ``quiet_s``, or a backlog gone (3 of
    the last 10 spins found nothing, as between the messages of a topic that goes on
    publishing); at most ``limit_s``. Not a fixed time: on a busy machine a burst of
    thousands of messages can take the recorder several seconds to write.
    """
    end = time.monotonic() + limit_s
    last_total, last_change = sum(bag.counts.values()), time.monotonic()
    recent: deque[bool] = deque(maxlen=10)  # did each of the last spins find a message?
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.02)
        total = sum(bag.counts.values())
        now = time.monotonic()
        recent.append(total != last_total)
        if total != last_total:
            last_total, last_change = total, now
        if now - last_change >= quiet_s or recent.count(False) >= 3:
            return


def spin_until_signalled(node: Any, ready: Callable[[], None] | None = None) -> Any:
    """Spin `node` until SIGINT or SIGTERM; returns the executor, for a final drain.

    rclpy must have been initialised without its own signal handlers: a tool that writes a
    file (bag) or holds a server must close it itself, after the last callback. `ready` runs
    once the handlers are in place (e.g. to announce the tool), so a signal sent right after
    the announcement is never the default one that kills the process.
    """
    from rclpy.executors import SingleThreadedExecutor

    stop = False
    wake = node.create_guard_condition(lambda: None)

    def on_signal(signum: int, frame: Any) -> None:
        nonlocal stop
        stop = True
        wake.trigger()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    if ready is not None:
        ready()
    while not stop:
        executor.spin_once(timeout_sec=0.25)
    return executor


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--bag", required=True, type=Path, help="bag directory to create")
    parser.add_argument("--topics", nargs="*", default=[],
                        help="topic names or fnmatch patterns (e.g. '/grasp_eval/*')")
    parser.add_argument("--all-grasp-eval", action="store_true",
                        help="record every /grasp_eval/* topic plus /tf and /tf_static "
                             "(the default when no --topics are given)")
    parser.add_argument("--metadata-json", type=Path,
                        help="run parameters and seeds (JSON object) to store in the bag")
    parser.add_argument("--flush-period", type=float, default=FLUSH_PERIOD_S, metavar="S",
                        help="close and flush an MCAP chunk at least this often (crash safety)")


def _load_run_info(path: Path | None) -> dict:
    if path is None:
        return {}
    try:
        info = json.loads(path.read_text())
    except OSError as exc:
        raise InputError(f"cannot read run metadata: {exc.strerror}", source=str(path)) from None
    except json.JSONDecodeError as exc:
        raise InputError(f"run metadata is not valid JSON: {exc.msg}", source=str(path),
                         line=exc.lineno) from None
    if not isinstance(info, dict):
        raise InputError("run metadata must be a JSON object", source=str(path))
    return info


def run(args: argparse.Namespace) -> int:
    """Record until SIGINT or SIGTERM; prints the per-topic counts."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    patterns = list(args.topics)
    if args.all_grasp_eval or not patterns:
        patterns += GRASP_EVAL_PATTERNS
    run_info = _load_run_info(args.metadata_json)
    # Our own handlers: the bag must be closed on SIGTERM too, and after the last callback.
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    try:
        recorder = Recorder(args.bag, patterns, run_info, flush_period_s=args.flush_period)
        executor = spin_until_signalled(recorder.node, lambda: print(
            f"recorder: writing {args.bag} ({', '.join(patterns)})", flush=True))
        drain(executor, recorder.bag)
        stats = recorder.close()
        executor.shutdown()
    finally:
        rclpy.try_shutdown()
    width = max((len(t) for t in stats["topics"]), default=5)
    print(f"recorder: {stats['messages']} messages in {stats['duration_s']:.1f} s -> {args.bag}")
    for topic, n in stats["topics"].items():
        print(f"  {topic:<{width}}  {n}")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m grasp_eval.recorder", description=__doc__.split("\n")[0])
    add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return run(args)
    except InputError as exc:
        print(f"recorder: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
