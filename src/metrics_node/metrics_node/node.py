"""The metrics node: pose errors per pose pair, the trials table, running summary, report.

Subscribes to /grasp_eval/estimates (pose pairs) and /grasp_eval/trial_results. For every
new pose pair it computes the pose errors (pose_error.py) and publishes TrialMetrics; for
every new trial result it appends one row to the run's trials table (TrialsWriter: flushed
per row, keyed, so a restarted node resumes without duplicates) and then acknowledges the
trial on /grasp_eval/trials_recorded (TrialsRecorded; errored results too, and a duplicate
result again, so a bridge that re-ran a trial learns it is recorded); it publishes a running
EvalSummary (transient local). When the bridge reports the end of the run and every result
is in, it writes the report (summary.csv, tables, plots) and a final summary, and exits.

Run: python -m metrics_node.node --ros-args -p dataset:=DIR -p trials_csv:=FILE -p report_dir:=DIR
"""
from __future__ import annotations

import json
import sys
from pathlib import Path
from collections.abc import Callable
from typing import Any

import rclpy
from rclpy.node import Node

from grasp_eval_msgs.msg import (EvalSummary, EvalSummaryRow, GraspTrialResult, Leaderboard,
                                 LeaderboardRow, PoseEstimate, RunStatus, TrialMetrics,
                                 TrialsRecorded)
from grasp_eval_core.bop import BopDataset
from grasp_eval_core.errors import InputError
from grasp_eval_ros.messages import camera_k_from_msg, pose_pair_from_msg
from grasp_eval_ros.params import declare
from grasp_eval_ros.readiness import Readiness
from grasp_eval_ros.runtime import run_node, wait_until
from grasp_eval_ros.topics import QOS_LATCHED, QOS_RELIABLE, TOPIC_ESTIMATES, TOPIC_LEADERBOARD, TOPIC_RUN_STATUS, TOPIC_SUMMARY, TOPIC_TRIAL_METRICS, TOPIC_TRIAL_RESULTS, TOPIC_TRIALS_RECORDED
from grasp_eval_core.ids import TrialId
from grasp_eval_core.trials import (ErroredTrials, PosePair, TrialRow, TrialsWriter,
                                   final_dev_mm_from_m, read_trials)

from .aggregate import SummaryRow, summarize
from .params import MetricsParams
from .pose_error import METRIC_KEYS, MetricsEngine
from grasp_eval_core.se3 import MM, DEG



