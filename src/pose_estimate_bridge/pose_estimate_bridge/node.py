"""The bridge node: pose pairs in, dispatched trials out.

One node, composed with a pair source (sources.py): dataset mode (BOP results files matched
with the dataset's ground truth, pose_pairs.py), live mode (the dataset played as a camera,
live estimates paired as they come; live.py is its pure core, live_source.py the source) or
replay mode (the PoseEstimates of a recorded bag). Each pair is sent, when a simulator
worker has a free slot (dispatch.py), as a PoseEstimate on /grasp_eval/estimates plus the
two PoseStamped on /grasp_eval/pose/{estimated,ground_truth}. The run starts once the nodes
it names (wait_for_nodes) have announced themselves on /grasp_eval/ready and this bridge's
outputs reach them, and ends explicitly: RunStatus DONE once every pair has a result for
every gripper and the metrics node has acknowledged each of those trials as recorded
(/grasp_eval/trials_recorded).

Run: python -m pose_estimate_bridge.node --ros-args -p dataset:=DIR -p results:="['a.csv']"
     (-p source:=live -p estimate_topics:="['/dope/pose_soup=4']", or -p source:=replay
     -p replay_from:="['bags/<run>/<run>_0.mcap']")
"""
from __future__ import annotations

import os
import signal
import sys
import time
from pathlib import Path
from typing import Any

import rclpy
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, TransformStamped
from rclpy.node import Node
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import MarkerArray

from grasp_eval_msgs.msg import GraspTrialResult, PoseEstimate, RunStatus, TrialsRecorded, WorkerStatus

from grasp_eval_core.bop import BopDataset
from grasp_eval_core.trials import PosePair, read_trials
from grasp_eval_ros.markers import ESTIMATE_COLOR, GT_COLOR, camera_marker, display_triangles, mesh_marker
from grasp_eval_ros.messages import pose_estimate_msg, pose_stamped
from grasp_eval_ros.params import declare
from grasp_eval_ros.readiness import Readiness
from grasp_eval_ros.runtime import run_node
from grasp_eval_ros.topics import (QOS_LATCHED, QOS_RELIABLE, TOPIC_ESTIMATES, TOPIC_MARKERS,
                                   TOPIC_POSE_ESTIMATED, TOPIC_POSE_GROUND_TRUTH, TOPIC_RUN_STATUS,
                                   TOPIC_TF, TOPIC_TRIAL_RESULTS, TOPIC_TRIALS_RECORDED, TOPIC_WORKERS)

from .dispatch import Dispatcher
from .params import BridgeParams
from .sources import PairSource, make_source

# Test hook, for the integration tests only (tests/integration/graph_run.py, BridgeHold).
# When this variable names a file that holds one of the points below, the bridge that
# reaches that point renames the file to <file>.<its pid> and stops itself with SIGSTOP: the
# run cannot end until the test sends SIGCONT, so a test acts at that exact moment instead of
# racing for it. The rename is what claims it and names the holder: it holds once (a
# restarted bridge finds nothing), and a test that removes the file first has disarmed it.
TEST_HOLD_ENV = "GRASP_EVAL_TEST_HOLD_BRIDGE"
HOLD_START = "start"  # before it reads its inputs, announces itself or publishes a RunStatus
HOLD_DONE = "done"   # every trial is acknowledged as in the table; RunStatus DONE is not published yet
HOLD_EXIT = "exit"   # DONE was published and acknowledged; the bridge is about to exit
WAITING_NOTICE_S = 3.0  # a worker not usable this long after its first heartbeat is logged
STARTING_NOTICE_S = 30.0  # a start that waits this long says what for in the log, this often


def hold_for_test(point: str) -> None:
    """Stop this process here if the test hook is armed at `point` (see TEST_HOLD_ENV)."""
    path = os.environ.get(TEST_HOLD_ENV)
    if not path:
        return
    try:
        if Path(path).read_text().strip() != point:
            return
        os.rename(path, f"{path}.{os.getpid()}")
    except OSError:  # not armed, or the test disarmed it first
        return
    os.kill(os.getpid(), signal.SIGSTOP)


