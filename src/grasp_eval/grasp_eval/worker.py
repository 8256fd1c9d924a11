"""``grasp-eval worker``: a simulator worker that joins a graph running on another machine.

It is the same node as the run script's own workers (``mujoco_grasp_sim.node``), run in
this process: it announces itself on /grasp_eval/workers and the bridge of the run gives it
pose pairs like any local worker. The machine needs the same checkout and the same BOP
dataset (any path); ``--peers`` names the machines to discover over DDS (it sets
ROS_STATIC_PEERS), while automatic discovery stays on loopback. See docs/multi_machine.md.

Stops on Ctrl-C or SIGTERM (exit 0); what it held is re-dispatched by the bridge once its
heartbeat has been missing for the bridge's worker timeout (10 s).
"""
from __future__ import annotations

import argparse
import json
import os
import re
import socket
import sys
from pathlib import Path

from grasp_eval_core.errors import InputError
from grasp_eval_core.params import as_ros_params
from grasp_eval_core.ready import BRIDGE_NODE, METRICS_NODE, RECORDER_NODE
from mujoco_grasp_sim.params import SimWorkerParams

from .run_graph import GRIPPERS, parse_grippers
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,62}")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--dataset", type=Path, required=True,
                        help="the BOP dataset of the run (a copy of the bridge machine's; any path)")
    parser.add_argument("--name", default=f"{socket.gethostname()}-{os.getpid()}",
                        help="worker name, unique in the graph (default: <hostname>-<pid>)")
    parser.add_argument("--gripper", default=",".join(GRIPPERS),
                        help="comma-separated grippers this worker runs (default: parallel,underactuated)")
    parser.add_argument("--run-id", default="",
                        help="serve only this run (the run name, --bag); default: any run")
    parser.add_argument("--peers", default=None, metavar="ADDR;ADDR",
                        help="addresses of the other machines (the one running 'grasp-eval run' at "
                             "least), separated by ';'; sets ROS_STATIC_PEERS for this worker")
    parser.add_argument("--quiet", action="store_true", help="log warnings and errors only")


def check_peers(text: str) -> str:
    """A ROS_STATIC_PEERS value: ';'-separated addresses, each one resolvable."""
    peers = [p.strip() for p in text.split(";") if p.strip()]
    if not peers:
        raise InputError("no address given", source="--peers")
    for peer in peers:
        try:
            socket.getaddrinfo(peer, None, socket.AF_INET)
        except (socket.gaierror, UnicodeError) as exc:
            raise InputError(f"cannot resolve peer {peer!r} ({exc})", source="--peers") from None
    return ";".join(peers)


def node_args(name: str, dataset: Path, grippers: list[str], run_id: str, quiet: bool) -> list[str]:
    """The node's --ros-args: the same parameters as the run script gives its own workers.

    Values are written as JSON, which rcl's YAML parser reads back verbatim (a path with
    ': ' or a name like 'on' stays a string)."""
    params = as_ros_params(SimWorkerParams(
        worker_name=name, run_id=run_id, dataset=str(dataset), grippers=tuple(grippers), capacity=1,
        # Results go to the bridge, the metrics node and the recorder of the run.
        wait_for_nodes=(BRIDGE_NODE, METRICS_NODE, RECORDER_NODE)))
    args = ["--ros-args", "-r", f"__node:=grasp_eval_sim_worker_{re.sub(r'[^A-Za-z0-9_]', '_', name)}"]
    for key, value in params.items():
        args += ["-p", f"{key}:={json.dumps(value)}"]
    return args + (["--log-level", "warn"] if quiet else [])


def run(args: argparse.Namespace) -> int:
    grippers = parse_grippers(args.gripper)
    if not _NAME.fullmatch(args.name):
        raise InputError(f"worker name {args.name!r}: use letters, digits, '_', '.', '-' "
                         "(at most 63, starting with a letter or digit)", source="--name")
    if not args.dataset.is_dir():
        raise InputError("dataset directory not found", source=args.dataset)
    if args.peers is not None:
        os.environ["ROS_STATIC_PEERS"] = check_peers(args.peers)
    if os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "").upper() == "OFF":
        # Measured with rmw_fastrtps_cpp (Jazzy): OFF also ignores ROS_STATIC_PEERS, so such
        # a worker could never be found.
        raise InputError("ROS_AUTOMATIC_DISCOVERY_RANGE=OFF disables static peers as well; "
                         "use LOCALHOST (the default) with --peers", source="environment")
    # One BLAS thread, as the run script gives its workers: parallelism is one worker per core.
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")

    from grasp_eval_core.bop import BopDataset

    dataset = BopDataset(args.dataset)  # bad datasets fail here, with the file that is wrong
    from mujoco_grasp_sim.node import SimWorkerNode
    from grasp_eval_ros.runtime import run_node

    nodes: list[SimWorkerNode] = []

    def make_node() -> SimWorkerNode:
        nodes.append(SimWorkerNode())
        return nodes[-1]

    if not args.quiet:
        print(f"grasp-eval worker {args.name}: dataset {dataset.root.resolve()} ({dataset.name}), "
              f"grippers {','.join(grippers)}, run {args.run_id or '(any)'}, "
              f"ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')}, "
              f"peers {os.environ.get('ROS_STATIC_PEERS') or '(none)'}; Ctrl-C stops it",
              file=sys.stderr, flush=True)
    code = run_node(make_node, "grasp-eval worker",
                    [sys.argv[0], *node_args(args.name, dataset.root.resolve(), grippers,
                                             args.run_id, args.quiet)])
    if code == 130:  # SIGINT/SIGTERM: the normal way a worker ends
        code = 0
    if not args.quiet and nodes:
        print(f"grasp-eval worker {args.name}: stopped after {nodes[0].trials_run} trials",
              file=sys.stderr)
    return code
