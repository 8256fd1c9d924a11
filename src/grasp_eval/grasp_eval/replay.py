"""``grasp-eval replay bags/<run>``: re-run a recorded run's estimates through a fresh graph.

The pose pairs are the PoseEstimates recorded in the bag (each once, in their original
order, with their original stamps and intrinsics); everything else is a new run: other
grippers or simulator settings can be chosen, and a new bag is recorded. ``--rate X`` plays
the estimates at X times their recorded pace (0, the default: as fast as the workers go).

This module is the command; the bridge plays the recorded messages with its replay source
(pose_estimate_bridge.sources.ReplaySource; the pure part is pose_estimate_bridge.replay).
"""
from __future__ import annotations

import argparse
from datetime import datetime, timezone
from pathlib import Path

from grasp_eval_core.errors import InputError

from pose_estimate_bridge.params import ReplaySourceParams

from .run_graph import add_graph_arguments, bridge_inputs, parse_grippers, run_dir_for, run_graph


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run", type=Path, help="recorded run directory bags/<run> (or a bag directory)")
    parser.add_argument("--rate", type=float, default=0.0,
                        help="play at X times the recorded pace (default 0: as fast as possible)")
    parser.add_argument("--dataset", type=Path, default=None,
                        help="BOP dataset (default: the one the recorded run used)")
    add_graph_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from grasp_eval_ros.bag import run_info
    from .bag_trials import bag_segments

    segments = bag_segments(args.run)
    info = {}
    for candidate in (args.run / "run.json", segments[0]):
        try:
            info = run_info(candidate.parent if candidate.name == "run.json" else candidate)
        except InputError:
            continue
        if info:
            break
    dataset = args.dataset or (Path(info["dataset"]) if info.get("dataset") else None)
    if dataset is None or not dataset.is_dir():
        raise InputError(f"the recorded run's dataset {dataset} is not here; pass --dataset DIR",
                         source=args.run)
    grippers = parse_grippers(args.gripper)
    if not args.bag and not args.resume:
        args.bag = f"{args.run.resolve().name}-replay-" + datetime.now(timezone.utc).strftime("%Y%m%d-%H%M%S")
    source = ReplaySourceParams(replay_from=tuple(str(s.resolve()) for s in segments),
                                rate=float(args.rate))
    run_id, run_dir = run_dir_for(args, bridge_inputs(source, dataset.resolve()), grippers)
    return run_graph(args, run_id, run_dir, grippers, source=source, dataset=dataset.resolve(),
                     extra_info={"replay_of": str(args.run.resolve()), "recorded_run": info.get("run_id")})