class BridgeNode(Node):
    """Publishes the run's pose pairs to simulator workers, a bounded number at a time."""

    def __init__(self) -> None:
        super().__init__("grasp_eval_bridge")
        self.params = declare(self, BridgeParams)
        self.run_id = self.params.run_id
        self.grippers = list(self.params.grippers)
        self.resume_from = self.params.resume_from
        self.dataset = BopDataset(Path(self.params.dataset)) if self.params.dataset else None

        self.pub_estimates = self.create_publisher(PoseEstimate, TOPIC_ESTIMATES, QOS_RELIABLE)
        self.pub_est_pose = self.create_publisher(PoseStamped, TOPIC_POSE_ESTIMATED, QOS_RELIABLE)
        self.pub_gt_pose = self.create_publisher(PoseStamped, TOPIC_POSE_GROUND_TRUTH, QOS_RELIABLE)
        self.pub_status = self.create_publisher(RunStatus, TOPIC_RUN_STATUS, QOS_LATCHED)
        self.pub_markers = self.create_publisher(MarkerArray, TOPIC_MARKERS, QOS_RELIABLE)
        self.pub_tf = self.create_publisher(TFMessage, TOPIC_TF, QOS_RELIABLE)
        self._shown_obj: int | None = None
        self._markers: dict[tuple, MarkerArray] = {}  # (obj_id, camera K, frame) -> markers
        self.create_subscription(WorkerStatus, TOPIC_WORKERS, self._on_worker, QOS_RELIABLE)
        self.create_subscription(GraspTrialResult, TOPIC_TRIAL_RESULTS, self._on_result, QOS_RELIABLE)
        self.sub_recorded = self.create_subscription(TrialsRecorded, TOPIC_TRIALS_RECORDED,
                                                     self._on_recorded, QOS_RELIABLE)
        self.readiness = Readiness(self, self.run_id, [TOPIC_WORKERS, TOPIC_TRIAL_RESULTS,
                                                       TOPIC_TRIALS_RECORDED])
        self._waiting_since: dict[tuple[str, str], float] = {}  # (worker, incarnation): since
        self._waiting_logged: set[tuple[str, str]] = set()
        self._worker_names: set[str] = set()  # every worker that announced itself

        self.dispatcher = Dispatcher(self.params.window, self.params.worker_timeout)
        self.messages: dict[str, PoseEstimate] = {}
        self.state = RunStatus.STATE_STARTING
        self._starting_since = time.monotonic()
        self._starting_said = self._starting_since  # when the log last said what it waits for
        # (pose pair, gripper) accounted for by the metrics node: in the table when this
        # bridge started, or acknowledged since (recorded, or counted as errored).
        self.recorded: set[tuple[str, str]] = set()
        self.input_done = False  # no more pose pairs will come (dataset read / live input ended)
        self.rejected = 0        # live mode: estimates not evaluated
        self._verify: tuple[float, int] | None = None  # since when, how many trials missing
        hold_for_test(HOLD_START)
        # Said before the inputs are read (a large results file takes a while), so the run
        # script knows this bridge is heard however long that takes (run_graph.bridge_cut_off).
        self._publish_status("loading the inputs")
        self.done = self._done_trials()
        self.source: PairSource = make_source(self.params.source)
        self.source.attach(self)
        self.readiness.announce()  # its subscriptions exist: workers may publish to it
        self._publish_status("loaded")
        self.create_timer(0.05, self._tick)
        self.create_timer(1.0, lambda: self._publish_status())

    # -- pose pairs (called by the source) -------------------------------------------------
    @property
    def running(self) -> bool:
        return self.state == RunStatus.STATE_RUNNING

    def close_input(self) -> None:
        """No more pose pairs will come: the run ends once those queued are recorded."""
        self.input_done = True

    def add_pair(self, row: PosePair, K: Any, stamp: Time | None = None) -> str:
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

    def destroy_node(self) -> None:
        # Every way out of main() passes here (the live source writes its final counters).
        self.source.close()
        super().destroy_node()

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
        known = self.dispatcher.workers.get(msg.worker)
        if known is None or known.incarnation != msg.incarnation:
            # A worker new to the dispatcher (or restarted) is used once it has announced
            # itself and this bridge's estimates reach it; until then its heartbeats wait.
            waiting = self._worker_waiting_for(msg.worker)
            if waiting:
                # Said once, when it lasts: a heartbeat often comes just before its
                # announcement (another topic), which is no news.
                key = (msg.worker, msg.incarnation)
                since = self._waiting_since.setdefault(key, time.monotonic())
                if time.monotonic() - since > WAITING_NOTICE_S and key not in self._waiting_logged:
                    self._waiting_logged.add(key)
                    self.get_logger().info(f"worker {msg.worker}: not used yet: waiting for {waiting}")
                return
        requeued = self.dispatcher.heartbeat(msg.worker, msg.incarnation, msg.capacity,
                                             list(msg.grippers), time.monotonic(),
                                             in_flight=list(msg.in_flight))
        if requeued:
            self.get_logger().warning(f"worker {msg.worker} restarted: re-dispatching {len(requeued)} pose pairs")

    def _worker_waiting_for(self, worker: str) -> str:
        """What using `worker` waits for: its announcement, and the estimates reaching it and
        every other announced node that is still there (a worker that went silent is not)."""
        if worker not in self.readiness.announced:
            return f"{worker} to announce itself"
        self._worker_names.add(worker)
        return "; ".join(self.readiness.waiting_for(self.pub_estimates,
                                                    announced=self._present(also=worker)))

    def _present(self, also: str = "") -> dict[str, tuple[str, ...]]:
        """The announcements that still count: a worker's while it heartbeats (a worker that
        went away has no subscription left to wait for), every other node's always (the
        run script restarts them under the same name)."""
        return {n: topics for n, topics in self.readiness.announced.items()
                if n == also or n in self.dispatcher.workers or n not in self._worker_names}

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
            waiting = self._waiting_for()
            if waiting:
                if now - self._starting_said >= STARTING_NOTICE_S:
                    # RunStatus says it too, but only the log outlives a run that never starts
                    self._starting_said = now
                    self.get_logger().info(f"still starting after {now - self._starting_since:.0f} s: "
                                           f"waiting for {waiting}")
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
                if self.params.visualize:
                    self._show(msg)
            self.pub_estimates.publish(msg)
        if self.input_done and self.dispatcher.finished and self._all_recorded(now):
            hold_for_test(HOLD_DONE)
            self.state = RunStatus.STATE_DONE
            self._publish_status("every trial is recorded")

    def _waiting_for(self) -> str:
        """What the run's start still waits for ("" = nothing), for RunStatus.message."""
        required = self.params.wait_for_nodes
        missing = [w for pub in (self.pub_estimates, self.pub_est_pose, self.pub_gt_pose,
                                 self.pub_status)
                   for w in self.readiness.waiting_for(pub, required, announced=self._present())]
        workers = len(self.dispatcher.workers)
        if workers < self.params.min_workers:
            missing.append(f"simulator workers ({workers} of {self.params.min_workers})")
        if self.resume_from and self.sub_recorded.get_publisher_count() < 1:
            # the metrics node's acknowledgements must reach us before any trial runs
            missing.append(f"a publisher on {TOPIC_TRIALS_RECORDED}")
        return "; ".join(dict.fromkeys(missing))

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
        if now - self._verify[0] >= self.params.verify_grace_s:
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
            message = f"starting: waiting for {self._waiting_for() or 'the next tick'}"
        message = message or self.source.progress()
        msg.message = message or f"{d.in_flight} in flight, {d.redispatched} re-dispatched, {d.duplicates} duplicate results"
        self.pub_status.publish(msg)


def main(argv: list[str] | None = None) -> int:
    def acked(node: BridgeNode, _spin: object) -> None:
        # An exiting publisher loses what was not acknowledged yet.
        for pub in (node.pub_estimates, node.pub_status):
            pub.wait_for_all_acked(rclpy.duration.Duration(seconds=5))
        hold_for_test(HOLD_EXIT)

    def aborted(node: BridgeNode) -> None:
        node.state = RunStatus.STATE_ABORTED

    return run_node(BridgeNode, "grasp_eval_bridge", argv, on_done=acked, on_interrupt=aborted,
                    done=lambda node: node.state == RunStatus.STATE_DONE)


if __name__ == "__main__":
    sys.exit(main())
