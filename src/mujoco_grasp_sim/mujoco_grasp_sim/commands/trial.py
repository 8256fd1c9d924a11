"""``./grasp-eval trial``: one grasp trial for a GT/estimate pose pair; JSON on stdout.

POSE is 12 numbers, camera-from-model: the rotation row-major (9) then the translation in
mm (3), either as one quoted string or as 12 arguments.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from grasp_eval_core.errors import InputError
from grasp_eval_core.study import GRIPPERS

GRIPPER_CHOICES = GRIPPERS


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--dataset", type=Path, required=True, help="BOP dataset folder (meshes)")
    parser.add_argument("--obj-id", type=int, required=True)
    parser.add_argument("--gripper", choices=GRIPPER_CHOICES, required=True)
    parser.add_argument("--gt", nargs="+", required=True, metavar="POSE",
                        help="GT pose: R (9, row-major) and t (3, mm)")
    parser.add_argument("--est", nargs="+", required=True, metavar="POSE",
                        help="estimated pose: R (9, row-major) and t (3, mm)")
    parser.add_argument("--render", type=Path, metavar="DIR",
                        help="write PNG frames of the stages and the hold into DIR")
    parser.add_argument("--motion-hz", type=float, default=0.0,
                        help="also return body poses at this rate (for visualisation)")


def parse_pose(values: list[str], what: str) -> np.ndarray:
    """12 numbers (R row-major, t mm) -> 4x4 camera-from-model in metres."""
    tokens = " ".join(values).replace(",", " ").split()
    try:
        numbers = [float(t) for t in tokens]
    except ValueError:
        raise InputError(f"--{what}: not a list of numbers: {' '.join(values)!r}") from None
    if len(numbers) != 12:
        raise InputError(f"--{what}: expected 12 numbers (9 rotation, 3 translation in mm), "
                         f"got {len(numbers)}")
    T = np.eye(4)
    T[:3, :3] = np.reshape(numbers[:9], (3, 3))
    T[:3, 3] = np.asarray(numbers[9:]) / 1000.0
    return T


def run(args: argparse.Namespace) -> int:
    from grasp_eval_core.bop import BopDataset

    from ..grasp_source import runner_and_grasps
    from ..trial import check_pose

    T_gt = check_pose(parse_pose(args.gt, "gt"), "--gt")
    T_est = check_pose(parse_pose(args.est, "est"), "--est")
    if not args.dataset.is_dir():
        raise InputError("dataset folder not found", source=args.dataset)
    runner, grasps = runner_and_grasps(BopDataset(args.dataset, models_only=True), args.gripper)
    grasp = grasps.get(args.obj_id)
    hook = None
    render_error = None
    if args.render is not None:
        from ..render import StageRenderer

        hook = StageRenderer(args.render)
    try:
        outcome = runner.run(grasp, T_gt, T_est, record_motion_hz=args.motion_hz,
                             stage_hook=_safe(hook))
    finally:
        if hook is not None:
            render_error = getattr(hook, "error", None)
            hook.close()
    result = outcome.to_dict()
    result["reference_grasp"] = grasps.kind(args.obj_id)  # hand-made or synthesised
    if not args.motion_hz:
        result.pop("motion")
    if args.render is not None:
        result["render"] = {"ok": render_error is None, "dir": str(args.render),
                            "files": [str(p) for p in hook.files], "error": render_error}
        if render_error:
            print(f"grasp-eval trial: no frames written: {render_error}", file=sys.stderr)
    json.dump(result, sys.stdout, indent=1)
    sys.stdout.write("\n")
    return 0


def _safe(hook):  # type: ignore[no-untyped-def]
    """Rendering must not break the trial: remember the first GL error, skip the rest."""
    if hook is None:
        return None
    from ..render import GLUnavailable

    def call(stage, model, data):  # type: ignore[no-untyped-def]
        if getattr(hook, "error", None):
            return
        try:
            hook(stage, model, data)
        except GLUnavailable as exc:
            hook.error = str(exc)

    return call
