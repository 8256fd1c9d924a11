"""A simulator worker's parameters, one frozen dataclass (no rclpy): the run script and
`grasp-eval worker` fill it, the node declares its ROS parameters from it
(grasp_eval_ros.params.declare)."""
from __future__ import annotations

from dataclasses import dataclass

from grasp_eval_core.study import GRIPPERS


@dataclass(frozen=True)
class SimWorkerParams:
    worker_name: str = ""                # "" = <host>-<pid>
    run_id: str = ""                     # "" = serve any run
    dataset: str = ""                    # BOP dataset directory (the models are enough)
    grippers: tuple[str, ...] = GRIPPERS
    capacity: int = 1                    # pose pairs held at once (queued or running)
    motion_hz: float = 0.0               # publish each trial's motion for Foxglove (0: off)
    # Readiness by announcement: results go to the bridge, the metrics node and the recorder;
    # the worker announces itself (and heartbeats) only once its results reach them, and a
    # result published before they all matched would be lost to one of them.
    wait_for_nodes: tuple[str, ...] = ()
