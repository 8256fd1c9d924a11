"""The bridge node: pose pairs in, dispatched trials out.

Dataset mode: a BOP dataset and one or more BOP results CSVs are matched into pose pairs
(pose_pairs.py). Each pair is sent, when a simulator worker has a free slot (dispatch.py),
as a PoseEstimate on /grasp_eval/estimates plus the two PoseStamped on
/grasp_eval/pose/{estimated,ground_truth}. The run ends explicitly: RunStatus DONE once every
pair has a result for every gripper and the metrics node has acknowledged each of those
trials as recorded (/grasp_eval/trials_recorded). Live mode is in live.py (the pure core) and
live_node.py (the node; same dispatching).

Run: python -m pose_estimate_bridge.node --ros-args -p dataset:=DIR -p results:="['a.csv']"
"""
from __future__ import annotations

import os
import signal
import sys
import time
from pathlib import Path

import rclpy
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node

from geometry_msgs.msg import TransformStamped
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import MarkerArray

from grasp_eval_msgs.msg import GraspTrialResult, PoseEstimate, RunStatus, TrialsRecorded, WorkerStatus

from grasp_eval_core.bop import BopDataset
from .dispatch import Dispatcher
from .messages import pose_estimate_msg, pose_stamped
from .pose_pairs import camera_k, pose_pairs_from_results
from .markers import ESTIMATE_COLOR, GT_COLOR, camera_marker, display_triangles, mesh_marker
from .ros_common import (QOS_LATCHED, QOS_RELIABLE, TOPIC_ESTIMATES, TOPIC_MARKERS,
                         TOPIC_POSE_ESTIMATED, TOPIC_POSE_GROUND_TRUTH, TOPIC_RUN_STATUS,
                         TOPIC_TF, TOPIC_TRIAL_RESULTS, TOPIC_TRIALS_RECORDED, TOPIC_WORKERS,
                         run_node)
from grasp_eval_core.trials import PosePair, read_trials
from grasp_eval_core.study import GRIPPERS

# Test hook, for the integration tests only (tests/integration/graph_run.py, BridgeHold).
# When this variable names a file that holds one of the points below, the bridge that
# reaches that point removes the file and stops itself with SIGSTOP: the run cannot end
# until the test sends SIGCONT, so a test acts at that exact moment instead of racing for
# it. Removing the file is what claims it: it holds once (a restarted bridge finds nothing),
# and a test that removes it first has disarmed it.
TEST_HOLD_ENV = "GRASP_EVAL_TEST_HOLD_BRIDGE"
HOLD_DONE = "done"   # every trial is acknowledged as in the table; RunStatus DONE is not published yet
HOLD_EXIT = "exit"   # DONE was published and acknowledged; the bridge is about to exit


def hold_for_test(point: str) -> None:
    """Stop this process here if the test hook is armed at `point` (see TEST_HOLD_ENV)."""
    path = os.environ.get(TEST_HOLD_ENV)
    if not path:
        return
    try:
        if Path(path).read_text().strip() != point:
            return
        os.unlink(path)
    except OSError:  # not armed, or the test disarmed it first
        return
    os.kill(os.getpid(), signal.SIGSTOP)


