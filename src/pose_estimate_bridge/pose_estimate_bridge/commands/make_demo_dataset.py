"""``grasp-eval make-demo-dataset``: write the synthetic BOP-format demo dataset."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, required=True,
                        help="directory to write into; the dataset goes to OUT/ycbv")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument("--scenes", type=int, default=3, help="number of scenes (default 3)")
    parser.add_argument("--images", type=int, default=4,
                        help="images per scene (default 4)")


def run(args: argparse.Namespace) -> int:
    from grasp_eval_core.demo_dataset import make_demo_dataset
    from grasp_eval_core.errors import InputError

    if args.scenes < 1 or args.images < 1:
        raise InputError("--scenes and --images must be at least 1")
    root = make_demo_dataset(args.out, seed=args.seed, n_scenes=args.scenes,
                             images_per_scene=args.images)
    print(f"demo dataset (synthetic, seed {args.seed}): {root}", file=sys.stderr)
    print(root)
    return 0
