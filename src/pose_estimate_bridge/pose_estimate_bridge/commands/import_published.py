"""``grasp-eval import-published DIR --out TRIALS.csv``: the authors' data as a trials table."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dir", type=Path,
                        help="the published data (Pose-Estimates/, Parallel-Gripper/, "
                             "Underactuated-Gripper/, BOP-Metrics/)")
    parser.add_argument("--out", type=Path, required=True, help="trials CSV to write")


def run(args: argparse.Namespace) -> int:
    from pose_estimate_bridge.published import read_published
    from pose_estimate_bridge.trials import write_trials

    def log(msg: str) -> None:
        print(msg, file=sys.stderr)

    rows = read_published(args.dir, log=log)
    n = write_trials(args.out, rows)
    pairs = len({r.key()[:6] for r in rows})
    log(f"wrote {n} trials ({pairs} pose pairs) to {args.out}")
    return 0
