"""The metrics node's parameters, one frozen dataclass (no rclpy): the run script fills it,
the node declares its ROS parameters from it (grasp_eval_ros.params.declare)."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class MetricsParams:
    run_id: str = "run"
    dataset: str = ""                    # BOP dataset directory (meshes, symmetries)
    trials_csv: str = "trials.csv"       # the run's trials table (appended; a resumed run keeps it)
    report_dir: str = ""                 # where the report goes when the run is done ("": none)
    exit_when_done: bool = True
    # {"OBJ GRIPPER": "hand-made" | "synthesised"} (JSON, as run.json has it): the report
    # says which kind of reference grasp each cell used.
    reference_grasps: str = "{}"
    margins_file: str = ""               # the reference grasps' margins, for the tolerance table
    plots: bool = True                   # the report's PNGs (False: tables only, ~2 s sooner)
    # Readiness by announcement: the nodes its outputs must reach (the recorder, the run
    # script's monitor) before it announces itself ready, and before it exits.
    wait_for_nodes: tuple[str, ...] = ()
