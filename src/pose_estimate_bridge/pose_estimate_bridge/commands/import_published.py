"""``grasp-eval import-published DIR --out TRIALS.csv [--bop OUTDIR]``: the authors' data as a
trials table, and optionally their YCB-V pose pairs as BOP inputs for ``grasp-eval run``."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dir", type=Path,
                        help="the published data (Pose-Estimates/, Parallel-Gripper/, "
                             "Underactuated-Gripper/, BOP-Metrics/)")
    parser.add_argument("--out", type=Path, required=True, help="trials CSV to write")
    parser.add_argument("--bop", type=Path, metavar="OUTDIR",
                        help="also write the YCB-V pose pairs as a BOP dataset (proxy models) and one "
                             "results CSV per estimator, to run them through the graph")


def run(args: argparse.Namespace) -> int:
    from pose_estimate_bridge.published import read_published
    from pose_estimate_bridge.trials import write_trials

    def log(msg: str) -> None:
        print(msg, file=sys.stderr)

    rows = read_published(args.dir, log=log)
    n = write_trials(args.out, rows)
    pairs = len({r.key()[:6] for r in rows})
    log(f"wrote {n} trials ({pairs} pose pairs) to {args.out}")
    if args.bop:
        from pose_estimate_bridge.published_bop import write_bop_inputs

        root, results = write_bop_inputs(rows, args.bop)
        log(f"wrote the YCB-V pose pairs as BOP inputs: dataset {root}, results "
            + ", ".join(str(r) for r in results))
        log(f"run them: ./grasp-eval run --dataset {root} --results {' '.join(map(str, results))} "
            "--min-visib 0")
    return 0
