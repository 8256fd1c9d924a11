"""``grasp-eval run``: evaluate estimators through the whole node graph.

Starts, as processes: the recorder (every graph topic into ``bags/<run>/``), the metrics
node, N simulator workers, optionally the Foxglove server, and the bridge; shows progress;
waits for the explicit end of the run; prints the summary table and where the bag and the
report are. Exits non-zero when the run failed. A run whose bag directory already exists is
resumed: finished trials are kept and not redone.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import signal
import sys
import time
from datetime import datetime, timezone
from pathlib import Path
from collections.abc import Iterable
from typing import Any

from grasp_eval_core.errors import InputError, notice
from grasp_eval_core.params import as_ros_params
from grasp_eval_core.ready import BRIDGE_NODE, METRICS_NODE, MONITOR_NODE, RECORDER_NODE
from grasp_eval_core.results import add_results_options
from grasp_eval_core.study import GRIPPERS
from metrics_node.params import MetricsParams
from mujoco_grasp_sim.params import SimWorkerParams
from pose_estimate_bridge.params import (BridgeParams, DatasetSourceParams, LiveSourceParams,
                                         source_name)

from .graph import Graph, Proc
from .node_launcher import running as _running
from .run_bag import merge_segments, next_segment

METRICS_GRACE_S = 15.0  # a metrics node still running this long after the bridge's end gets replaced
# A bridge cut off from the graph this long after its (re)start is restarted (bridge_cut_off).
BRIDGE_START_LIMIT_S = 90.0
REPO_ROOT = Path(__file__).resolve().parents[3]


def add_graph_arguments(parser: argparse.ArgumentParser) -> None:
    """Options shared by run, demo and replay."""
    parser.add_argument("--gripper", default=",".join(GRIPPERS),
                        help="comma-separated grippers (default: parallel,underactuated)")
    parser.add_argument("--workers", type=int, default=2,
                        help="simulator worker processes on this machine (default 2; 0 with --remote-workers)")
    parser.add_argument("--remote-workers", type=int, default=0, metavar="N",
                        help="also wait for N workers started on other machines with 'grasp-eval worker' "
                             "(see docs/multi_machine.md)")
    parser.add_argument("--bag", default=None,
                        help="run name: the bag goes to bags/NAME/ (default: run-<UTC time>); "
                             "an existing NAME is resumed")
    parser.add_argument("--resume", action="store_true",
                        help="resume a run: the one named by --bag, else the newest run in bags/ "
                             "started with the same inputs")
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
    parser.add_argument("--quiet", action="store_true", help="no progress line")
    parser.add_argument("--no-margins", action="store_true",
                        help="do not measure the reference grasps' margins for the tolerance table "
                             "(a minute or more per dataset the first time; cached after)")
    parser.add_argument("--bridge-start-limit", type=float, default=BRIDGE_START_LIMIT_S,
                        help=argparse.SUPPRESS)  # tests: seconds before bridge_cut_off judges
    parser.add_argument("--no-plots", action="store_true",
                        help="write the report's tables, not its PNGs (grasp-eval report draws them later)")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--dataset", type=Path, required=True, help="BOP dataset directory")
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--results", type=Path, nargs="+",
                        help="BOP19 results CSV(s), one per estimator")
    source.add_argument("--live", action="store_true",
                        help="live mode: play the dataset's frames and evaluate the PoseStamped "
                             "that running estimators publish on --estimate-topic")
    parser.add_argument("--min-visib", type=float, default=BridgeParams.min_visib,
                        help="skip GT instances less visible than this "
                             f"(default {BridgeParams.min_visib:g}, as the paper)")
    add_results_options(parser)
    parser.add_argument("--limit", type=int, default=DatasetSourceParams.limit,
                        help="evaluate only the first N pose pairs")
    live = parser.add_argument_group("live mode")
    live.add_argument("--estimate-topic", action="append", default=[], metavar="TOPIC=OBJ_ID",
                      help="a geometry_msgs/PoseStamped topic of an estimator and the BOP obj_id "
                           "it estimates (repeatable), e.g. /dope/pose_soup=4")
    lp = LiveSourceParams
    live.add_argument("--fps", type=float, default=lp.fps,
                      help=f"frames per second played (default {lp.fps:g})")
    live.add_argument("--estimator", default=lp.estimator,
                      help=f"estimator name in the tables (default {lp.estimator})")
    live.add_argument("--frames", choices=("all", "targets"), default=lp.frames,
                      help=f"play every image, or only the targets file's (default {lp.frames})")
    live.add_argument("--max-frames", type=int, default=lp.max_frames,
                      help="play at most N frames (0: all)")
    live.add_argument("--late-after", type=float, default=lp.late_after_s,
                      help="reject estimates that come more than S seconds after their frame "
                           f"(default {lp.late_after_s:g})")
    live.add_argument("--grace", type=float, default=lp.grace_s,
                      help=f"seconds to wait for estimates after the last frame (default {lp.grace_s:g})")
    live.add_argument("--camera-frame", default=lp.camera_frame,
                      help=f"frame_id of the camera (default {lp.camera_frame})")
    add_graph_arguments(parser)


def parse_grippers(text: str) -> list[str]:
    grippers = [g.strip() for g in text.split(",") if g.strip()]
    bad = [g for g in grippers if g not in GRIPPERS]
    if bad or not grippers:
        raise InputError(f"unknown gripper {', '.join(bad) or '(none)'}: choose from {', '.join(GRIPPERS)}",
                         source="--gripper")
    return grippers


def run_dir_for(args: argparse.Namespace, bridge_params: dict[str, Any] | None = None,
                grippers: list[str] | None = None) -> tuple[str, Path]:
    """The run's name and directory: --bag, else with --resume the newest run with these
    inputs, else a new name from the time."""
    bags_dir = Path(args.bags_dir)
    if args.bag:
        name = args.bag
        if "/" in name or name.startswith("."):
            raise InputError(f"run name {name!r} must be a plain directory name", source="--bag")
        if getattr(args, "resume", False) and not (bags_dir / name / "run.json").exists():
            raise InputError(f"no run {name!r} to resume in {bags_dir}", source="--resume")
        return name, bags_dir / name
    if getattr(args, "resume", False):
        match = _newest_matching_run(bags_dir, bridge_params or {}, grippers or [])
        if match is None:
            raise InputError(f"no earlier run with these inputs in {bags_dir}; "
                             "run without --resume to start one", source="--resume")
        return match.name, match
    name = datetime.now(timezone.utc).strftime("run-%Y%m%d-%H%M%S")
    return name, bags_dir / name


def bridge_inputs(source: Any, dataset: Path, min_visib: float = BridgeParams.min_visib) -> dict[str, Any]:
    """What the bridge reads, as run.json keeps it ("bridge"): a resumed run must match."""
    fields = {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(source).items()}
    return {"source": source_name(source), "dataset": str(dataset), "min_visib": float(min_visib),
            **fields}


def _comparable(bridge: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in bridge.items() if k != "stats_file"}  # the live stats path names the run


def _newest_matching_run(bags_dir: Path, bridge_params: dict[str, Any], grippers: list[str]) -> Path | None:
    found = []
    for info_file in bags_dir.glob("*/run.json"):
        try:
            info = json.loads(info_file.read_text())
        except (OSError, ValueError):
            continue
        if _comparable(info.get("bridge") or {}) == _comparable(bridge_params) \
                and info.get("grippers") == grippers:
            found.append((info_file.stat().st_mtime, info_file.parent))
    return max(found)[1] if found else None


def run(args: argparse.Namespace) -> int:
    grippers = parse_grippers(args.gripper)
    if not args.dataset.is_dir():
        raise InputError("dataset directory not found", source=args.dataset)
    from grasp_eval_core.ids import name_problem
    from grasp_eval_core.results import estimator_name_from_path

    for r in args.results or []:
        if not r.is_file():
            raise InputError("results file not found", source=r)
        problem = name_problem("estimator", estimator_name_from_path(r))
        if problem:  # names travel in ids and in the trials table: refused before any node
            raise InputError(f"{problem} (the name comes from the file name; rename the file)",
                             source=r)
    problem = name_problem("dataset", args.dataset.resolve().name)
    if problem:
        raise InputError(f"{problem} (the name is the folder's)", source=args.dataset)
    if getattr(args, "estimator", None):
        problem = name_problem("estimator", args.estimator)
        if problem:
            raise InputError(problem, source="--estimator")
    if args.live:
        return run_live(args, grippers)[0]
    from mujoco_grasp_sim.readiness import check_can_simulate
    from grasp_eval_core.results import results_obj_ids

    # Before anything starts: every object the inputs name must be one the simulator can run.
    obj_ids = set().union(*(results_obj_ids(r) for r in args.results))
    # decomposes the uncached objects and plans missing grasps, once, before any worker starts
    check_can_simulate(args.dataset.resolve().name, obj_ids, grippers,
                       dataset_dir=args.dataset.resolve(), jobs=max(1, args.workers))
    source = DatasetSourceParams(results=tuple(str(r.resolve()) for r in args.results),
                                 on_bad_row=args.on_bad_row, ortho_tol=float(args.ortho_tol),
                                 limit=args.limit)
    run_id, run_dir = run_dir_for(args, bridge_inputs(source, args.dataset.resolve(), args.min_visib),
                                  grippers)
    return run_graph(args, run_id, run_dir, grippers, source=source, min_visib=args.min_visib,
                     dataset=args.dataset.resolve(), obj_ids=obj_ids)


def run_live(args: argparse.Namespace, grippers: list[str], extra_procs: list[Proc] | None = None,
             extra_info: dict[str, Any] | None = None) -> tuple[int, Path]:
    """Live mode: the live bridge plays frames and pairs estimates from running estimators.
    Returns the exit code and the run directory."""
    from grasp_eval_core.bop import BopDataset
    from pose_estimate_bridge.live import parse_estimate_topics

    if not args.estimate_topic:
        raise InputError("give at least one --estimate-topic TOPIC=OBJ_ID", source="--live")
    from mujoco_grasp_sim.readiness import check_can_simulate

    wanted = parse_estimate_topics(args.estimate_topic, BopDataset(args.dataset))  # errors up front
    check_can_simulate(args.dataset.resolve().name, [obj for _, obj in wanted], grippers,
                       dataset_dir=args.dataset.resolve(), jobs=max(1, args.workers))
    source = LiveSourceParams(estimate_topics=tuple(args.estimate_topic), fps=float(args.fps),
                              estimator=args.estimator, frames=args.frames,
                              max_frames=int(args.max_frames), late_after_s=float(args.late_after),
                              grace_s=float(args.grace), camera_frame=args.camera_frame)
    run_id, run_dir = run_dir_for(args, bridge_inputs(source, args.dataset.resolve(), args.min_visib),
                                  grippers)
    source = dataclasses.replace(source, stats_file=str(run_dir / "live_stats.json"))
    topics = [spec.rpartition("=")[0] for spec in args.estimate_topic]
    return run_graph(args, run_id, run_dir, grippers, source=source, min_visib=args.min_visib,
                     dataset=args.dataset.resolve(), obj_ids=[obj for _, obj in wanted],
                     record_topics=topics, extra_procs=extra_procs, extra_info=extra_info), run_dir


# -- the graph --------------------------------------------------------------------------------
def run_graph(args: argparse.Namespace, run_id: str, run_dir: Path, grippers: list[str], *,
              source: Any, dataset: Path, min_visib: float = BridgeParams.min_visib,
              extra_info: dict[str, Any] | None = None, record_topics: list[str] | None = None,
              extra_procs: list[Proc] | None = None, obj_ids: Iterable[int] | None = None) -> int:
    """Start the graph for one run, wait for its end, report. Shared by run, demo, replay.
    ``obj_ids``: the objects the run can have trials of (default: every object of the
    dataset), whose reference grasps' margins are measured for the report's tolerance table."""
    bridge_params = bridge_inputs(source, dataset, min_visib)
    resumed = (run_dir / "run.json").exists()
    run_dir.mkdir(parents=True, exist_ok=True)
    lock = _lock_run(run_dir)  # held until this process ends (also by SIGKILL)
    _stop_leftover_nodes(run_dir)
    remote = max(0, int(getattr(args, "remote_workers", 0)))
    if args.workers < 0 or (args.workers == 0 and remote == 0):
        raise InputError("needs at least one simulator worker (--workers N, or --remote-workers N)",
                         source="--workers")
    trials_csv, report_dir = run_dir / "trials.csv", run_dir / "report"
    grasps = _reference_grasp_kinds(dataset, grippers)
    info = {"run_id": run_id, "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            "command": sys.argv, "seed": getattr(args, "seed", None), "grippers": grippers, "workers": args.workers,
            "dataset": str(dataset), "bridge": bridge_params, "reference_grasps": grasps,
            **(extra_info or {})}
    if resumed:
        previous = json.loads((run_dir / "run.json").read_text())
        if previous.get("bridge") != bridge_params or previous.get("grippers") != grippers:
            raise InputError("exists with other inputs; choose another --bag NAME to start a new run",
                             source=run_dir)
        info["resumed_at"] = info.pop("created")
        info = {**previous, **{k: info[k] for k in ("resumed_at", "command", "workers")}}
    (run_dir / "run.json").write_text(json.dumps(info, indent=2))
    margins_file = _write_margins(run_dir, dataset, obj_ids, grippers, measure=not args.no_margins)

    window = args.window or 2 * (args.workers + remote)
    graph = Graph(run_dir)
    for event in merge_segments(run_dir):  # a recorder of an earlier attempt was cut off
        notice(f"bag: {event}")

    def recorder_args() -> list[str]:  # a restarted recorder writes a segment of its own
        return ["--bag", str(next_segment(run_dir)), "--all-grasp-eval",
                "--metadata-json", str(run_dir / "run.json"),
                *(["--topics", *record_topics] if record_topics else [])]

    graph.add(Proc(RECORDER_NODE, "grasp_eval.recorder", {}, args_fn=recorder_args,
                   ros_args=False, restart="signal"))
    # Readiness by announcement (/grasp_eval/ready): each node names those it must not
    # start without; the recorder and this script's monitor announce themselves at once.
    graph.add(Proc(METRICS_NODE, "metrics_node.node", as_ros_params(MetricsParams(
        run_id=run_id, dataset=str(dataset), trials_csv=str(trials_csv), report_dir=str(report_dir),
        reference_grasps=json.dumps(grasps), margins_file=str(margins_file),
        plots=not args.no_plots,
        wait_for_nodes=(RECORDER_NODE, MONITOR_NODE))), restart=True))
    workers = [f"grasp_eval_sim_worker_{i}" for i in range(args.workers)]
    for w in workers:
        graph.add(Proc(w, "mujoco_grasp_sim.node", as_ros_params(SimWorkerParams(
            worker_name=w, run_id=run_id, dataset=str(dataset), grippers=tuple(grippers),
            capacity=1, motion_hz=float(args.motion),
            wait_for_nodes=(RECORDER_NODE, METRICS_NODE, BRIDGE_NODE))), restart=True))
    extras = [graph.add(p).name for p in (extra_procs or [])]  # e.g. the demo's live estimator
    if args.foxglove:
        graph.add(Proc("grasp_eval_foxglove", "grasp_eval.foxglove_server", {},
                       extra_args=["--host", args.foxglove_host, "--port", str(args.foxglove_port)],
                       ros_args=False))
    bridge = BridgeParams(source=source_name(source), run_id=run_id, dataset=str(dataset),
                          grippers=tuple(grippers), min_visib=float(min_visib), window=window,
                          resume_from=str(trials_csv),
                          wait_for_nodes=(RECORDER_NODE, METRICS_NODE, MONITOR_NODE),
                          min_workers=len(workers) + remote)
    graph.add(Proc(BRIDGE_NODE, "pose_estimate_bridge.node",
                   {**as_ros_params(bridge), **as_ros_params(source)}, restart="signal"))
    graph.write_params()

    monitor = Monitor(run_id, quiet=args.quiet, live=bridge.source == "live")
    stop_requested: list[int] = []

    def on_signal(signum: int, _frame: Any) -> None:
        stop_requested.append(signum)

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    t0 = time.monotonic()
    code = 1
    try:
        graph.start(RECORDER_NODE)
        graph.start(METRICS_NODE)
        for w in workers:
            graph.start(w)
        for name in extras:
            graph.start(name)
        if args.foxglove:
            graph.start("grasp_eval_foxglove")
            print(f"Foxglove: open ws://{args.foxglove_host}:{args.foxglove_port} "
                  "(Open connection > Foxglove WebSocket)", file=sys.stderr)
        graph.start(BRIDGE_NODE)
        code = _wait(graph, monitor, workers, stop_requested, trials_csv, report_dir, grasps, dataset,
                     plots=not args.no_plots,
                     start_limit_s=getattr(args, "bridge_start_limit", BRIDGE_START_LIMIT_S))
    finally:
        # The producers first, the metrics node next (it writes what it holds), the recorder
        # last (it records what the others say while they stop). At a normal end the bridge
        # and the metrics node are gone already: the workers and the recorder stop together.
        producers = [BRIDGE_NODE, *workers, *extras, "grasp_eval_foxglove"]
        if graph.procs[METRICS_NODE].alive:
            graph.stop(producers)
            graph.stop([METRICS_NODE], timeout_s=60)
            graph.stop([RECORDER_NODE], timeout_s=60)
        else:
            graph.stop([*producers, RECORDER_NODE], timeout_s=60)
        graph.close()
        for event in merge_segments(run_dir):
            if event.startswith("repaired"):
                print(f"\ngrasp-eval: bag: {event}", file=sys.stderr)
        monitor.close()
        for s, h in old.items():
            signal.signal(s, h)
        lock.close()
    elapsed = time.monotonic() - t0
    return _finish(code, run_dir, report_dir, trials_csv, monitor.trials_errored, elapsed, resumed)


def _reference_grasp_kinds(dataset: Path, grippers: list[str]) -> dict[str, str]:
    """{"OBJ GRIPPER": "hand-made" | "synthesised"} for every object of the dataset (run.json,
    and the report's table of them)."""
    from grasp_eval_core.bop import BopDataset
    from mujoco_grasp_sim.readiness import grasp_kinds

    ds = BopDataset(dataset, models_only=True)
    return {f"{o} {g}": k for (o, g), k in grasp_kinds(ds.name, ds.models_info, grippers).items()}


def _write_margins(run_dir: Path, dataset: Path, obj_ids: Iterable[int] | None,
                   grippers: list[str], measure: bool = True) -> Path:
    """The margins of the run's reference grasps (for the tolerance table) in
    run_dir/margins.json, measured before the graph starts (every CPU; cached, so once per
    grasp and simulator version). Without ``measure`` the file has none (the table's
    margins are then empty: not measured)."""
    from grasp_eval_core.bop import BopDataset
    from metrics_node.tolerance import MARGINS_FILE, write_margins
    from mujoco_grasp_sim.margins import run_margins

    if not measure:
        return write_margins(run_dir / MARGINS_FILE, {})

    objects = sorted(set(obj_ids) if obj_ids is not None else BopDataset(dataset, models_only=True).models_info)
    t0 = time.monotonic()
    margins = run_margins(dataset, objects, grippers, jobs=os.cpu_count() or 1,
                          on_measure=lambda n: notice(f"measuring the margins of {n} reference "
                                                      "grasps (cached for later runs)"))
    if time.monotonic() - t0 > 1.0:
        notice(f"margins measured in {time.monotonic() - t0:.0f} s")
    return write_margins(run_dir / MARGINS_FILE, margins)


def _wait(graph: Graph, monitor: "Monitor", workers: list[str], stop_requested: list[int],
          trials_csv: Path, report_dir: Path, reference_grasps: dict[str, str], dataset: Path,
          plots: bool = True, start_limit_s: float = BRIDGE_START_LIMIT_S) -> int:
    bridge, metrics = graph.procs[BRIDGE_NODE], graph.procs[METRICS_NODE]
    recorder = graph.procs[RECORDER_NODE]
    bridge_done_at: float | None = None
    while True:
        monitor.spin(0.2)
        if stop_requested:
            print("\ngrasp-eval: interrupted; stopping the graph (finished trials are kept, "
                  "re-run the same command to resume)", file=sys.stderr)
            return 130
        if bridge.returncode == 0 and bridge_done_at is None:
            bridge_done_at = time.monotonic()  # before a restart below: that one comes after
        for event in graph.supervise():
            print(f"\ngrasp-eval: {event}", file=sys.stderr)
        now = time.monotonic()
        settled = [MONITOR_NODE] + [n for n in (RECORDER_NODE, METRICS_NODE) if graph.procs[n].alive
                                    and now - (graph.procs[n].started_at or now) > start_limit_s]
        cut_off = bridge.alive and bridge_cut_off(bridge.started_at, now, monitor.status_at,
                                                  monitor.status, settled, start_limit_s)
        if cut_off:
            print(f"\ngrasp-eval: the bridge looks cut off from the graph ({cut_off}); "
                  "killing it to restart it", file=sys.stderr)
            bridge.popen.kill()
            bridge.popen.wait()
            continue  # supervise restarts it (a signal's exit), counted as one of its restarts
        if bridge.returncode not in (None, 0) and not _will_restart(bridge):
            print(f"\ngrasp-eval: the bridge failed (exit {bridge.returncode}):\n{bridge.tail()}",
                  file=sys.stderr)
            return 1
        if not recorder.alive and not _will_restart(recorder):
            print(f"\ngrasp-eval: the recorder stopped (exit {recorder.returncode}):\n{recorder.tail()}",
                  file=sys.stderr)
            return 1
        if workers and all(not graph.procs[w].alive and graph.procs[w].restarts >= graph.procs[w].max_restarts
                           for w in workers):
            print(f"\ngrasp-eval: every simulator worker keeps failing:\n{graph.procs[workers[0]].tail()}",
                  file=sys.stderr)
            return 1
        # The metrics node exits 0 only after the bridge declared the run done (every trial in
        # the table) and the report is written; a bridge killed after that point and restarted
        # would wait for a metrics node that is gone, so the run is over either way.
        if metrics.returncode == 0 and (bridge.returncode == 0 or bridge.restarts > 0):
            monitor.spin_until_finished(0.5)  # the final summary (acknowledged: it is here)
            return 0
        if bridge_done_at is not None and metrics.restarts > 0:
            # Every trial is in the table, but a metrics node started after the bridge left
            # never hears the end (the latched status left with the bridge): the report is
            # written from the table here, at once. One restarted before may have heard it
            # and be writing the report: it gets a grace period.
            started_after = (metrics.started_at or 0.0) > bridge_done_at
            if started_after or time.monotonic() - bridge_done_at > METRICS_GRACE_S:
                graph.stop([METRICS_NODE])
                from metrics_node.commands.report import write_report
                from metrics_node.tolerance import MARGINS_FILE
                from grasp_eval_core.trials import read_trials

                write_report(read_trials(trials_csv), report_dir, plots=plots, reference_grasps=reference_grasps,
                             datasets=[dataset], margins=report_dir.parent / MARGINS_FILE)
                print("\ngrasp-eval: the metrics node was restarted after the end of the run; "
                      f"report written from {trials_csv}", file=sys.stderr)
                return 0
        if metrics.returncode not in (None, 0) and metrics.restarts >= metrics.max_restarts:
            print(f"\ngrasp-eval: the metrics node failed:\n{metrics.tail()}", file=sys.stderr)
            return 1


def bridge_cut_off(started_at: float | None, now: float, status_at: float | None, status: Any,
                   announced_long_ago: Iterable[str], limit_s: float) -> str:
    """Why the bridge (re)started at ``started_at`` (monotonic) looks cut off from the graph,
    "" if it does not. It publishes a RunStatus before it reads its inputs and then every
    second, so after ``limit_s``:
    nothing received from it since its start (``status_at``: when the latest ``status``
    came), or it still says it waits for the announcement of a node of this run that
    announced itself at its start, longer ago than the limit (``announced_long_ago``).
    Seen once after a SIGKILLed bridge was restarted: the new one heard none of the others
    (FastDDS on one host); a fresh process is matched normally. A wait for remote workers
    is neither, so it is never cut short."""
    from grasp_eval_msgs.msg import RunStatus

    from grasp_eval_core.ready import waits_for_announcement

    if started_at is None or now - started_at < limit_s:
        return ""
    if status_at is None or status_at < started_at:
        return f"nothing heard from it in the {now - started_at:.0f} s since its start"
    if status.state == RunStatus.STATE_STARTING:
        deaf = [n for n in announced_long_ago if waits_for_announcement(status.message, n)]
        if deaf:
            return (f"{now - started_at:.0f} s after its start it still waits for "
                    f"{', '.join(deaf)} to announce itself")
    return ""


def _will_restart(proc: Proc) -> bool:
    """A dead node that `Graph.supervise` restarts on its next round."""
    code = proc.returncode
    return (code is not None and code != 0 and bool(proc.restart) and proc.restarts < proc.max_restarts
            and not (proc.restart == "signal" and code > 0))


def _lock_run(run_dir: Path):
    """One run script per run directory: a second one (e.g. the same command typed twice)
    gets a clear error instead of a graph that races the first."""
    import fcntl

    f = open(run_dir / ".lock", "a+")
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        f.seek(0)
        holder = f.read().strip() or "another process"
        f.close()
        raise InputError(f"is in use by grasp-eval {holder}; wait for it or stop it first",
                         source=run_dir) from None
    f.truncate(0)
    f.write(f"pid {os.getpid()}\n")
    f.flush()
    return f


def _stop_leftover_nodes(run_dir: Path, timeout_s: float = 15.0) -> None:
    """Nodes of an earlier run script of this run that are still alive (it was killed and
    they have not finished stopping yet) are stopped before the new graph starts."""
    marker = f"{run_dir / 'params.yaml'}".encode()
    pids = []
    for entry in Path("/proc").glob("[0-9]*"):
        try:
            if marker in (entry / "cmdline").read_bytes() and int(entry.name) != os.getpid():
                pids.append(int(entry.name))
        except (OSError, ValueError):
            continue
    if not pids:
        return
    notice(f"stopping {len(pids)} node(s) left over from an earlier attempt of this run")
    for pid in pids:
        try:
            os.kill(pid, signal.SIGTERM)
        except ProcessLookupError:
            pass
    deadline = time.monotonic() + timeout_s
    while pids and time.monotonic() < deadline:
        pids = [pid for pid in pids if _running(pid)]
        time.sleep(0.1)
    for pid in pids:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def _finish(code: int, run_dir: Path, report_dir: Path, trials_csv: Path, errors: int,
            elapsed: float, resumed: bool) -> int:
    """The end of a run: tables, where things are; `errors`: trials that could not run (the
    last EvalSummary's trials_errored)."""
    print(file=sys.stderr)
    if code == 0 and (report_dir / "tables.md").exists():
        print((report_dir / "tables.md").read_text())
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


# -- progress ---------------------------------------------------------------------------------
class Monitor:
    """A small node of the run script: follows RunStatus and EvalSummary for progress."""

    def __init__(self, run_id: str, quiet: bool = False, live: bool = False) -> None:
        import rclpy
        import rclpy.executors
        from grasp_eval_msgs.msg import EvalSummary, RunStatus
        from grasp_eval_ros.topics import QOS_LATCHED, TOPIC_RUN_STATUS, TOPIC_SUMMARY

        self.run_id, self.quiet, self.live = run_id, quiet, live
        rclpy.init(args=[])
        self.node = rclpy.create_node(MONITOR_NODE)
        self.executor = rclpy.executors.SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.status: Any = None
        self.status_at: float | None = None  # time.monotonic() when `status` came
        self.summary: Any = None
        self.node.create_subscription(RunStatus, TOPIC_RUN_STATUS, self._on_status, QOS_LATCHED)
        self.node.create_subscription(EvalSummary, TOPIC_SUMMARY, self._on_summary, QOS_LATCHED)
        from grasp_eval_ros.readiness import Readiness

        # The bridge starts the run, and the metrics node exits, once their news reaches it.
        self.readiness = Readiness(self.node, run_id, [TOPIC_RUN_STATUS, TOPIC_SUMMARY])
        self.readiness.announce()
        self.t0 = time.monotonic()
        self.first_done: tuple[float, int] | None = None
        self._last_print = 0.0

    def _on_status(self, msg: Any) -> None:
        if msg.run_id == self.run_id:
            self.status, self.status_at = msg, time.monotonic()

    def _on_summary(self, msg: Any) -> None:
        if msg.run_id == self.run_id:
            self.summary = msg

    @property
    def trials_errored(self) -> int:
        """Trials that could not run, as the metrics node's last EvalSummary counts them."""
        return int(self.summary.trials_errored) if self.summary is not None else 0

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=max(0.0, end - time.monotonic()))
        self._print()

    def spin_until_finished(self, timeout_s: float) -> None:
        """Spin until the metrics node's final summary is taken (at most ``timeout_s``)."""
        from grasp_eval_ros.runtime import wait_until

        wait_until(lambda: self.summary is not None and self.summary.finished, timeout_s,
                   lambda dt: self.executor.spin_once(timeout_sec=dt))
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
        from grasp_eval_msgs.msg import RunStatus

        if self.status.state == RunStatus.STATE_STARTING:  # the message says what it waits for
            line = f"{self.status.message or 'starting'}  elapsed {now - self.t0:5.0f} s "
        elif self.live:  # the total grows as frames play: the bridge's message has the progress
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
