"""Readiness by announcement (the pure rule; grasp_eval_ros.readiness is the ROS side).

Each node announces on /grasp_eval/ready that it is ready and which topics it subscribes
to (names or fnmatch patterns). A node about to publish on a topic waits until every node it
must not start without has announced itself, and its publisher is matched with at least as
many subscriptions as the announced nodes that subscribe to the topic. A count of subscribers
named nowhere (a Foxglove relay, a `ros2 topic echo`) can add to the matched count but never
stand in for a named node that has not announced itself.
"""
from __future__ import annotations

from collections.abc import Collection, Iterable, Mapping
from fnmatch import fnmatchcase

# Node names of the graph (each process is started as one of these, -r __node:=NAME): the
# announcements name them, and each node names those it must not start without.
RECORDER_NODE = "grasp_eval_recorder"
METRICS_NODE = "grasp_eval_metrics"
BRIDGE_NODE = "grasp_eval_bridge"
MONITOR_NODE = "grasp_eval_run"  # the run script's progress monitor


def subscribes_to(patterns: Iterable[str], topic: str) -> bool:
    """Whether a node that announced `patterns` subscribes to `topic`."""
    return any(fnmatchcase(topic, p) for p in patterns)


def _announce_phrase(name: str) -> str:
    return f"{name} to announce itself"


def waits_for_announcement(message: str, name: str) -> bool:
    """Whether a "waiting for ..." text (RunStatus.message) names `name`'s announcement."""
    return _announce_phrase(name) in message


def waiting_for(topic: str, matched: int, announced: Mapping[str, Collection[str]],
                required: Iterable[str] = ()) -> list[str]:
    """What publishing on `topic` still waits for ([] = nothing), one phrase each.

    `announced`: node name -> its subscribed patterns, as announced; `required`: nodes that
    must have announced themselves; `matched`: the publisher's matched subscriptions now.
    """
    missing = [_announce_phrase(name) for name in required if name not in announced]
    listeners = sorted(n for n, patterns in announced.items() if subscribes_to(patterns, topic))
    if matched < len(listeners):
        missing.append(f"{topic} to reach {len(listeners)} announced subscribers "
                       f"({', '.join(listeners)}; matched {matched})")
    return missing
