"""``./grasp-eval validate-grasps``: every reference grasp must succeed at zero error.

Prints, per (object, gripper), the outcome at zero error and its margins: the largest
offset of the planned hand along each hand axis (x, y, z; both signs) and turn about each
axis (through the grasp centre) that still succeeds, found by bounded bisection.
Hand axes: z is the approach direction, y the finger closing axis, x = y cross z.
Each result is printed as soon as it is known, with how many are done and the time so far.
Exit 1 if any reference grasp fails at zero error. A cell documented as infeasible (the
gripper cannot grasp the object at all) is listed with its reason and does not count.
``--grasps FILE.yaml`` checks the grasps of that file (same format, e.g. plan-grasps'
output) instead of the package's hand-made ones. ``--probe`` also runs each grasp under the
planner's 24-perturbation robustness probe (grasp_synthesis.PROBE) and prints the share
that succeeds, so hand-made and synthesised grasps compare on one measure.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import multiprocessing as mp
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from grasp_eval_core.errors import InputError
from grasp_eval_core.study import GRIPPERS



def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--dataset", type=Path, required=True, help="BOP dataset folder (meshes)")
    parser.add_argument("--gripper", default=",".join(GRIPPERS))
    parser.add_argument("--no-margins", action="store_true", help="only the zero-error check")
    from ..margins import ITERATIONS, MAX_ANGLE_RAD, MAX_OFFSET_M

    parser.add_argument("--max-offset-mm", type=float, default=1000.0 * MAX_OFFSET_M,
                        help="bisection bound")
    parser.add_argument("--max-angle-deg", type=float, default=float(np.degrees(MAX_ANGLE_RAD)),
                        help="bisection bound")
    parser.add_argument("--iterations", type=int, default=ITERATIONS, help="bisection steps per margin")
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--json", type=Path, help="also write the results as JSON")
    parser.add_argument("--probe", action="store_true",
                        help="also run each grasp under the 24-perturbation robustness probe")
    parser.add_argument("--grasps", type=Path, metavar="FILE.yaml",
                        help="check the grasps of this file (e.g. written by plan-grasps) "
                             "instead of the package's reference_grasps/<dataset>.yaml")


def _check(task: tuple[str, str, int, bool, float, float, int, str | None, bool]) -> dict[str, Any]:
    dataset_dir, gripper, obj_id, margins, max_off, max_ang, iters, grasps_file, probe = task
    from grasp_eval_core.bop import BopDataset
    from grasp_eval_core.errors import one_line_warnings

    one_line_warnings()

    from ..config import gripper_params
    from ..margins import grasp_margins
    from ..grasp_source import GraspSourceSettings, runner_and_grasps
    from ..plan import load_reference_grasps

    dataset = BopDataset(Path(dataset_dir), models_only=True)
    given = None
    if grasps_file:
        given = load_reference_grasps(
            dataset.name, {gripper: float(gripper_params(gripper).tcp_offset_m)}, Path(grasps_file))
    runner, grasps = runner_and_grasps(dataset, gripper, grasps=GraspSourceSettings(given=given))
    grasp = grasps.get(obj_id)
    reason = grasp.infeasible
    if reason:
        return {"obj_id": obj_id, "gripper": gripper, "success": False,
                "fail_stage": "infeasible_grasp", "infeasible": reason}
    out = runner.run(grasp, np.eye(4), np.eye(4))
    result: dict[str, Any] = {"obj_id": obj_id, "gripper": gripper, "success": out.success,
                              "fail_stage": out.fail_stage, "final_dev_mm": 1000 * out.final_dev_m}
    if margins and out.success:
        result["margins"] = grasp_margins(runner, grasp, max_off, max_ang, iters)
    if probe and out.success:
        from ..grasp_synthesis import PROBE
        from ..margins import succeeds

        failed = [name for name, off, rot in PROBE if not succeeds(runner, grasp, off, rot)]
        result["probe"] = 1.0 - len(failed) / len(PROBE)
        result["probe_fails"] = failed
    return result


def _line(r: dict[str, Any]) -> str:
    """One result: outcome at zero error and, when measured, the margins."""
    if r.get("infeasible"):
        return f"{r['gripper']:13s} obj {r['obj_id']:3d}  infeasible (documented): {r['infeasible']}"
    status = "ok  " if r["success"] else f"FAIL ({r['fail_stage']})"
    line = f"{r['gripper']:13s} obj {r['obj_id']:3d}  {status}  dev {r['final_dev_mm']:5.1f} mm"
    if "margins" in r:
        m = r["margins"]
        off = " ".join(f"{a}:-{1000 * m[f'offset_-{a}_m']:.0f}/+{1000 * m[f'offset_+{a}_m']:.0f}"
                       for a in "xyz")
        turn = " ".join(f"{a}:-{np.degrees(m[f'turn_-{a}_rad']):.0f}/+{np.degrees(m[f'turn_+{a}_rad']):.0f}"
                        for a in "xyz")
        line += f"  offset mm [{off}]  turn deg [{turn}]"
    if "probe" in r:
        line += f"  probe {r['probe']:.0%}"
    return line


def run(args: argparse.Namespace) -> int:
    from grasp_eval_core.bop import BopDataset

    from ..config import gripper_params
    from ..plan import load_reference_grasps
    from ..trial import param_set_name

    if not args.dataset.is_dir():
        raise InputError("dataset folder not found", source=args.dataset)
    grippers = [g.strip() for g in args.gripper.split(",") if g.strip()]
    for g in grippers:
        if g not in GRIPPERS:
            raise InputError(f"--gripper: unknown gripper {g!r} (known: {', '.join(GRIPPERS)})")
    dataset = BopDataset(args.dataset, models_only=True)
    refs = load_reference_grasps(param_set_name(dataset.name),
                                 {g: float(gripper_params(g).tcp_offset_m) for g in grippers},
                                 args.grasps)
    objs = set(dataset.models_info)
    tasks = [(str(args.dataset), g, o, not args.no_margins, args.max_offset_mm / 1000.0,
              np.radians(args.max_angle_deg), args.iterations,
              None if args.grasps is None else str(args.grasps), args.probe)
             for (o, g) in sorted(refs, key=lambda k: (k[1], k[0])) if o in objs]
    if not tasks:
        raise InputError(f"no reference grasps for the objects of {args.dataset}")
    print(f"validate-grasps: {len(tasks)} reference grasps"
          + ("" if args.no_margins else ", each with its 12 margins (bisection)")
          + f", {args.jobs} job(s)", file=sys.stderr, flush=True)
    t0 = time.monotonic()
    results, failed = [], 0
    with contextlib.ExitStack() as stack:
        if args.jobs > 1:
            pool = stack.enter_context(mp.get_context("spawn").Pool(args.jobs))
            done = pool.imap(_check, tasks, chunksize=1)  # in order, each as soon as it is done
        else:
            done = map(_check, tasks)
        for k, r in enumerate(done, 1):
            results.append(r)
            print(_line(r) + f"  ({k}/{len(tasks)}, {time.monotonic() - t0:.0f} s)", flush=True)
            failed += not r["success"] and not r.get("infeasible")
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))
    if failed:
        print(f"validate-grasps: {failed} reference grasp(s) fail at zero error", file=sys.stderr)
        return 1
    infeasible = sum(bool(r.get("infeasible")) for r in results)
    print(f"validate-grasps: all {len(results) - infeasible} reference grasps succeed at zero error"
          + (f" ({infeasible} documented infeasible)" if infeasible else ""), file=sys.stderr)
    probed = [r["probe"] for r in results if "probe" in r]
    if probed:
        print(f"validate-grasps: probe: {sum(p >= 0.75 for p in probed)} of {len(probed)} grasps "
              f"survive at least 75% of it (median {np.median(probed):.0%})", file=sys.stderr)
    return 0