class BridgeNode(Node):
    """Publishes the run's pose pairs to simulator workers, a bounded number at a time."""

    def __init__(self) -> None:
        super().__init__("grasp_eval_bridge")
        p = self.declare_parameter
        self.run_id = p("run_id", "run").value
        self.dataset_dir = p("dataset", "").value
        self.results = list(p("results", [""]).value)
        self.estimators = [e for e in p("estimators", [""]).value if e]
        self.grippers = list(p("grippers", list(GRIPPERS)).value)
        self.min_visib = float(p("min_visib", 0.0).value)
        self.on_bad_row = p("on_bad_row", "error").value
        self.ortho_tol = float(p("ortho_tol", 1e-3).value)
        self.window = int(p("window", 8).value)
        self.worker_timeout = float(p("worker_timeout", 10.0).value)
        self.resume_from = p("resume_from", "").value          # trials CSV of this run
        self.min_subscribers = int(p("min_subscribers", 1).value)      # on /grasp_eval/estimates
        self.min_pose_subscribers = int(p("min_pose_subscribers", 0).value)  # e.g. the recorder
        self.limit = int(p("limit", 0).value)                   # 0 = all pose pairs
        # With a trials table (resume_from) the run is done when the metrics node has
        # acknowledged every trial as recorded in it, not merely answered: a trial answered
        # but not acknowledged this long (the metrics node was down) is run again.
        self.verify_grace_s = float(p("verify_grace_s", 10.0).value)
        self.visualize = bool(p("visualize", True).value)       # camera + meshes for Foxglove

        self.pub_estimates = self.create_publisher(PoseEstimate, TOPIC_ESTIMATES, QOS_RELIABLE)
        self.pub_est_pose = self.create_publisher(PoseStamped, TOPIC_POSE_ESTIMATED, QOS_RELIABLE)
        self.pub_gt_pose = self.create_publisher(PoseStamped, TOPIC_POSE_GROUND_TRUTH, QOS_RELIABLE)
        self.pub_status = self.create_publisher(RunStatus, TOPIC_RUN_STATUS, QOS_LATCHED)
        self.pub_markers = self.create_publisher(MarkerArray, TOPIC_MARKERS, QOS_RELIABLE)
        self.pub_tf = self.create_publisher(TFMessage, TOPIC_TF, QOS_RELIABLE)
        self._shown_obj: int | None = None
        self._markers: dict[tuple, MarkerArray] = {}  # (obj_id, camera K, frame) -> markers
        self.dataset = None
        self.create_subscription(WorkerStatus, TOPIC_WORKERS, self._on_worker, QOS_RELIABLE)
        self.create_subscription(GraspTrialResult, TOPIC_TRIAL_RESULTS, self._on_result, QOS_RELIABLE)
        self.sub_recorded = self.create_subscription(TrialsRecorded, TOPIC_TRIALS_RECORDED,
                                                     self._on_recorded, QOS_RELIABLE)

        self.dispatcher = Dispatcher(self.window, self.worker_timeout)
        self.messages: dict[str, PoseEstimate] = {}
        self.state = RunStatus.STATE_STARTING
        # (pose pair, gripper) accounted for by the metrics node: in the table when this
        # bridge started, or acknowledged since (recorded, or counted as errored).
        self.recorded: set[tuple[str, str]] = set()
        self.done = self._done_trials()
        self.input_done = False  # no more pose pairs will come (dataset read / live input ended)
        self.rejected = 0        # live mode: estimates not evaluated
        self._verify: tuple[float, int] | None = None  # since when, how many trials missing
        self.load_pairs()
        self._publish_status("loaded")
        self.create_timer(0.05, self._tick)
        self.create_timer(1.0, lambda: self._publish_status())

    # -- pose pairs ------------------------------------------------------------------------
    def load_pairs(self) -> None:
        """Dataset mode: every matched GT instance of every results file, in order."""
        self.dataset = BopDataset(Path(self.dataset_dir))
        pairs, sources = pose_pairs_from_results(
            self.dataset, [Path(r) for r in self.results if r], min_visib=self.min_visib,
            on_bad_row=self.on_bad_row, ortho_tol=self.ortho_tol, estimators=self.estimators or None)
        for s in sources:
            self.get_logger().info(f"{s.path.name}: estimator {s.estimator!r}: {s.read.summary()}; "
                                   f"{s.match_summary}")
            for line, problem in s.read.skipped:
                self.get_logger().warning(f"{s.path}:{line}: skipped: {problem}")
        if self.limit > 0:
            pairs = pairs[: self.limit]
        for row in pairs:
            self.add_pair(row, camera_k(self.dataset, row))
        resumed = sum(1 for s in self.dispatcher.pairs.values() if s.complete)
        self.get_logger().info(f"{len(pairs)} pose pairs x {len(self.grippers)} grippers"
                               + (f"; {resumed} pose pairs already done (resumed)" if resumed else ""))
        self.input_done = True

    def add_pair(self, row: PosePair, K, stamp=None) -> str:
        """Queue one pose pair for the simulator workers; returns its id.

        `stamp` (builtin_interfaces/Time): the image's stamp in live mode; in dataset mode the
        messages are stamped when dispatched.
        """
        msg = pose_estimate_msg(row, K, run_id=self.run_id, seq=len(self.messages),
                                grippers=self.grippers)
        if stamp is not None:
            msg.header.stamp = stamp
        return self.add_message(msg)

    def add_message(self, msg: PoseEstimate) -> str:
        """Queue a ready PoseEstimate (e.g. a recorded one: its poses are kept bit for bit)."""
        pid = msg.pose_pair_id
        msg.run_id, msg.seq, msg.grippers = self.run_id, len(self.messages), list(self.grippers)
        msg.assigned_worker, msg.attempt = "", 0
        self.messages[pid] = msg
        self.dispatcher.add(pid, msg.seq, set(self.grippers), already_done=self.done.get(pid))
        return pid

    def _done_trials(self) -> dict[str, set[str]]:
        """The trials table, read once at start (a resumed run, or this bridge restarted):
        its trials are recorded, and those with an outcome are not run again. After this the
        bridge learns what is recorded from the metrics node's acknowledgements only."""
        done: dict[str, set[str]] = {}
        if self.resume_from and Path(self.resume_from).exists():
            for row in read_trials(self.resume_from):
                # The dispatcher's keys are the pose pair ids as sent (str of PosePairId).
                pid = str(row.id.pose_pair)
                self.recorded.add((pid, row.gripper))
                if row.success is not None:
                    done.setdefault(pid, set()).add(row.gripper)
        return done

    # -- callbacks -------------------------------------------------------------------------
    def _on_worker(self, msg: WorkerStatus) -> None:
        requeued = self.dispatcher.heartbeat(msg.worker, msg.incarnation, msg.capacity,
                                             list(msg.grippers), time.monotonic(),
                                             in_flight=list(msg.in_flight))
        if requeued:
            self.get_logger().warning(f"worker {msg.worker} restarted: re-dispatching {len(requeued)} pose pairs")

    def _on_result(self, msg: GraspTrialResult) -> None:
        if msg.run_id != self.run_id:
            return
        self.dispatcher.result(msg.pose_pair_id, msg.gripper, msg.worker)

    def _on_recorded(self, msg: TrialsRecorded) -> None:
        if msg.run_id != self.run_id:
            return
        self.recorded.update(zip(msg.pose_pair_ids, msg.grippers))

    def _tick(self) -> None:
        now = time.monotonic()
        if self.state == RunStatus.STATE_STARTING:
            if (self.pub_estimates.get_subscription_count() < self.min_subscribers
                    or self.pub_est_pose.get_subscription_count() < self.min_pose_subscribers
                    or self.pub_gt_pose.get_subscription_count() < self.min_pose_subscribers
                    or self.pub_status.get_subscription_count() < self.min_pose_subscribers
                    # the metrics node's acknowledgements must reach us before any trial runs
                    or (self.resume_from and self.sub_recorded.get_publisher_count() < 1)):
                return
            self.state = RunStatus.STATE_RUNNING
            self._publish_status("running")
        if self.state != RunStatus.STATE_RUNNING:
            return
        lost = self.dispatcher.expire(now)
        if lost:
            self.get_logger().warning(f"a worker went silent: re-dispatching {len(lost)} pose pairs")
        for a in self.dispatcher.assign(now):
            msg = self.messages[a.pair_id]
            first = a.attempt == 0 and msg.assigned_worker == ""
            msg.assigned_worker, msg.attempt, msg.grippers = a.worker, a.attempt, list(a.grippers)
            if first and msg.header.stamp.sec == 0 and msg.header.stamp.nanosec == 0:
                msg.header.stamp = self.get_clock().now().to_msg()
            if first:
                # The two plain poses, once per pose pair, for tools that speak only PoseStamped.
                self.pub_est_pose.publish(pose_stamped(msg, "estimate"))
                self.pub_gt_pose.publish(pose_stamped(msg, "ground_truth"))
                if self.visualize:
                    self._show(msg)
            self.pub_estimates.publish(msg)
        if self.input_done and self.dispatcher.finished and self._all_recorded(now):
            hold_for_test(HOLD_DONE)
            self.state = RunStatus.STATE_DONE
            self._publish_status("every trial is recorded")

    def _all_recorded(self, now: float) -> bool:
        """Every answered trial is accounted for by the metrics node: in the table at start,
        or acknowledged since (its row flushed, or its error counted). Without resume_from
        the bridge waits for no acknowledgement: answered is enough."""
        if not self.resume_from:
            return True
        missing: dict[str, set[str]] = {}
        for pid, state in self.dispatcher.pairs.items():
            for g in state.grippers:
                if (pid, g) not in self.recorded:
                    missing.setdefault(pid, set()).add(g)
        n = sum(len(g) for g in missing.values())
        if n == 0:
            return True
        if self._verify is None or self._verify[1] != n:
            self._verify = (now, n)  # still arriving: give the metrics node time
            return False
        if now - self._verify[0] >= self.verify_grace_s:
            self.get_logger().warning(f"{n} trials were answered but the metrics node never "
                                      "acknowledged them as recorded (was it down?): running them again")
            for pid, grippers in missing.items():
                self.dispatcher.reopen(pid, grippers)
            self._verify = None
        return False

    def _show(self, msg: PoseEstimate) -> None:
        """Foxglove: frames `ground_truth` and `estimate` under the camera on /tf, and the
        object's mesh attached to both (sent again only when the object changes)."""
        tf = TFMessage()
        for child, pose in (("ground_truth", msg.ground_truth), ("estimate", msg.estimate)):
            t = TransformStamped()
            t.header = msg.header
            t.child_frame_id = child
            t.transform.translation.x, t.transform.translation.y, t.transform.translation.z = (
                pose.position.x, pose.position.y, pose.position.z)
            t.transform.rotation = pose.orientation
            tf.transforms.append(t)
        self.pub_tf.publish(tf)
        if self._shown_obj == msg.obj_id or self.dataset is None:
            return
        self._shown_obj = msg.obj_id
        # Built once per object and camera: making thousands of Point messages in Python was
        # most of the bridge's CPU when the object changes from one pose pair to the next.
        key = (msg.obj_id, tuple(msg.camera_k), msg.header.frame_id)
        markers = self._markers.get(key)
        if markers is None:
            mesh = self.dataset.model_mesh(msg.obj_id)
            tri = display_triangles(mesh.vertices * 1e-3, mesh.faces)
            markers = self._markers[key] = MarkerArray()
            markers.markers = [
                camera_marker(msg.camera_k, frame_id=msg.header.frame_id),
                mesh_marker(tri, frame_id="ground_truth", ns="pose_pair/ground_truth", marker_id=0,
                            rgba=GT_COLOR, frame_locked=True),
                mesh_marker(tri, frame_id="estimate", ns="pose_pair/estimate", marker_id=0,
                            rgba=ESTIMATE_COLOR, frame_locked=True)]
        for m in markers.markers:
            m.header.stamp = msg.header.stamp
        self.pub_markers.publish(markers)

    def _publish_status(self, message: str = "") -> None:
        d = self.dispatcher
        msg = RunStatus()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.run_id, msg.state = self.run_id, self.state
        msg.pose_pairs_total, msg.pose_pairs_dispatched, msg.pose_pairs_done = (
            d.total, d.dispatched, d.completed)
        msg.estimates_rejected = self.rejected
        if not message and self.state == RunStatus.STATE_STARTING:
            # What the run waits for, e.g. workers on other machines that have not joined yet.
            message = (f"starting: waiting for subscribers on {TOPIC_ESTIMATES} "
                       f"({self.pub_estimates.get_subscription_count()} of {self.min_subscribers}: "
                       f"workers {len(d.workers)}, metrics, recorder)")
        msg.message = message or f"{d.in_flight} in flight, {d.redispatched} re-dispatched, {d.duplicates} duplicate results"
        self.pub_status.publish(msg)


def main(argv: list[str] | None = None, node_class: type[BridgeNode] = BridgeNode) -> int:
    def acked(node: BridgeNode) -> None:
        # An exiting publisher loses what was not acknowledged yet.
        for pub in (node.pub_estimates, node.pub_status):
            pub.wait_for_all_acked(rclpy.duration.Duration(seconds=5))
        hold_for_test(HOLD_EXIT)

    def aborted(node: BridgeNode) -> None:
        node.state = RunStatus.STATE_ABORTED

    return run_node(node_class, "grasp_eval_bridge", argv, on_done=acked, on_interrupt=aborted,
                    done=lambda node: node.state == RunStatus.STATE_DONE)


if __name__ == "__main__":
    sys.exit(main())
