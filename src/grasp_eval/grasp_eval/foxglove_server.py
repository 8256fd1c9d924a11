"""Live view of the graph in Foxglove: relays ROS topics through a Foxglove WebSocket server.

    python -m grasp_eval.foxglove_server [--host 127.0.0.1] [--port 8765] [--topics T ...]

Open Foxglove, "Open connection", `ws://127.0.0.1:8765`, and import the layout
`grasp_eval/foxglove/grasp_eval_layout.json`. Topics are found and subscribed raw the same
way the recorder does it (`grasp_eval.recorder.GraphTap`); each becomes a channel with the
bag's schema (`ros2msg`, the definition with its dependencies) and `cdr` messages, so the
live view and a recorded bag look the same. The server listens on 127.0.0.1 unless
`--host` says otherwise: the graph's data does not leave this machine by default.
"""
from __future__ import annotations

import argparse
import sys
import threading
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from grasp_eval_ros import bag as bagmod
from grasp_eval.recorder import GRASP_EVAL_PATTERNS, GraphTap, spin_until_signalled

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
LAYOUT_PATH = Path(__file__).parent / "foxglove" / "grasp_eval_layout.json"
# Latched topics keep this many last messages for clients that subscribe later.
LATCH_DEPTH = 10
RESEND_DELAY_S = 0.2


class _Listener:
    """Notes which channels a client subscribed to (the relay re-sends latched data)."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.new_subscriptions: list[str] = []

    def on_subscribe(self, client: Any, channel: Any) -> None:
        with self.lock:
            self.new_subscriptions.append(channel.topic)

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        return None


class FoxgloveRelay:
    """A node (in the caller's rclpy context) plus a Foxglove WebSocket server.

    `port=0` picks a free port; `self.port` is the one bound. `close()` stops both.
    """

    def __init__(self, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT,
                 patterns: Iterable[str] = GRASP_EVAL_PATTERNS,
                 node_name: str = "grasp_eval_foxglove") -> None:
        import foxglove
        import rclpy

        self._foxglove = foxglove
        self.typestore = bagmod.open_typestore()
        # Our own context: channels of other foxglove users in this process stay apart.
        self.context = foxglove.Context()
        self._listener = _Listener()
        self.server = foxglove.start_server(name="grasp_eval", host=host, port=port,
                                            context=self.context, server_listener=self._listener)
        self.host = host
        self.port = self.server.port
        self.channels: dict[str, Any] = {}
        self.counts: dict[str, int] = {}
        self._latched: dict[str, list[tuple[bytes, int]]] = {}
        self._pending: dict[str, float] = {}  # latched topic -> when a client subscribed
        self.node = rclpy.create_node(node_name)
        self.tap = GraphTap(self.node, patterns, self._on_topic, self._on_message)
        self._latch_timer = self.node.create_timer(0.1, self._resend_latched)

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def _on_topic(self, topic: str, msgtype: str, qos: Any) -> None:
        from rclpy.qos import DurabilityPolicy

        schema = self._foxglove.Schema(name=msgtype, encoding="ros2msg",
                                       data=bagmod.schema_text(msgtype, self.typestore).encode())
        self.channels[topic] = self._foxglove.Channel(topic, schema=schema, message_encoding="cdr",
                                                      context=self.context)
        self.counts[topic] = 0
        if qos.durability == DurabilityPolicy.TRANSIENT_LOCAL:
            self._latched[topic] = []
        self.node.get_logger().info(f"relaying {topic} [{msgtype}]")

    def _on_message(self, topic: str, data: bytes, receive_time_ns: int) -> None:
        self.channels[topic].log(bytes(data), log_time=receive_time_ns)
        self.counts[topic] += 1
        latched = self._latched.get(topic)
        if latched is not None:
            latched.append((bytes(data), receive_time_ns))
            del latched[:-LATCH_DEPTH]

    def _resend_latched(self) -> None:
        """A client that subscribes to /tf_static after it was sent still gets it.

        Resent a little after the subscription (not from the server's callback thread, and
        late enough for the subscription to be in effect); a duplicate of a latest-state
        message is harmless.
        """
        now = time.monotonic()
        with self._listener.lock:
            for topic in self._listener.new_subscriptions:
                self._pending.setdefault(topic, now)
            self._listener.new_subscriptions = []
        for topic, since in list(self._pending.items()):
            if now - since < RESEND_DELAY_S:
                continue
            del self._pending[topic]
            for data, t in self._latched.get(topic, ()):
                self.channels[topic].log(data, log_time=t)

    def close(self) -> None:
        self.tap.destroy()
        self.node.destroy_timer(self._latch_timer)
        self.node.destroy_node()
        for channel in self.channels.values():
            channel.close()
        self.server.stop()


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--host", default=DEFAULT_HOST,
                        help="address to listen on (default 127.0.0.1; 0.0.0.0 exposes the "
                             "graph to the network)")
    parser.add_argument("--port", type=int, default=DEFAULT_PORT, help="TCP port (0: any free one)")
    parser.add_argument("--topics", nargs="*", default=[],
                        help="topic names or fnmatch patterns (default: /grasp_eval/*, /tf, /tf_static)")


def run(args: argparse.Namespace) -> int:
    """Relay until SIGINT or SIGTERM."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    patterns = list(args.topics) or list(GRASP_EVAL_PATTERNS)
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    try:
        try:
            relay = FoxgloveRelay(args.host, args.port, patterns)
        except RuntimeError as exc:  # e.g. the port is taken
            print(f"foxglove_server: error: cannot listen on {args.host}:{args.port}: {exc}",
                  file=sys.stderr)
            return 2
        # The port line is what scripts (and tests) read to find the server.
        executor = spin_until_signalled(relay.node, lambda: print(
            f"foxglove_server: listening on {relay.url} (layout: {LAYOUT_PATH})", flush=True))
        relay.close()
        executor.shutdown()
    finally:
        rclpy.try_shutdown()
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m grasp_eval.foxglove_server",
                                     description=__doc__.split("\n")[0])
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
