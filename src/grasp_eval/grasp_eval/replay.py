"""``grasp-eval replay bags/<run>``: re-run a recorded run's estimates through a fresh graph.

The pose pairs are the PoseEstimates recorded in the bag (each once, in their original
order, with their original stamps and intrinsics); everything else is a new run: other
grippers or simulator settings can be chosen, and a new bag is recorded. ``--rate X`` plays
the estimates at X times their recorded pace (0, the default: as fast as the workers go).
"""
from __future__ import annotations

import argparse
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

from pose_estimate_bridge.errors import InputError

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
                     bridge_module="grasp_eval.replay",
                     extra_info={"replay_of": str(args.run.resolve()), "recorded_run": info.get("run_id")})


def _replay_node_class():
    """The replay bridge (a BridgeNode whose pose pairs come from a bag)."""
    from grasp_eval_msgs.msg import RunStatus
    from pose_estimate_bridge.node import BridgeNode
    from pose_estimate_bridge.ros_common import TOPIC_ESTIMATES

    from .bag import read_ros_messages

    class ReplayBridgeNode(BridgeNode):
        def load_pairs(self) -> None:
            from pose_estimate_bridge.bop import BopDataset

            self.dataset = BopDataset(self.dataset_dir) if self.dataset_dir else None
            segments = list(self.declare_parameter("replay_from", [""]).value)
            self.rate = float(self.declare_parameter("rate", 0.0).value)
            recorded: dict[str, tuple[int, int, object]] = {}
            for segment in (s for s in segments if s):
                for _, _, log_time, msg in read_ros_messages(segment, [TOPIC_ESTIMATES]):
                    recorded.setdefault(msg.trial_id, (int(msg.seq), log_time, msg))
            self.queue = sorted(recorded.values(), key=lambda x: x[0])
            if not self.queue:
                raise InputError("the bag holds no /grasp_eval/estimates to replay", source=segments[0])
            self.t_first = self.queue[0][1]
            self.started: float | None = None
            self.get_logger().info(f"replaying {len(self.queue)} pose pairs from {len(segments)} bag segment(s)")
            if self.rate <= 0:
                self._release(float("inf"))
            else:
                self.create_timer(0.05, self._paced)

        def _paced(self) -> None:
            if self.state != RunStatus.STATE_RUNNING:  # the clock starts with the run
                return
            if self.started is None:
                self.started = time.monotonic()
            self._release((time.monotonic() - self.started) * self.rate)

        def _release(self, elapsed_recorded_s: float) -> None:
            while self.queue and (self.queue[0][1] - self.t_first) * 1e-9 <= elapsed_recorded_s:
                _, _, msg = self.queue.pop(0)
                self.add_message(msg)
            if not self.queue:
                self.input_done = True

    return ReplayBridgeNode


def main(argv: list[str] | None = None) -> int:
    from pose_estimate_bridge.node import main as bridge_main

    return bridge_main(argv, node_class=_replay_node_class())


if __name__ == "__main__":
    sys.exit(main())
