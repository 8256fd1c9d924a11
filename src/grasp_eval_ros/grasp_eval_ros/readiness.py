"""This node's announcement on /grasp_eval/ready and what the others announced (the rule
is grasp_eval_core.ready's)."""
from __future__ import annotations

from collections.abc import Collection, Iterable, Mapping
from typing import Any

from grasp_eval_msgs.msg import NodeReady

from grasp_eval_core.ready import waiting_for

from .topics import QOS_ANNOUNCE, TOPIC_READY


class Readiness:
    """Announces `node` ready (call `announce()` once its subscriptions exist) and collects
    the announcements of the run's other nodes (those of run "" serve any run). `name`: the
    name announced (default the node's; a simulator worker announces its worker name)."""

    def __init__(self, node: Any, run_id: str, subscribes: Iterable[str], name: str = "") -> None:
        self.node, self.run_id, self.subscribes = node, run_id, list(subscribes)
        self.name = name or node.get_name()
        self.announced: dict[str, tuple[str, ...]] = {}
        self._pub = node.create_publisher(NodeReady, TOPIC_READY, QOS_ANNOUNCE)
        node.create_subscription(NodeReady, TOPIC_READY, self._on_ready, QOS_ANNOUNCE)
        self.is_announced = False

    def _on_ready(self, msg: NodeReady) -> None:
        if msg.node != self.name and (
                not self.run_id or not msg.run_id or msg.run_id == self.run_id):
            self.announced[msg.node] = tuple(msg.subscribes)

    def announce(self) -> None:
        msg = NodeReady()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.run_id, msg.node, msg.subscribes = self.run_id, self.name, self.subscribes
        self._pub.publish(msg)
        self.is_announced = True

    def waiting_for(self, publisher: Any, required: Iterable[str] = (),
                    announced: Mapping[str, Collection[str]] | None = None) -> list[str]:
        """What `publisher`'s topic still waits for (see grasp_eval_core.ready); `announced`:
        the announcements that count (default all received)."""
        return waiting_for(publisher.topic_name, publisher.get_subscription_count(),
                           self.announced if announced is None else announced, required)

    def reached(self, publishers: Iterable[Any], required: Iterable[str] = ()) -> bool:
        required = list(required)
        return not any(self.waiting_for(p, required) for p in publishers)
