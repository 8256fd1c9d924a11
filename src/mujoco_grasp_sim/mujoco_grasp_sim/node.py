"""A simulator worker: runs the grasp trials of the pose pairs the bridge assigns to it.

It announces itself on /grasp_eval/workers (name, incarnation, capacity, what it holds);
takes the PoseEstimates on /grasp_eval/estimates whose ``assigned_worker`` is its name;
runs one trial per requested gripper with the pure core (trial.TrialRunner) in a thread of
its own, so heartbeats keep flowing during a trial; and publishes a GraspTrialResult per
trial. Optionally it publishes the trial's motion (/tf in the ``sim_world`` frame, meshes as
a MarkerArray) for Foxglove.

Run: python -m mujoco_grasp_sim.node --ros-args -p worker_name:=w0 -p dataset:=DIR
"""
from __future__ import annotations

import os
import queue
import socket
import sys
import threading
import time
import traceback
import uuid

from rclpy.node import Node

from grasp_eval_msgs.msg import GraspTrialResult, PoseEstimate, WorkerStatus
from grasp_eval_core.bop import BopDataset
from grasp_eval_core.errors import InputError
from grasp_eval_core.ids import PosePairId
from grasp_eval_ros.messages import T_to_pose, pose_to_T
from grasp_eval_ros.params import declare
from grasp_eval_ros.readiness import Readiness
from grasp_eval_ros.runtime import run_node, wait_until
from grasp_eval_ros.topics import QOS_RELIABLE, TOPIC_ESTIMATES, TOPIC_TRIAL_RESULTS, TOPIC_WORKERS

from .params import SimWorkerParams
from .grasp_source import GraspSource
from .trial import TrialOutcome, TrialRunner