class MetricsNode(Node):
    def __init__(self) -> None:
        super().__init__("grasp_eval_metrics")
        self.params = declare(self, MetricsParams)
        self.run_id = self.params.run_id
        dataset_dir = self.params.dataset
        self.trials_csv = Path(self.params.trials_csv)
        self.report_dir = self.params.report_dir
        self.exit_when_done = self.params.exit_when_done
        try:
            self.reference_grasps = json.loads(self.params.reference_grasps or "{}")
        except ValueError as exc:
            raise InputError(f"not JSON: {exc}", source="parameter reference_grasps") from None
        self.margins_file = self.params.margins_file or None
        self.dataset_dir = dataset_dir
        self.engine = MetricsEngine(BopDataset(dataset_dir) if dataset_dir else None)

        # Everything already in the table (a resumed run) counts; nothing is written twice.
        self.rows: dict[TrialId, TrialRow] = {}
        if self.trials_csv.exists():
            self.rows = {r.id: r for r in read_trials(self.trials_csv)}
        self.writer = TrialsWriter(self.trials_csv)
        self.writer.open()
        # Keyed by the pose pair id as sent (PoseEstimate.pose_pair_id), as results name it.
        self.pairs: dict[str, tuple[PosePair, dict[str, float]]] = {}
        # Errored trials are logged beside the table: a restarted node still counts those it
        # acknowledged (the bridge does not send them again).
        self.errored_log = ErroredTrials(self.trials_csv)
        self.errored: set[TrialId] = set(self.errored_log.read()) - set(self.rows)
        self.expected: set[TrialId] = set(self.rows) | self.errored  # trials this run must produce
        self.run_done = False
        self.finished = False
        self._dirty = True

        self.pub_metrics = self.create_publisher(TrialMetrics, TOPIC_TRIAL_METRICS, QOS_RELIABLE)
        self.pub_summary = self.create_publisher(EvalSummary, TOPIC_SUMMARY, QOS_LATCHED)
        self.pub_leaderboard = self.create_publisher(Leaderboard, TOPIC_LEADERBOARD, QOS_LATCHED)
        # Rows already in the table when this node starts are not acknowledged again: the
        # bridge reads the table itself when it starts, and a trial it holds as answered but
        # never acknowledged (this node died between the write and the acknowledgement) is
        # re-run, and the duplicate result acknowledged (see DESIGN.md, Work distribution).
        self.pub_recorded = self.create_publisher(TrialsRecorded, TOPIC_TRIALS_RECORDED, QOS_RELIABLE)
        self.create_subscription(PoseEstimate, TOPIC_ESTIMATES, self._on_estimate, QOS_RELIABLE)
        self.create_subscription(GraspTrialResult, TOPIC_TRIAL_RESULTS, self._on_result, QOS_RELIABLE)
        self.create_subscription(RunStatus, TOPIC_RUN_STATUS, self._on_status, QOS_LATCHED)
        self.create_timer(1.0, self._publish_summary)
        # Ready once its outputs reach the nodes it waits for (the recorder, the run script's
        # monitor): the bridge starts the run only after this announcement.
        self.readiness = Readiness(self, self.run_id, [TOPIC_ESTIMATES, TOPIC_TRIAL_RESULTS,
                                                       TOPIC_RUN_STATUS])
        self._outputs = (self.pub_metrics, self.pub_summary, self.pub_leaderboard, self.pub_recorded)
        self._announce_timer = self.create_timer(0.05, self._announce_when_reached)

    def _announce_when_reached(self) -> None:
        if self.readiness.reached(self._outputs, self.params.wait_for_nodes):
            self.readiness.announce()
            self._announce_timer.cancel()

    # -- callbacks -------------------------------------------------------------------------
    def _on_estimate(self, msg: PoseEstimate) -> None:
        if msg.run_id != self.run_id:
            return
        if msg.pose_pair_id in self.pairs:  # a re-dispatch: same pose pair, maybe fewer grippers
            pair = self.pairs[msg.pose_pair_id][0]
            self.expected.update(pair.id.trial(g) for g in msg.grippers)
            return
        pair = pose_pair_from_msg(msg)
        try:
            trials = [pair.id.trial(g) for g in msg.grippers]
        except ValueError as exc:  # from a foreign publisher: named, and nothing else happens
            self.get_logger().error(f"PoseEstimate {msg.pose_pair_id!r} ignored: {exc}")
            return
        self.expected.update(trials)
        try:
            errors = self.engine.errors(pair, camera_k_from_msg(msg))
        except InputError as exc:
            self.get_logger().error(f"{msg.pose_pair_id}: metrics not computed: {exc}")
            errors = {}
        self.pairs[msg.pose_pair_id] = (pair, errors)
        if errors:
            self.pub_metrics.publish(self._metrics_msg(msg, errors))

    def _on_result(self, msg: GraspTrialResult) -> None:
        if msg.run_id != self.run_id:
            return
        if msg.pose_pair_id not in self.pairs:
            # Its estimate was missed (e.g. this node restarted): the result carries the pair.
            self._on_estimate(msg.pose_pair)
        if msg.pose_pair_id not in self.pairs:
            self._acknowledge(msg, errored=True)  # its pose pair was refused (logged)
            return
        pair, errors = self.pairs[msg.pose_pair_id]
        try:
            trial = pair.id.trial(msg.gripper)
        except ValueError as exc:
            self.get_logger().error(f"GraspTrialResult {msg.trial_id!r} ignored: {exc}")
            self._acknowledge(msg, errored=True)
            return
        if msg.status != GraspTrialResult.STATUS_OK:
            if trial not in self.errored and trial not in self.rows:  # counted once
                self.errored_log.append(trial, msg.error)
                self.errored.add(trial)
            self.get_logger().error(f"{trial}: trial failed to run: {msg.error}")
            self._acknowledge(msg, errored=True)
            self._dirty = True
            self._check_finished()
            return
        row = pair.trial(msg.gripper, success=bool(msg.success),
                         fail_stage=msg.fail_stage or None,
                         final_dev_mm=final_dev_mm_from_m(msg.final_deviation),
                         **{k: errors.get(k) for k in METRIC_KEYS})
        if row.id in self.rows:
            # A duplicate (a worker presumed lost finished after all, or the bridge re-ran a
            # trial it never heard acknowledged): not written again, acknowledged again.
            self._acknowledge(msg, errored=False)
            return
        self.writer.write(row)  # flushed (fsync) before it returns
        self.rows[row.id] = row
        self.errored.discard(row.id)  # errored in an earlier run, retried with success now
        self._acknowledge(msg, errored=False)
        self._dirty = True
        self._check_finished()

    def _acknowledge(self, result: GraspTrialResult, *, errored: bool) -> None:
        """Tell the bridge this trial is accounted for: its row is durably in the table, or
        its error is counted (one message per result handled: the batch of one callback)."""
        msg = TrialsRecorded()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.run_id = self.run_id
        msg.pose_pair_ids, msg.grippers, msg.errored = [result.pose_pair_id], [result.gripper], [errored]
        self.pub_recorded.publish(msg)

    def _on_status(self, msg: RunStatus) -> None:
        if msg.run_id != self.run_id:
            return
        if msg.state == RunStatus.STATE_DONE:
            self.run_done = True
            self._check_finished()

    # -- outputs ---------------------------------------------------------------------------
    def _check_finished(self) -> None:
        if self.finished or not self.run_done:
            return
        if not self.expected <= (set(self.rows) | self.errored):
            return
        self.finished = True
        self.writer.close()
        if self.report_dir and not self.rows:
            self.get_logger().warning("the run produced no trials: no report written")
        elif self.report_dir:
            from .commands.report import write_report

            from .leaderboard import run_leaderboard

            rows = list(self.rows.values())
            datasets = [self.dataset_dir] if self.dataset_dir else []
            board = run_leaderboard(rows, datasets)  # once: for the report and the topic
            paths = write_report(rows, Path(self.report_dir), plots=self.params.plots,
                                 reference_grasps=self.reference_grasps, datasets=datasets,
                                 margins=self.margins_file, board=board)
            self.get_logger().info(f"report written to {self.report_dir} ({len(paths)} files)")
            self.pub_leaderboard.publish(self._leaderboard_msg(board))
        self._dirty = True
        self._publish_summary()

    def _publish_summary(self) -> None:
        if not self._dirty:
            return
        self._dirty = False
        msg = EvalSummary()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.run_id = self.run_id
        msg.trials_expected = len(self.expected)
        msg.trials_done = len(self.rows) + len(self.errored)
        msg.trials_errored, msg.finished = len(self.errored), self.finished
        msg.rows = [summary_row_msg(s) for s in summarize(list(self.rows.values()))]
        self.pub_summary.publish(msg)

    def _leaderboard_msg(self, board: list[Any]) -> Leaderboard:
        from .leaderboard import disagreements

        msg = Leaderboard()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.run_id = self.run_id
        msg.rows = [leaderboard_row_msg(r) for r in board]
        msg.disagreements = disagreements(board)
        return msg

    def _metrics_msg(self, est: PoseEstimate, e: dict[str, float]) -> TrialMetrics:
        msg = TrialMetrics()
        msg.header.stamp, msg.header.frame_id = self.get_clock().now().to_msg(), est.header.frame_id
        msg.run_id, msg.pose_pair_id = est.run_id, est.pose_pair_id
        msg.estimator, msg.dataset = est.estimator, est.dataset
        msg.scene_id, msg.im_id, msg.obj_id, msg.gt_id = est.scene_id, est.im_id, est.obj_id, est.gt_id
        msg.rotation_error = e["re_deg"] * DEG
        msg.translation_error, msg.translation_error_view = e["te_mm"] * MM, e["te_view_mm"] * MM
        msg.add_s, msg.mssd, msg.mspd = e["add_s_mm"] * MM, e["mssd_mm"] * MM, e["mspd_px"]
        return msg


