"""``grasp-eval import-published DIR --out TRIALS.csv [--bop OUTDIR [--dataset D] [--models M]]``:
the authors' data as a trials table, and optionally one dataset's pose pairs as BOP inputs
for ``grasp-eval run`` (YCB-V on the proxies by default; real meshes from a BOP models
folder, which LM-O needs)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from grasp_eval_core.study import STUDY_OBJECTS


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dir", type=Path,
                        help="the published data (Pose-Estimates/, Parallel-Gripper/, "
                             "Underactuated-Gripper/, BOP-Metrics/)")
    parser.add_argument("--out", type=Path, required=True, help="trials CSV to write")
    parser.add_argument("--bop", type=Path, metavar="OUTDIR",
                        help="also write one dataset's pose pairs as a BOP dataset and one "
                             "results CSV per estimator, to run them through the graph")
    parser.add_argument("--dataset", default="ycbv", choices=sorted(STUDY_OBJECTS),
                        help="which dataset's pose pairs --bop writes (default ycbv)")
    parser.add_argument("--models", type=Path, metavar="MODELS_DIR",
                        help="BOP models folder (obj_NNNNNN.ply, models_info.json) whose meshes "
                             "--bop uses; default: the YCB-V proxy solids (LM-O needs it)")


def run(args: argparse.Namespace) -> int:
    from grasp_eval_core.errors import InputError
    from grasp_eval_core.published import read_published
    from grasp_eval_core.trials import write_trials

    def log(msg: str) -> None:
        print(msg, file=sys.stderr)

    if args.models is not None and args.bop is None:
        raise InputError("--models is used with --bop")
    if args.bop and args.dataset != "ycbv" and args.models is None:
        raise InputError(f"--dataset {args.dataset}: give --models (its BOP models folder); "
                         "only YCB-V has proxy solids")
    rows = read_published(args.dir, log=log)
    n = write_trials(args.out, rows)
    pairs = len({r.id.pose_pair for r in rows})
    log(f"wrote {n} trials ({pairs} pose pairs) to {args.out}")
    if args.bop:
        from grasp_eval_core.published_bop import write_bop_inputs

        root, results = write_bop_inputs(rows, args.bop, args.dataset, args.models)
        log(f"wrote the {args.dataset} pose pairs as BOP inputs: dataset {root}, results "
            + ", ".join(str(r) for r in results))
        log(f"run them: ./grasp-eval run --dataset {root} --results {' '.join(map(str, results))} "
            "--min-visib 0")
    return 0
