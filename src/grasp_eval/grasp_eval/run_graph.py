"""``grasp-eval run``: evaluate estimators through the whole node graph.

Starts, as processes: the recorder (every graph topic into ``bags/<run>/``), the metrics
node, N simulator workers, optionally the Foxglove server, and the bridge; shows progress;
waits for the explicit end of the run; prints the summary table and where the bag and the
report are. Exits non-zero when the run failed. A run whose bag directory already exists is
resumed: finished trials are kept and not redone.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import random
import signal
import sys
import time
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from pose_estimate_bridge.commands import add_results_options
from pose_estimate_bridge.errors import InputError

from .graph import Graph, Proc
from .run_bag import merge_segments, next_segment

GRIPPERS = ("parallel", "underactuated")
REPO_ROOT = Path(__file__).resolve().parents[3]


def add_graph_arguments(parser: argparse.ArgumentParser) -> None:
    """Options shared by run, demo and replay."""
    parser.add_argument("--gripper", default=",".join(GRIPPERS),
                        help="comma-separated grippers (default: parallel,underactuated)")
    parser.add_argument("--workers", type=int, default=2, help="simulator worker processes (default 2)")
    parser.add_argument("--bag", default=None,
                        help="run name: the bag goes to bags/NAME/ (default: run-<UTC time>); "
                             "an existing NAME is resumed")
    parser.add_argument("--bags-dir", type=Path, default=REPO_ROOT / "bags", help=argparse.SUPPRESS)
    parser.add_argument("--foxglove", action="store_true",
                        help="serve the graph to Foxglove over WebSocket (127.0.0.1:8765)")
    parser.add_argument("--foxglove-host", default="127.0.0.1",
                        help="address the Foxglove server binds to (default 127.0.0.1: this machine only)")
    parser.add_argument("--foxglove-port", type=int, default=8765)
    parser.add_argument("--motion", type=float, default=0.0, metavar="HZ",
                        help="publish each trial's motion (/tf, markers) at HZ of sim time for Foxglove "
                             "(default 0: off)")
    parser.add_argument("--window", type=int, default=0,
                        help="pose pairs in flight at most (default: 2 per worker)")
    parser.add_argument("--seed", type=int, default=0, help="seed stored with the run (default 0)")
    parser.add_argument("--quiet", action="store_true", help="no progress line")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--dataset", type=Path, required=True, help="BOP dataset directory")
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--results", type=Path, nargs="+",
                        help="BOP19 results CSV(s), one per estimator")
    source.add_argument("--live", action="store_true",
                        help="live mode: play the dataset's frames and evaluate the PoseStamped "
                             "that running estimators publish on --estimate-topic")
    parser.add_argument("--min-visib", type=float, default=0.5,
                        help="skip GT instances less visible than this (default 0.5, as the paper)")
    add_results_options(parser)
    parser.add_argument("--limit", type=int, default=0, help="evaluate only the first N pose pairs")
    live = parser.add_argument_group("live mode")
    live.add_argument("--estimate-topic", action="append", default=[], metavar="TOPIC=OBJ_ID",
                      help="a geometry_msgs/PoseStamped topic of an estimator and the BOP obj_id "
                           "it estimates (repeatable), e.g. /dope/pose_soup=4")
    live.add_argument("--fps", type=float, default=2.0, help="frames per second played (default 2)")
    live.add_argument("--estimator", default="live", help="estimator name in the tables (default live)")
    live.add_argument("--frames", choices=("all", "targets"), default="all",
                      help="play every image, or only the targets file's (default all)")
    live.add_argument("--max-frames", type=int, default=0, help="play at most N frames (0: all)")
    live.add_argument("--late-after", type=float, default=5.0,
                      help="reject estimates that come more than S seconds after their frame")
    live.add_argument("--grace", type=float, default=3.0,
                      help="seconds to wait for estimates after the last frame (default 3)")
    live.add_argument("--camera-frame", default="camera", help="frame_id of the camera (default camera)")
    add_graph_arguments(parser)


def parse_grippers(text: str) -> list[str]:
    grippers = [g.strip() for g in text.split(",") if g.strip()]
    bad = [g for g in grippers if g not in GRIPPERS]
    if bad or not grippers:
        raise InputError(f"unknown gripper {', '.join(bad) or '(none)'}: choose from {', '.join(GRIPPERS)}",
                         source="--gripper")
    return grippers


def run_dir_for(args: argparse.Namespace) -> tuple[str, Path]:
    name = args.bag or datetime.now(timezone.utc).strftime("run-%Y%m%d-%H%M%S")
    if "/" in name or name.startswith("."):
        raise InputError(f"run name {name!r} must be a plain directory name", source="--bag")
    return name, Path(args.bags_dir) / name


def run(args: argparse.Namespace) -> int:
    grippers = parse_grippers(args.gripper)
    if not args.dataset.is_dir():
        raise InputError("dataset directory not found", source=args.dataset)
    for r in args.results or []:
        if not r.is_file():
            raise InputError("results file not found", source=r)
    run_id, run_dir = run_dir_for(args)
    if args.live:
        return run_live(args, run_id, run_dir, grippers)
    bridge = {"dataset": str(args.dataset.resolve()),
              "results": [str(r.resolve()) for r in args.results],
              "min_visib": args.min_visib, "on_bad_row": args.on_bad_row,
              "ortho_tol": float(args.ortho_tol), "limit": args.limit}
    return run_graph(args, run_id, run_dir, grippers, bridge_params=bridge,
                     dataset=args.dataset.resolve())


def run_live(args: argparse.Namespace, run_id: str, run_dir: Path, grippers: list[str],
             extra_procs: list[Proc] | None = None, extra_info: dict[str, Any] | None = None) -> int:
    """Live mode: the live bridge plays frames and pairs estimates from running estimators."""
    from pose_estimate_bridge.bop import BopDataset
    from pose_estimate_bridge.live import parse_estimate_topics

    if not args.estimate_topic:
        raise InputError("give at least one --estimate-topic TOPIC=OBJ_ID", source="--live")
    parse_estimate_topics(args.estimate_topic, BopDataset(args.dataset))  # clear errors up front
    bridge = {"dataset": str(args.dataset.resolve()), "estimate_topics": list(args.estimate_topic),
              "fps": float(args.fps), "estimator": args.estimator, "min_visib": float(args.min_visib),
              "frames": args.frames, "max_frames": int(args.max_frames),
              "late_after_s": float(args.late_after), "grace_s": float(args.grace),
              "camera_frame": args.camera_frame, "stats_file": str(run_dir / "live_stats.json")}
    topics = [spec.rpartition("=")[0] for spec in args.estimate_topic]
    return run_graph(args, run_id, run_dir, grippers, bridge_params=bridge,
                     dataset=args.dataset.resolve(), bridge_module="pose_estimate_bridge.live",
                     record_topics=topics, extra_procs=extra_procs, extra_info=extra_info)


# -- the graph --------------------------------------------------------------------------------
def run_graph(args: argparse.Namespace, run_id: str, run_dir: Path, grippers: list[str], *,
              bridge_params: dict[str, Any], dataset: Path, bridge_module: str = "pose_estimate_bridge.node",
              extra_info: dict[str, Any] | None = None, record_topics: list[str] | None = None,
              extra_procs: list[Proc] | None = None) -> int:
    """Start the graph for one run, wait for its end, report. Shared by run, demo, replay."""
    resumed = (run_dir / "run.json").exists()
    run_dir.mkdir(parents=True, exist_ok=True)
    trials_csv, report_dir = run_dir / "trials.csv", run_dir / "report"
    info = {"run_id": run_id, "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            "command": sys.argv, "seed": args.seed, "grippers": grippers, "workers": args.workers,
            "dataset": str(dataset), "bridge": bridge_params, **(extra_info or {})}
    if resumed:
        previous = json.loads((run_dir / "run.json").read_text())
        if previous.get("bridge") != bridge_params or previous.get("grippers") != grippers:
            raise InputError("exists with other inputs; choose another --bag NAME to start a new run",
                             source=run_dir)
        info["resumed_at"] = info.pop("created")
        info = {**previous, **{k: info[k] for k in ("resumed_at", "command", "workers")}}
    (run_dir / "run.json").write_text(json.dumps(info, indent=2))
    random.seed(args.seed)

    window = args.window or 2 * max(1, args.workers)
    graph = Graph(run_dir)
    for event in merge_segments(run_dir):  # a recorder of an earlier attempt was cut off
        print(f"grasp-eval: bag: {event}", file=sys.stderr)
    segment = next_segment(run_dir)
    graph.add(Proc("grasp_eval_recorder", "grasp_eval.recorder", {},
                   extra_args=["--bag", str(segment), "--all-grasp-eval",
                               "--metadata-json", str(run_dir / "run.json"),
                               *(["--topics", *record_topics] if record_topics else [])],
                   ros_args=False))
    graph.add(Proc("grasp_eval_metrics", "metrics_node.node",
                   {"run_id": run_id, "dataset": str(dataset), "trials_csv": str(trials_csv),
                    "report_dir": str(report_dir), "min_output_subscribers": 1}, restart=True))
    workers = [f"grasp_eval_sim_worker_{i}" for i in range(max(1, args.workers))]
    for w in workers:
        graph.add(Proc(w, "mujoco_grasp_sim.node",
                       {"worker_name": w, "run_id": run_id, "dataset": str(dataset),
                        "grippers": grippers, "capacity": 1, "motion_hz": float(args.motion),
                        "min_result_subscribers": 3},
                       restart=True))
    extras = [graph.add(p).name for p in (extra_procs or [])]  # e.g. the demo's live estimator
    if args.foxglove:
        graph.add(Proc("grasp_eval_foxglove", "grasp_eval.foxglove_server", {},
                       extra_args=["--host", args.foxglove_host, "--port", str(args.foxglove_port)],
                       ros_args=False))
    graph.add(Proc("grasp_eval_bridge", bridge_module,
                   {"run_id": run_id, "grippers": grippers, "window": window,
                    "resume_from": str(trials_csv), "min_subscribers": 2 + len(workers),
                    "min_pose_subscribers": 1,
                    **bridge_params}))
    graph.write_params()

    monitor = Monitor(run_id, quiet=args.quiet)
    stop_requested: list[int] = []

    def on_signal(signum: int, _frame: Any) -> None:
        stop_requested.append(signum)

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    t0 = time.monotonic()
    code = 1
    try:
        graph.start("grasp_eval_recorder")
        graph.start("grasp_eval_metrics")
        for w in workers:
            graph.start(w)
        for name in extras:
            graph.start(name)
        if args.foxglove:
            graph.start("grasp_eval_foxglove")
            print(f"Foxglove: open ws://{args.foxglove_host}:{args.foxglove_port} "
                  "(Open connection > Foxglove WebSocket)", file=sys.stderr)
        graph.start("grasp_eval_bridge")
        code = _wait(graph, monitor, workers, stop_requested)
    finally:
        graph.stop(["grasp_eval_bridge"])
        graph.stop(workers + extras + ["grasp_eval_foxglove"])
        graph.stop(["grasp_eval_metrics"], timeout_s=60)
        graph.stop(["grasp_eval_recorder"], timeout_s=60)
        merge_segments(run_dir)
        monitor.close()
        for s, h in old.items():
            signal.signal(s, h)
    elapsed = time.monotonic() - t0
    return _finish(code, run_dir, report_dir, trials_csv, graph, elapsed, resumed)


def _wait(graph: Graph, monitor: "Monitor", workers: list[str], stop_requested: list[int]) -> int:
    bridge, metrics = graph.procs["grasp_eval_bridge"], graph.procs["grasp_eval_metrics"]
    recorder = graph.procs["grasp_eval_recorder"]
    while True:
        monitor.spin(0.2)
        if stop_requested:
            print("\ngrasp-eval: interrupted; stopping the graph (finished trials are kept, "
                  "re-run the same command to resume)", file=sys.stderr)
            return 130
        for event in graph.supervise():
            print(f"\ngrasp-eval: {event}", file=sys.stderr)
        if bridge.returncode not in (None, 0):
            print(f"\ngrasp-eval: the bridge failed (exit {bridge.returncode}):\n{bridge.tail()}",
                  file=sys.stderr)
            return 1
        if not recorder.alive:
            print(f"\ngrasp-eval: the recorder stopped (exit {recorder.returncode}):\n{recorder.tail()}",
                  file=sys.stderr)
            return 1
        if all(not graph.procs[w].alive and graph.procs[w].restarts >= graph.procs[w].max_restarts
               for w in workers):
            print(f"\ngrasp-eval: every simulator worker keeps failing:\n{graph.procs[workers[0]].tail()}",
                  file=sys.stderr)
            return 1
        if bridge.returncode == 0 and metrics.returncode == 0:
            monitor.spin(0.5)
            return 0
        if metrics.returncode not in (None, 0) and metrics.restarts >= metrics.max_restarts:
            print(f"\ngrasp-eval: the metrics node failed:\n{metrics.tail()}", file=sys.stderr)
            return 1


def _finish(code: int, run_dir: Path, report_dir: Path, trials_csv: Path, graph: Graph,
            elapsed: float, resumed: bool) -> int:
    print(file=sys.stderr)
    if code == 0 and (report_dir / "tables.md").exists():
        print((report_dir / "tables.md").read_text())
    errors = _errored_trials(graph)
    print(f"run directory: {run_dir}", file=sys.stderr)
    print(f"  bag:    {run_dir}/ (rosbag2: metadata.yaml + {run_dir.name}_*.mcap; open in Foxglove)",
          file=sys.stderr)
    print(f"  trials: {trials_csv}", file=sys.stderr)
    if report_dir.exists():
        print(f"  report: {report_dir}/ (summary.csv, tables.md, tables.tex, *.png)", file=sys.stderr)
    print(f"  logs:   {run_dir}/logs/", file=sys.stderr)
    print(f"finished in {elapsed:.1f} s{' (resumed run)' if resumed else ''}"
          + (f"; {errors} trials could not run (see logs)" if errors else ""), file=sys.stderr)
    return code if code else (1 if errors else 0)


def _errored_trials(graph: Graph) -> int:
    log = graph.procs["grasp_eval_metrics"].log_path
    if log is None or not log.exists():
        return 0
    return sum(1 for line in log.read_text(errors="replace").splitlines() if "trial failed to run" in line)


# -- progress ---------------------------------------------------------------------------------
class Monitor:
    """A small node of the run script: follows RunStatus and EvalSummary for progress."""

    def __init__(self, run_id: str, quiet: bool = False) -> None:
        import rclpy
        import rclpy.executors
        from grasp_eval_msgs.msg import EvalSummary, RunStatus
        from pose_estimate_bridge.ros_common import QOS_LATCHED, TOPIC_RUN_STATUS, TOPIC_SUMMARY

        self.run_id, self.quiet = run_id, quiet
        rclpy.init(args=[])
        self.node = rclpy.create_node("grasp_eval_run")
        self.executor = rclpy.executors.SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.status: Any = None
        self.summary: Any = None
        self.node.create_subscription(RunStatus, TOPIC_RUN_STATUS, self._on_status, QOS_LATCHED)
        self.node.create_subscription(EvalSummary, TOPIC_SUMMARY, self._on_summary, QOS_LATCHED)
        self.t0 = time.monotonic()
        self.first_done: tuple[float, int] | None = None
        self._last_print = 0.0

    def _on_status(self, msg: Any) -> None:
        if msg.run_id == self.run_id:
            self.status = msg

    def _on_summary(self, msg: Any) -> None:
        if msg.run_id == self.run_id:
            self.summary = msg

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=max(0.0, end - time.monotonic()))
        self._print()

    def _print(self) -> None:
        now = time.monotonic()
        tty = sys.stderr.isatty()
        # A terminal gets a live line; a log file gets a line every 10 s.
        if self.quiet or self.status is None or now - self._last_print < (0.5 if tty else 10.0):
            return
        self._last_print = now
        total, done = int(self.status.pose_pairs_total), int(self.status.pose_pairs_done)
        trials = int(self.summary.trials_done) if self.summary else 0
        if self.first_done is None and done:
            self.first_done = (now, done)
        rate = eta = math.nan
        if self.first_done and done > self.first_done[1]:
            rate = (done - self.first_done[1]) / (now - self.first_done[0])
            eta = (total - done) / rate if rate > 0 else math.nan
        if self.status.message.startswith("live:"):  # live mode: the total grows as frames play
            line = f"{self.status.message}  trials {trials}  elapsed {now - self.t0:5.0f} s "
        else:
            line = (f"pose pairs {done}/{total}  trials {trials}  "
                    f"{rate:5.2f} pairs/s  ETA {_fmt_eta(eta)}  elapsed {now - self.t0:5.0f} s ")
        sys.stderr.write(f"\r{line}" if tty else f"{line}\n")
        sys.stderr.flush()

    def close(self) -> None:
        import rclpy

        self.node.destroy_node()
        rclpy.try_shutdown()


def _fmt_eta(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "  --:--"
    m, s = divmod(int(seconds), 60)
    return f"{m:3d}:{s:02d}"