def summary_row_msg(s: SummaryRow) -> EvalSummaryRow:
    """A summary cell in SI units (the tables use deg and mm)."""
    m = EvalSummaryRow()
    m.estimator, m.dataset, m.obj_id, m.gripper, m.n = s.estimator, s.dataset, s.obj_id, s.gripper, s.n
    m.rotation_error_median = s.re_med_deg * DEG
    m.translation_error_median, m.translation_error_p90 = s.te_med_mm * MM, s.te_p90_mm * MM
    m.add_s_median, m.mssd_median, m.mspd_median = s.add_s_med_mm * MM, s.mssd_med_mm * MM, s.mspd_med_px
    m.success_rate = s.success_rate
    m.auc_rotation_error, m.auc_translation_error = s.auc_re, s.auc_te
    m.auc_add_s, m.auc_mssd = s.auc_add_s, s.auc_mssd
    return m


def leaderboard_row_msg(r: Any) -> LeaderboardRow:
    """A metrics_node.leaderboard.LeaderboardRow as a message (no rank: 0)."""
    m = LeaderboardRow()
    m.dataset, m.gripper, m.estimator, m.source = r.dataset, r.gripper, r.estimator, r.source
    m.n_objects, m.n_trials = r.n_objects, r.n_trials
    m.success_rate, m.rank_success = r.success_rate, r.rank_success or 0
    m.ar_mssd, m.ar_mspd, m.ar, m.rank_ar = r.ar_mssd, r.ar_mspd, r.ar, r.rank_ar or 0
    return m


def main(argv: list[str] | None = None) -> int:
    def close(node: MetricsNode) -> None:
        node.writer.close()

    def finish(node: MetricsNode, spin: Callable[[float], None]) -> None:
        # The final summary is latched: a node it waits for (the run script's monitor, the
        # recorder) that has not matched yet on a busy machine gets it once it matches, but
        # only while this node lives. So wait for them (bounded), then for their acks.
        wait_until(lambda: node.readiness.reached([node.pub_summary], node.params.wait_for_nodes),
                   15.0, spin)
        node.pub_summary.wait_for_all_acked(rclpy.duration.Duration(seconds=5))
        close(node)

    return run_node(MetricsNode, "grasp_eval_metrics", argv, on_done=finish, on_interrupt=close,
                    done=lambda node: node.finished and node.exit_when_done)


if __name__ == "__main__":
    sys.exit(main())
