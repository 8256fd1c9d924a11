"""Replay's pure part: which recorded PoseEstimates are played again, in what order and when.

The node side is ``sources.ReplaySource``: the bridge plays the PoseEstimates recorded in a
bag (``grasp-eval replay bags/<run>``), each pose pair once, with its original poses, stamps
and intrinsics.
"""
from __future__ import annotations

from collections.abc import Iterable


def replay_queue(recorded: Iterable[tuple[int, object]]) -> list[tuple[int, int, object]]:
    """(log_time ns, PoseEstimate) in bag order -> [(seq, log_time, msg)] to play: each pose
    pair (pose_pair_id) once, as first recorded, in the order of its original ``seq``."""
    first: dict[str, tuple[int, int, object]] = {}
    for log_time, msg in recorded:
        first.setdefault(msg.pose_pair_id, (int(msg.seq), log_time, msg))
    return sorted(first.values(), key=lambda x: x[0])


def release_due(queue: list[tuple[int, int, object]], t_first: int,
                elapsed_recorded_s: float) -> list[object]:
    """Take from the front of `queue` the messages whose recorded time (since `t_first`, ns)
    is at most `elapsed_recorded_s`; they are removed from `queue`."""
    due = []
    while queue and (queue[0][1] - t_first) * 1e-9 <= elapsed_recorded_s:
        due.append(queue.pop(0)[2])
    return due
