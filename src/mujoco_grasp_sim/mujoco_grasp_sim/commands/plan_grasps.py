"""``./grasp-eval plan-grasps``: reference grasps synthesised from the mesh.

For each object and gripper: candidate grasps from above and from the side of the object's
resting pose (antipodal pad contacts for the Franka Hand, enveloping approaches for the
underactuated hand), filtered by a collision-free approach, the best few simulated at zero
error and the successes ranked by a fixed robustness probe (grasp_synthesis.py says how).
The chosen grasps are written to FILE.yaml in the format of reference_grasps/*.yaml (so an
entry can be copied there as a hand-made grasp), with how each was chosen, its probe
results and the resting pose it assumes as comments. Results are cached by mesh content
(.cache/grasps/): planning the same mesh again is instant (``--no-cache`` plans afresh).

Hand-made grasps are not replaced: objects that have one are skipped unless ``--all``.
An (object, gripper) for which no candidate succeeds is written ``{infeasible: reason}``
(as the hand-made egg-box cell), and its trials fail as ``infeasible_grasp``.
``--bench`` plans afresh (the CoACD parts stay cached) and prints the planning time per
object and gripper, and the total against the 10 s per object and gripper goal.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from grasp_eval_core.errors import InputError
from grasp_eval_core.study import GRIPPERS

GOAL_S = 10.0  # planning time per object and gripper the planner is sized for


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--dataset", type=Path, required=True, help="BOP dataset folder (models/)")
    parser.add_argument("--obj-id", type=int, nargs="+", metavar="N",
                        help="objects to plan (default: every object of models_info.json)")
    parser.add_argument("--gripper", nargs="+", default=list(GRIPPERS), choices=GRIPPERS)
    parser.add_argument("--out", type=Path, required=True, metavar="FILE.yaml")
    parser.add_argument("--all", action="store_true",
                        help="also plan objects that have a hand-made reference grasp")
    parser.add_argument("--no-cache", action="store_true", help="plan afresh (then cache)")
    parser.add_argument("--bench", action="store_true",
                        help="plan afresh and print the planning time per object and gripper")


def run(args: argparse.Namespace) -> int:
    from grasp_eval_core.bop import BopDataset

    from ..trial import TrialRunner

    if not args.dataset.is_dir():
        raise InputError("dataset folder not found", source=args.dataset)
    if args.out.suffix not in (".yaml", ".yml"):
        raise InputError("--out must be a .yaml file", source=args.out)
    dataset = BopDataset(args.dataset, models_only=True)
    objs = sorted(dataset.models_info) if not args.obj_id else sorted(set(args.obj_id))
    unknown = [o for o in objs if o not in dataset.models_info]
    if unknown:
        raise InputError(f"--obj-id: object(s) {', '.join(map(str, unknown))} not in "
                         f"models_info.json (objects: {', '.join(map(str, sorted(dataset.models_info)))})",
                         source=args.dataset)
    runners = {g: TrialRunner(dataset, g) for g in args.gripper}
    todo = [(o, g) for o in objs for g in args.gripper
            if args.all or not runners[g].has_hand_made_grasp(o)]
    skipped = len(objs) * len(args.gripper) - len(todo)
    print(f"plan-grasps: {len(todo)} (object, gripper) pairs of {dataset.name}"
          + (f", {skipped} skipped (hand-made grasp; --all plans them too)" if skipped else ""),
          file=sys.stderr, flush=True)
    fresh = args.no_cache or args.bench
    results: list[tuple[Any, bool]] = []
    times: list[tuple[int, str, float, str]] = []
    t_all = time.monotonic()
    for k, (obj, g) in enumerate(todo, 1):
        runner = runners[g]
        prefix = f"  [{k}/{len(todo)}] object {obj} {g}"
        path = runner.synthesis_cache_path(obj)
        cached = not fresh and path.is_file()
        t0 = time.monotonic()
        res = runner.synthesise_grasp(
            obj, progress=lambda msg, p=prefix: print(f"{p}: {msg}", file=sys.stderr, flush=True),
            use_cache=not fresh, path=path)
        dt = time.monotonic() - t0
        results.append((res, cached))
        outcome = "no grasp" if res.entry is None else (
            f"{res.chosen['family']} grasp, zero error ok, probe {res.chosen['robustness']:.0%}")
        times.append((obj, g, dt, outcome))
        print(f"{prefix}: {outcome} ({'cached' if cached else f'{dt:.1f} s'}; "
              f"{time.monotonic() - t_all:.0f} s so far)", file=sys.stderr, flush=True)
    write_grasps_yaml(args.out, dataset.name, results)
    n_ok = sum(r.entry is not None for r, _ in results)
    none = [f"object {r.obj_id} {r.gripper}" for r, _ in results if r.entry is None]
    print(f"plan-grasps: {n_ok}/{len(results)} grasps found, written to {args.out}"
          + (f"; none for {', '.join(none)} (written as infeasible: their trials fail as "
             "infeasible_grasp)" if none else ""), file=sys.stderr)
    if args.bench:
        print_bench(times, time.monotonic() - t_all)
    return 0


def print_bench(times: list[tuple[int, str, float, str]], total: float) -> None:
    print("\n| object | gripper | planning time (s) | result |\n| --- | --- | --- | --- |")
    for obj, g, dt, outcome in times:
        print(f"| {obj} | {g} | {dt:.1f} | {outcome} |")
    n = max(1, len(times))
    print(f"\nplan-grasps bench: {len(times)} (object, gripper) pairs in {total:.1f} s, "
          f"{total / n:.1f} s per pair (goal {GOAL_S:.0f} s), max "
          f"{max((t for _, _, t, _ in times), default=0.0):.1f} s")


def _flow(value: Any) -> str:
    if isinstance(value, list):
        return "[" + ", ".join(_flow(v) for v in value) + "]"
    if isinstance(value, float):
        return repr(round(value, 4))
    return str(value)


def _entry_line(entry: dict[str, Any]) -> str:
    return "{" + ", ".join(f"{k}: {_flow(v)}" for k, v in entry.items()) + "}"


def write_grasps_yaml(path: Path, dataset: str, results: list[tuple[Any, bool]]) -> None:
    """The chosen grasps in reference_grasps/*.yaml's format, how each was chosen as comments."""
    from ..grasp_synthesis import PERTURBATIONS

    lines = [f"# Reference grasps synthesised from the meshes by `grasp-eval plan-grasps` for "
             f"dataset {dataset}.",
             "# Same format as reference_grasps/*.yaml (its header explains the keys): an entry",
             "# can be copied there. Each was simulated at zero error; `probe` is the fraction of",
             "# the fixed robustness probe that also succeeds (" +
             ", ".join(n for n, _, _ in PERTURBATIONS[:4]) + ", ...;",
             "# grasp_synthesis.PERTURBATIONS), `rest` the resting pose it assumes (the object's",
             "# canonical_rpy_deg, from objects/<dataset>.yaml or the mesh's most stable pose).",
             f"dataset: {dataset}", "grasps:"]
    by_obj: dict[int, list[Any]] = {}
    for res, _ in results:
        by_obj.setdefault(res.obj_id, []).append(res)
    for obj in sorted(by_obj):
        lines.append(f"  {obj}:")
        for res in by_obj[obj]:
            rest = ", ".join(f"{a:.1f}" for a in res.rest_rpy_deg)
            if res.entry is None:
                lines.append(f"    # {res.n_candidates} candidates, {len(res.simulated)} simulated, "
                             f"none succeeds; rest [{rest}]")
                reason = str(res.infeasible).replace('"', "'")
                lines.append(f'    {res.gripper}: {{infeasible: "{reason}"}}')
                continue
            c = res.chosen
            failed = [n for n, _, _ in PERTURBATIONS if n not in c.get("perturbations_ok", [])]
            lines.append(f"    # {c['family']} approach, chosen of {res.n_candidates} collision-free "
                         f"candidates ({len(res.simulated)} simulated, "
                         f"{sum(r['success'] for r in res.simulated)} ok at zero error); probe "
                         f"{c['robustness']:.0%}" + (f" (fails: {', '.join(failed)})" if failed else "")
                         + f"; lever {c['lever_mm']} mm"
                         + (f"; width {c['width_mm']} mm, antipodal {c['antipodal']}" if "width_mm" in c else "")
                         + f"; rest [{rest}]; planned in {res.plan_s} s")
            lines.append(f"    {res.gripper}: {_entry_line(res.entry)}")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
