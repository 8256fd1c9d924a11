"""The trials table of a recorded run, rebuilt from its bag alone (no trials.csv needed).

A run directory ``bags/<run>/`` is itself the bag (run_bag.py); a recorder still running or
cut off leaves a ``.segment_<k>/`` beside it, read as well when it has its metadata. Pose
pairs come from /grasp_eval/estimates (first dispatch of each), else from the pose pair
each result carries; outcomes from /grasp_eval/trial_results and pose errors from
/grasp_eval/trial_metrics; each trial is counted once, whatever re-dispatches or duplicates
the bag holds.

Bags recorded before grasp_eval_msgs 0.2.0 named the pose pair id of PoseEstimate and
TrialMetrics ``trial_id``; they read the same, as ``pose_pair_id``: messages are decoded
with the current definitions, and CDR stores fields by position, not by name
(tests/unit/test_bag_trials.py reads such a bag).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Iterator

from grasp_eval_core.errors import InputError
from grasp_eval_ros.topics import TOPIC_ESTIMATES, TOPIC_TRIAL_METRICS, TOPIC_TRIAL_RESULTS
from grasp_eval_core.trials import PosePair, TrialRow, final_dev_mm_from_m

from grasp_eval_ros.bag import read_ros_messages
from grasp_eval_core.se3 import MM, DEG



def bag_segments(run_dir: Path) -> list[Path]:
    """The bag directories of a run (or the bag itself when given a bag directory)."""
    run_dir = Path(run_dir)
    segments = [run_dir] if (run_dir / "metadata.yaml").exists() else []
    segments += sorted((p for p in run_dir.glob(".segment_*") if (p / "metadata.yaml").exists()),
                       key=lambda p: int(p.name.rpartition("_")[2]))
    if not segments:
        raise InputError("no bag here (expected bags/<run>/metadata.yaml; a bag cut off by a "
                         "crash is repaired by re-running the run or `python -m grasp_eval_ros.bag repair`)",
                         source=run_dir)
    return segments


def recorded_messages(run_dir: Path, topics: list[str]) -> Iterator[tuple[str, int, Any]]:
    """(topic, log_time_ns, rclpy message) of every segment, segment by segment."""
    for segment in bag_segments(run_dir):
        for topic, _, log_time, msg in read_ros_messages(segment, topics):
            yield topic, log_time, msg


def trials_from_bag(run_dir: Path) -> list[TrialRow]:
    """One TrialRow per trial (pose pair x gripper) with a result in the bag."""
    from grasp_eval_ros.messages import pose_pair_from_msg

    # Keyed by the pose pair id as sent (str of a PosePairId), as the results name it.
    pairs: dict[str, PosePair] = {}
    seq: dict[str, int] = {}
    metrics: dict[str, dict[str, float]] = {}
    results: dict[str, Any] = {}
    for topic, _, msg in recorded_messages(run_dir, [TOPIC_ESTIMATES, TOPIC_TRIAL_RESULTS,
                                                     TOPIC_TRIAL_METRICS]):
        if topic == TOPIC_ESTIMATES:
            if msg.pose_pair_id not in pairs:
                pairs[msg.pose_pair_id], seq[msg.pose_pair_id] = pose_pair_from_msg(msg), int(msg.seq)
        elif topic == TOPIC_TRIAL_METRICS:
            metrics.setdefault(msg.pose_pair_id, {
                "re_deg": msg.rotation_error / DEG, "te_mm": msg.translation_error / MM,
                "te_view_mm": msg.translation_error_view / MM, "add_s_mm": msg.add_s / MM,
                "mssd_mm": msg.mssd / MM, "mspd_px": float(msg.mspd)})
        elif msg.status == msg.STATUS_OK:
            results.setdefault(msg.trial_id, msg)
    rows, order = [], []
    for res in results.values():
        if res.pose_pair_id not in pairs:
            if res.pose_pair.pose_pair_id != res.pose_pair_id:
                continue  # neither its estimate nor its own pose pair: nothing to report it with
            # Its estimate is not in the bag (recorder started late or cut off), but every
            # result carries the pose pair it ran.
            pairs[res.pose_pair_id] = pose_pair_from_msg(res.pose_pair)
            seq[res.pose_pair_id] = int(res.seq)
        pair = pairs[res.pose_pair_id]
        rows.append(pair.trial(res.gripper, success=bool(res.success),
                               fail_stage=res.fail_stage or None,
                               final_dev_mm=final_dev_mm_from_m(res.final_deviation),
                               **metrics.get(res.pose_pair_id, {})))
        order.append((seq[res.pose_pair_id], res.gripper))
    # The run's own order: pose pairs by sequence number, then grippers.
    return [row for _, row in sorted(zip(order, rows), key=lambda x: x[0])]
