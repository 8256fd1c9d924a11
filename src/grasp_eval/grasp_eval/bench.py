"""``grasp-eval bench {metrics,sim,live-burst,recorder,all}``: the benchmarks, printing their figures.

metrics:    MSSD, MSPD, ADD(-S) per second, vectorised against a plain loop (metrics_node.bench).
sim:        trial wall time against bare mj_step, trials/s per gripper, dt vs dt/2 agreement
            (mujoco_grasp_sim.bench).
live-burst: 10 000 live estimates at once at a live graph: every one paired or rejected with
            its reason, none unaccounted; receive rate, peak RSS (grasp_eval.bench_load).
recorder:   the recorder at 1 kHz for 60 s: sent, recorded, lost (counted from both ends),
            peak RSS (grasp_eval.bench_load).
graph:      whole-graph throughput with 1 and 2 simulator workers (grasp_eval.bench_graph).
paper-scale: the published YCB-V pose pairs (--published DIR) through the whole graph:
            wall time, trials/s, agreement with the published outcomes (not in "all").
Further options go to the benchmark itself, e.g. ``grasp-eval bench sim --quick``,
``grasp-eval bench recorder --seconds 10``.
"""
from __future__ import annotations

import argparse
import importlib

# name -> "module" (its main(argv)) or "module:function"
BENCHES = {"metrics": "metrics_node.bench", "sim": "mujoco_grasp_sim.bench",
           "live-burst": "grasp_eval.bench_load:live_burst_main",
           "recorder": "grasp_eval.bench_load:recorder_main",
           "graph": "grasp_eval.bench_graph:graph_main",
           "paper-scale": "grasp_eval.bench_graph:paper_scale_main"}
NOT_IN_ALL = {"paper-scale"}  # needs the published data and ~12 minutes


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("which", choices=[*BENCHES, "all"], help="which benchmark")
    parser.add_argument("rest", nargs=argparse.REMAINDER, help="options of that benchmark")


def _entry(name: str):
    module, _, func = BENCHES[name].partition(":")
    return getattr(importlib.import_module(module), func or "main")


def run(args: argparse.Namespace) -> int:
    names = [n for n in BENCHES if n not in NOT_IN_ALL] if args.which == "all" else [args.which]
    code = 0
    for name in names:
        print(f"== bench {name} ==", flush=True)
        code |= int(_entry(name)(list(args.rest)) or 0)
    return code