class SimWorkerNode(Node):
    """One simulator worker process (one trial at a time; `capacity` queued)."""

    def __init__(self) -> None:
        super().__init__("grasp_eval_sim_worker")
        self.params = declare(self, SimWorkerParams)
        self.worker = self.params.worker_name or f"{socket.gethostname()}-{os.getpid()}"
        self.run_id = self.params.run_id
        self.dataset_dir = self.params.dataset
        self.grippers = list(self.params.grippers)
        self.capacity = self.params.capacity
        self.motion_hz = self.params.motion_hz  # 0 = no motion for Foxglove
        self.incarnation = uuid.uuid4().hex[:12]
        self.dataset = BopDataset(self.dataset_dir, models_only=True) if self.dataset_dir else None
        self.runners: dict[str, tuple[TrialRunner, GraspSource]] = {}
        self.jobs: queue.Queue[PoseEstimate] = queue.Queue()
        self.holding: dict[str, int] = {}  # pose-pair id -> attempt, queued or running
        self.lock = threading.Lock()
        self.trials_run = 0
        self.warned_datasets: set[str] = set()

        self.pub_results = self.create_publisher(GraspTrialResult, TOPIC_TRIAL_RESULTS, QOS_RELIABLE)
        self.pub_status = self.create_publisher(WorkerStatus, TOPIC_WORKERS, QOS_RELIABLE)
        self.create_subscription(PoseEstimate, TOPIC_ESTIMATES, self._on_estimate, QOS_RELIABLE)
        # The worker's announcement names it as the bridge knows it (its worker name).
        self.readiness = Readiness(self, self.run_id, [TOPIC_ESTIMATES], name=self.worker)
        self.create_timer(0.5, self._heartbeat)
        self.motion = None
        if self.motion_hz > 0:
            from .motion_publisher import MotionPublisher

            self.motion = MotionPublisher(self, self.worker)
        self.thread = threading.Thread(target=self._work, name="trials", daemon=True)
        self.thread.start()
        self.get_logger().info(f"worker {self.worker} ({self.incarnation}) ready: {self.grippers}")

    def _on_estimate(self, msg: PoseEstimate) -> None:
        if msg.assigned_worker != self.worker or (self.run_id and msg.run_id != self.run_id):
            return
        with self.lock:
            if self.holding.get(msg.pose_pair_id) == msg.attempt:
                return  # the same dispatch seen twice
            self.holding[msg.pose_pair_id] = msg.attempt
        self.jobs.put(msg)

    def _results_reach(self) -> bool:
        """Its results reach every node it waits for (and every announced subscriber)."""
        return self.readiness.reached([self.pub_results], self.params.wait_for_nodes)

    def _heartbeat(self) -> None:
        if not self.readiness.is_announced:
            # Announced (and heartbeating, so the bridge assigns it work) only once its
            # results reach the bridge, the metrics node and the recorder.
            if not self._results_reach():
                return
            self.readiness.announce()
        msg = WorkerStatus()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.worker, msg.incarnation, msg.host = self.worker, self.incarnation, socket.gethostname()
        msg.grippers, msg.capacity = self.grippers, self.capacity
        with self.lock:
            msg.in_flight = sorted(self.holding)
        self.pub_status.publish(msg)

    def _runner(self, gripper: str) -> tuple[TrialRunner, GraspSource]:
        if gripper not in self.runners:
            runner = TrialRunner(self.dataset, gripper)
            self.runners[gripper] = (runner, GraspSource(runner, notify=self.get_logger().info))
        return self.runners[gripper]

    def _work(self) -> None:
        while True:
            msg = self.jobs.get()
            for gripper in msg.grippers:
                result = self._run_trial(msg, gripper)
                self._wait_for_subscribers()
                self.pub_results.publish(result)
            with self.lock:
                if self.holding.get(msg.pose_pair_id) == msg.attempt:
                    del self.holding[msg.pose_pair_id]

    def _wait_for_subscribers(self, timeout_s: float = 30.0) -> None:
        # This thread only reads; the executor's thread spins and updates what it reads
        # (a restarted metrics node or recorder rejoins): so wait, not spin.
        if not wait_until(self._results_reach, timeout_s, time.sleep):
            self.get_logger().warning("publishing results before every subscriber matched")

    def _run_trial(self, msg: PoseEstimate, gripper: str) -> GraspTrialResult:
        out = GraspTrialResult()
        out.header.frame_id = "sim_world"
        out.run_id, out.pose_pair_id, out.seq = msg.run_id, msg.pose_pair_id, msg.seq
        out.worker, out.estimator, out.dataset = self.worker, msg.estimator, msg.dataset
        out.scene_id, out.im_id, out.obj_id, out.gt_id = msg.scene_id, msg.im_id, msg.obj_id, msg.gt_id
        out.gripper = gripper
        out.pose_pair = msg
        try:
            # Parsed, not concatenated: a malformed id is this trial's error, named.
            out.trial_id = str(PosePairId.parse(msg.pose_pair_id).trial(gripper))
            if gripper not in self.grippers:
                raise InputError(f"worker {self.worker} does not run gripper {gripper!r}")
            if self.dataset is not None and msg.dataset and msg.dataset != self.dataset.name \
                    and msg.dataset not in self.warned_datasets:
                # A worker on another machine pointed at the wrong copy would simulate the
                # wrong object models. Names can differ for one dataset (a renamed copy), so
                # it is a warning, once per name.
                self.warned_datasets.add(msg.dataset)
                self.get_logger().warning(
                    f"pose pairs of dataset {msg.dataset!r}, but this worker has {self.dataset.name!r} "
                    f"({self.dataset_dir}): check that it is the same dataset")
            runner, grasps = self._runner(gripper)
            outcome: TrialOutcome = runner.run(
                grasps.get(int(msg.obj_id)), pose_to_T(msg.ground_truth), pose_to_T(msg.estimate),
                record_motion_hz=self.motion_hz)
        except Exception as exc:  # one bad trial must not stop the worker; it is reported
            out.status, out.error = GraspTrialResult.STATUS_ERROR, f"{type(exc).__name__}: {exc}"
            self.get_logger().error(f"{out.trial_id or out.pose_pair_id}: {out.error}\n{traceback.format_exc()}")
            out.header.stamp = self.get_clock().now().to_msg()
            return out
        out.status = GraspTrialResult.STATUS_OK
        out.success = bool(outcome.success)
        out.fail_stage = outcome.fail_stage or ""
        out.final_deviation = float(outcome.final_dev_m)
        out.distance_reference = float(outcome.distance_ref_m)
        out.distance_final = float(outcome.distance_final_m)
        out.planned_hand_pose = T_to_pose(outcome.T_plan)
        out.final_object_pose = T_to_pose(outcome.final_object_pose)
        out.sim_time, out.wall_time = float(outcome.sim_time_s), float(outcome.wall_time_s)
        out.header.stamp = self.get_clock().now().to_msg()
        self.trials_run += 1
        if self.motion is not None:
            self.motion.publish_trial(out, outcome, self._runner(gripper)[0], int(msg.obj_id))
        return out


def main(argv: list[str] | None = None) -> int:
    # Runs until stopped (SIGINT from the run script); the trial thread is a daemon.
    return run_node(SimWorkerNode, "grasp_eval_sim_worker", argv)


if __name__ == "__main__":
    sys.exit(main())
