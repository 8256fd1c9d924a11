"""The bridge's parameters, one frozen dataclass per part (no rclpy): the bridge itself and
each source of pose pairs. The command line fills them (grasp-eval run, demo, replay) and
the node declares its ROS parameters from them (grasp_eval_ros.params.declare)."""
from __future__ import annotations

from dataclasses import dataclass

from grasp_eval_core.results import ORTHO_TOL
from grasp_eval_core.study import GRIPPERS


@dataclass(frozen=True)
class BridgeParams:
    """What every bridge does with the pose pairs of its source."""
    source: str = "dataset"              # where the pose pairs come from: dataset, live or replay
    run_id: str = "run"
    dataset: str = ""                    # BOP dataset directory ("" only in replay mode)
    grippers: tuple[str, ...] = GRIPPERS
    min_visib: float = 0.5               # GT instances less visible are not evaluated (the paper)
    window: int = 8                      # pose pairs in flight at most
    worker_timeout: float = 10.0         # a worker silent this long is gone (s)
    resume_from: str = ""                # the run's trials CSV: its trials are not run again
    # Readiness by announcement (/grasp_eval/ready): the nodes that must have announced
    # themselves, and be reached by this bridge's outputs, before the first pose pair goes out
    # (the run script names the recorder, the metrics node and itself).
    wait_for_nodes: tuple[str, ...] = ()
    min_workers: int = 1                 # announced simulator workers to wait for
    # A trial answered but not acknowledged as recorded this long (the metrics node was
    # down) is run again (s).
    verify_grace_s: float = 10.0
    visualize: bool = True               # camera and meshes on /tf and markers, for Foxglove


@dataclass(frozen=True)
class DatasetSourceParams:
    """Dataset mode: BOP results files matched with the dataset's ground truth."""
    results: tuple[str, ...] = ()
    estimators: tuple[str, ...] = ()     # keep only these estimators ((): all)
    on_bad_row: str = "error"            # "error" or "skip"
    ortho_tol: float = ORTHO_TOL
    limit: int = 0                       # the first N pose pairs only (0: all)


@dataclass(frozen=True)
class LiveSourceParams:
    """Live mode: the dataset played as a camera, estimates paired as they come."""
    estimate_topics: tuple[str, ...] = ()  # "TOPIC=OBJ_ID": PoseStamped topics, one object each
    estimator: str = "live"              # name of the estimator in the results
    fps: float = 2.0                     # frames per second played
    frames: str = "all"                  # "all" images of every scene, or "targets" (BOP19)
    max_frames: int = 0                  # the first N frames only (0: all)
    camera_frame: str = "camera"         # frame_id of the camera messages
    check_frame_id: bool = True          # reject estimates in another frame
    late_after_s: float = 5.0            # reject estimates later than this after their frame
    grace_s: float = 3.0                 # after the last frame, wait this long, then close input
    max_pending: int = 1000              # pose pairs waiting for results at most; more rejected
    start_delay_s: float = 1.0           # once everything is matched, wait this long
    wait_for_estimators: bool = True     # play only once every estimate topic has a publisher
    min_camera_subscribers: int = 0      # ... and camera_info this many subscribers
    # "reliable" (KEEP_ALL: a burst is held back, never dropped) or "best_effort" (KEEP_LAST
    # 100: drops what it cannot keep up with)
    estimate_qos: str = "reliable"
    image_width: int = 640               # CameraInfo size when the dataset has no image
    image_height: int = 480
    stats_file: str = ""                 # JSON of the counters, at input close and at exit


@dataclass(frozen=True)
class ReplaySourceParams:
    """Replay mode: the PoseEstimates recorded in a bag, played again."""
    replay_from: tuple[str, ...] = ()    # the bag segments (.mcap) to read
    rate: float = 0.0                    # X times the recorded pace (0: as fast as possible)


SOURCE_PARAMS: dict[str, type] = {"dataset": DatasetSourceParams, "live": LiveSourceParams,
                                  "replay": ReplaySourceParams}


def source_name(params: object) -> str:
    """The bridge's `source` parameter for a source's parameters."""
    for name, cls in SOURCE_PARAMS.items():
        if type(params) is cls:
            return name
    raise TypeError(f"not a pair source's parameters: {params!r}")
