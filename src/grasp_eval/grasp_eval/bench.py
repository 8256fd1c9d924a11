"""``grasp-eval bench {metrics,sim,all}``: the benchmarks, printing their figures.

metrics: MSSD, MSPD, ADD(-S) per second, vectorised against a plain loop (metrics_node.bench).
sim:     trial wall time against bare mj_step, trials/s per gripper, dt vs dt/2 agreement
         (mujoco_grasp_sim.bench).
Further options go to the benchmark itself, e.g. ``grasp-eval bench sim --quick``.
"""
from __future__ import annotations

import argparse
import importlib

BENCHES = {"metrics": "metrics_node.bench", "sim": "mujoco_grasp_sim.bench"}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("which", choices=[*BENCHES, "all"], help="which benchmark")
    parser.add_argument("rest", nargs=argparse.REMAINDER, help="options of that benchmark")


def run(args: argparse.Namespace) -> int:
    names = list(BENCHES) if args.which == "all" else [args.which]
    code = 0
    for name in names:
        print(f"== bench {name} ==", flush=True)
        code |= int(importlib.import_module(BENCHES[name]).main(list(args.rest)) or 0)
    return code
