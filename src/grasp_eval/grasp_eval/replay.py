"""``grasp-eval replay bags/<run>``: re-run a recorded run's estimates through a fresh graph.

The pose pairs are the PoseEstimates recorded in the bag (each once, in their original
order, with their original stamps and intrinsics); everything else is a new run: other
grippers or simulator settings can be chosen, and a new bag is recorded. ``--rate X`` plays
the estimates at X times their recorded pace (0, the default: as fast as the workers go).

This module is the command and the replay's pure part (which recorded messages are played,
in what order and when); the bridge node that plays them, ``ReplayBridgeNode``, is in
``replay_node.py`` (run by the graph as ``python -m grasp_eval.replay_node``).
"""
from __future__ import annotations

import argparse
from collections.abc import Iterable
from datetime import datetime, timezone
from pathlib import Path

from grasp_eval_core.errors import InputError

from .run_graph import add_graph_arguments, parse_grippers, run_dir_for, run_graph


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run", type=Path, help="recorded run directory bags/<run> (or a bag directory)")
    parser.add_argument("--rate", type=float, default=0.0,
                        help="play at X times the recorded pace (default 0: as fast as possible)")
    parser.add_argument("--dataset", type=Path, default=None,
                        help="BOP dataset (default: the one the recorded run used)")
    add_graph_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from .bag import run_info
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
    bridge = {"dataset": str(dataset.resolve()), "replay_from": [str(s.resolve()) for s in segments],
              "rate": float(args.rate)}
    run_id, run_dir = run_dir_for(args, bridge, grippers)
    return run_graph(args, run_id, run_dir, grippers, bridge_params=bridge, dataset=dataset.resolve(),
                     bridge_module="grasp_eval.replay_node",
                     extra_info={"replay_of": str(args.run.resolve()), "recorded_run": info.get("run_id")})


# -- the replay's pure part (used by replay_node.ReplayBridgeNode) ------------------------------
def replay_queue(recorded: Iterable[tuple[int, object]]) -> list[tuple[int, int, object]]:
    """(log_time ns, PoseEstimate) in bag order -> [(seq, log_time, msg)] to play: each pose
    pair (pose_pair_id) once, as first recorded, in the order of its original ``seq``."""
    first: dict[str, tuple[int, int, object]] = {}
    for log_time, msg in recorded:
        first.setdefault(msg.pose_pair_id, (int(msg.seq), log_time, msg))
    return sorted(first.values(), key=lambda x: x[0])


def release_due(queue: list[tuple[int, int, object]], t_first: int,
                elapsed_recorded_s: float) -> list[object]:
    """Take from the front of `queue` the messages whose recorded time (since `t_first`, ns)
    is at most `elapsed_recorded_s`; they are removed from `queue`."""
    due = []
    while queue and (queue[0][1] - t_first) * 1e-9 <= elapsed_recorded_s:
        due.append(queue.pop(0)[2])
    return due
