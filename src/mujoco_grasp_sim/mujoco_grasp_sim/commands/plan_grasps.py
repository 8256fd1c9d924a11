"""``./grasp-eval plan-grasps``: reference grasps synthesised from the mesh.

For each object and gripper (grasp_synthesis.py says how): antipodal contact pairs sampled
on the collision solid, the hand turned all the way about each closing axis, cheap
geometric filters (the open hand swept along its approach against the object and the
table, contacts between the pads or the fingers) and a geometric probe, then the best few
simulated at zero error and the successes under a 24-perturbation robustness probe; the
grasp that survives the most wins. The chosen grasps are written to FILE.yaml in the format
of reference_grasps/*.yaml (so an entry can be copied there as a hand-made grasp), with how
each was chosen, its probe result and the resting pose it assumes as comments. A cell
without a grasp is written ``{infeasible: reason}`` with the measured reason (and, when
another stable resting pose would allow a grasp, which); its trials fail as
``infeasible_grasp``.

The objects are planned in ``--jobs`` processes, one object at a time each: its collision
parts first (CoACD, once, when not cached: the largest meshes go first), then its cells. An object whose mesh
cannot be used (empty, flat, far from its origin, no PLY) is one line naming it and its
file; the others are still planned and written, and the command exits 2. Results are
cached by mesh content (.cache/grasps/): planning the same mesh again is instant
(``--no-cache`` plans afresh). Hand-made grasps are not replaced: objects that have one are
skipped unless ``--all``. ``--quick`` stops at a grasp that works (4 candidates simulated at
most, the first success probed) instead of searching on for the most robust one; its
results are cached apart from the full search's. ``--bench`` plans afresh (the CoACD parts
stay cached) and prints the planning time per object and gripper, their median against the
10 s goal, the wall time per pair, and any cold CoACD decomposition separately.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from grasp_eval_core.errors import InputError
from grasp_eval_core.study import GRIPPERS

GOAL_S = 10.0  # median planning time per object and gripper the planner is sized for


def default_jobs() -> int:
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--dataset", type=Path, required=True, help="BOP dataset folder (models/)")
    parser.add_argument("--obj-id", type=int, nargs="+", metavar="N",
                        help="objects to plan (default: every object of models_info.json)")
    parser.add_argument("--gripper", nargs="+", default=list(GRIPPERS), choices=GRIPPERS)
    parser.add_argument("--out", type=Path, required=True, metavar="FILE.yaml")
    parser.add_argument("--all", action="store_true",
                        help="also plan objects that have a hand-made reference grasp")
    parser.add_argument("--jobs", type=int, default=default_jobs(),
                        help="processes for the decomposition and the cells (default: the CPUs)")
    parser.add_argument("--no-cache", action="store_true", help="plan afresh (then cache)")
    parser.add_argument("--quick", action="store_true",
                        help="a grasp that works, not the most robust one: simulate at most 4 "
                             "candidates and probe only the first that succeeds")
    parser.add_argument("--bench", action="store_true",
                        help="plan afresh and print the planning time per object and gripper")


def run(args: argparse.Namespace) -> int:
    from grasp_eval_core.bop import BopDataset

    from .. import config as cfg
    from ..grasp_source import GraspSource
    from ..grasp_synthesis import DEFAULT_SETTINGS, PROBE, QUICK_SETTINGS, SynthesisResult, plan_objects
    from ..readiness import check_meshes
    from ..trial import TrialRunner

    if not args.dataset.is_dir():
        raise InputError("dataset folder not found", source=args.dataset)
    if args.out.suffix not in (".yaml", ".yml"):
        raise InputError("--out must be a .yaml file", source=args.out)
    if args.jobs < 1:
        raise InputError(f"--jobs must be at least 1 (got {args.jobs})")
    dataset = BopDataset(args.dataset, models_only=True)
    objs = sorted(dataset.models_info) if not args.obj_id else sorted(set(args.obj_id))
    unknown = [o for o in objs if o not in dataset.models_info]
    if unknown:
        raise InputError(f"--obj-id: object(s) {', '.join(map(str, unknown))} not in "
                         f"models_info.json (objects: {', '.join(map(str, sorted(dataset.models_info)))})",
                         source=args.dataset)
    grasps = {g: GraspSource(TrialRunner(dataset, g)) for g in args.gripper}
    runner = grasps[args.gripper[0]].runner
    bad: dict[int, str] = {}
    uncached = check_meshes(runner, objs, bad)  # reads every mesh once
    for o, problem in sorted(bad.items()):
        print(f"plan-grasps: {problem}", file=sys.stderr, flush=True)
    cells = {o: [g for g in args.gripper if args.all or not grasps[g].has_hand_made(o)]
             for o in objs if o not in bad}
    cells = {o: gs for o, gs in cells.items() if gs}
    n_cells = sum(len(gs) for gs in cells.values())
    skipped = (len(objs) - len(bad)) * len(args.gripper) - n_cells
    to_decompose = set(uncached) & set(cells)
    print(f"plan-grasps: {n_cells} (object, gripper) pairs of {dataset.name}, {args.jobs} job(s)"
          + (f", {skipped} skipped (hand-made grasp; --all plans them too)" if skipped else "")
          + (f"; {len(to_decompose)} object(s) first decomposed into convex parts with CoACD "
             f"(cached in {cfg.cache_dir(runner.settings.cache_dir) / 'coacd'})" if to_decompose else ""),
          file=sys.stderr, flush=True)
    fresh = args.no_cache or args.bench
    # one task per object: its decomposition (when not cached), then its cells; the
    # decompositions first, the largest mesh first, so no process idles at the end
    first = sorted((o for o in cells if o in uncached),
                   key=lambda o: -len(runner.mesh(o).faces))
    order = first + [o for o in cells if o not in uncached]
    t_all = time.monotonic()
    results: list[tuple[Any, bool]] = []
    times: list[tuple[int, str, float, str]] = []
    decomposed: list[tuple[int, float]] = []
    synthesis = QUICK_SETTINGS if args.quick else DEFAULT_SETTINGS
    with plan_objects(args.dataset, [(o, tuple(cells[o])) for o in order], args.jobs, fresh,
                      synthesis) as done:
        for out in done:
            obj = out["obj_id"]
            if out["coacd_s"] is not None:
                decomposed.append((obj, out["coacd_s"]))
            if out["error"] is not None:  # a mesh that only fails when built: named, the rest go on
                bad[obj] = out["error"]
                print(f"plan-grasps: {out['error']}", file=sys.stderr, flush=True)
                continue
            for g, data, cached, dt in out["cells"]:
                res = SynthesisResult.from_json(data)
                results.append((res, cached))
                times.append((obj, g, dt, _outcome(res)))
                print(f"  object {obj} {g}: {_outcome(res)} ({'cached' if cached else f'{dt:.1f} s'}; "
                      f"{time.monotonic() - t_all:.0f} s so far)", file=sys.stderr, flush=True)
    results.sort(key=lambda rc: (rc[0].obj_id, args.gripper.index(rc[0].gripper)))
    write_grasps_yaml(args.out, dataset.name, results, bad)
    n_ok = sum(r.entry is not None for r, _ in results)
    good = synthesis.probe_good / len(PROBE)  # the share the search calls robust enough
    robust = sum(r.entry is not None and r.chosen["robustness"] >= good - 1e-9 for r, _ in results)
    none = [f"object {r.obj_id} {r.gripper}" for r, _ in results if r.entry is None]
    print(f"plan-grasps: {n_ok}/{len(results)} grasps found ({robust} of them survive >= "
          f"{good:.0%} of the probe), written to {args.out}"
          + (f"; none for {', '.join(none)} (written as infeasible: their trials fail as "
             "infeasible_grasp)" if none else ""), file=sys.stderr)
    if args.bench:
        print_bench(times, time.monotonic() - t_all, args.jobs, decomposed)
    if bad:
        print(f"plan-grasps: {len(bad)} object(s) not planned (bad mesh): "
              + ", ".join(map(str, sorted(bad))), file=sys.stderr)
        return 2
    return 0


def _outcome(res: Any) -> str:
    if res.entry is None:
        return "no grasp"
    c = res.chosen
    return f"{c['family']} grasp, zero error ok, probe {c['robustness']:.0%}"


def print_bench(times: list[tuple[int, str, float, str]], total: float, jobs: int,
                decomposed: list[tuple[int, float]]) -> None:
    print("\n| object | gripper | planning time (s) | result |\n| --- | --- | --- | --- |")
    for obj, g, dt, outcome in sorted(times):
        print(f"| {obj} | {g} | {dt:.1f} | {outcome} |")
    n = max(1, len(times))
    per = [t for _, _, t, _ in times]
    coacd = sum(s for _, s in decomposed)
    print(f"\nplan-grasps bench: {len(times)} (object, gripper) pairs in {total:.1f} s with "
          f"{jobs} job(s); per pair (in one process) median {np.median(per) if per else 0:.1f} s "
          f"(goal {GOAL_S:.0f} s), max {max(per, default=0.0):.1f} s; "
          f"{(total - coacd / max(jobs, 1)) / n:.1f} s per pair of wall time on {jobs} job(s)"
          + (" less the decompositions" if decomposed else ""))
    if decomposed:
        print(f"plan-grasps bench: CoACD (cold) for {len(decomposed)} object(s): {coacd:.0f} s of "
              f"process time (median {np.median([s for _, s in decomposed]):.0f} s, max "
              f"{max(s for _, s in decomposed):.0f} s), inside the {total:.0f} s above")


def _flow(value: Any) -> str:
    if isinstance(value, list):
        return "[" + ", ".join(_flow(v) for v in value) + "]"
    if isinstance(value, float):
        return repr(round(value, 4))
    return str(value)


def _entry_line(entry: dict[str, Any]) -> str:
    return "{" + ", ".join(f"{k}: {_flow(v)}" for k, v in entry.items()) + "}"


def write_grasps_yaml(path: Path, dataset: str, results: list[tuple[Any, bool]],
                      bad: dict[int, str] | None = None) -> None:
    """The chosen grasps in reference_grasps/*.yaml's format, how each was chosen as comments."""
    from ..grasp_synthesis import PROBE

    lines = [f"# Reference grasps synthesised from the meshes by `grasp-eval plan-grasps` for "
             f"dataset {dataset}.",
             "# Same format as reference_grasps/*.yaml (its header explains the keys): an entry",
             "# can be copied there. Each was simulated at zero error; `probe` is the share of the",
             f"# {len(PROBE)}-perturbation robustness probe that also succeeds (" +
             ", ".join(n for n, _, _ in PROBE[:2]) + ", ..., " + PROBE[-1][0] + ";",
             "# grasp_synthesis.PROBE), `rest` the resting pose it assumes (the object's",
             "# canonical_rpy_deg, from objects/<dataset>.yaml or the mesh's most stable pose).",
             f"dataset: {dataset}", "grasps:"]
    for obj, problem in sorted((bad or {}).items()):
        lines.append(f"  # object {obj} not planned: {problem}")
    by_obj: dict[int, list[Any]] = {}
    for res, _ in results:
        by_obj.setdefault(res.obj_id, []).append(res)
    for obj in sorted(by_obj):
        lines.append(f"  {obj}:")
        for res in by_obj[obj]:
            rest = ", ".join(f"{a:.1f}" for a in res.rest_rpy_deg)
            g = res.geometry or {}
            found = (f"{g.get('pairs', '?')} contact pairs, {res.n_candidates} collision-free "
                     f"candidates, {len(res.simulated)} simulated")
            if res.entry is None:
                lines.append(f"    # {found}, none succeeds; rest [{rest}]; planned in {res.plan_s} s")
                reason = str(res.infeasible).replace('"', "'")
                lines.append(f'    {res.gripper}: {{infeasible: "{reason}"}}')
                continue
            c = res.chosen
            failed = [n for n, _, _ in PROBE if n not in c.get("perturbations_ok", [])]
            partial = c.get("probe_trials", len(PROBE)) < len(PROBE)
            lines.append(f"    # {c['family']} approach, chosen of {found} "
                         f"({sum(r['success'] for r in res.simulated)} ok at zero error); probe "
                         f"{c['robustness']:.0%}"
                         + (f" (fails: {', '.join(failed)})" if failed and not partial else "")
                         + f"; geometric probe {c.get('geometric_probe', float('nan')):.0%}"
                         + f"; lever {c['lever_mm']} mm"
                         + (f"; width {c['width_mm']} mm, antipodal {c['antipodal']}" if "width_mm" in c else "")
                         + f"; rest [{rest}]; planned in {res.plan_s} s")
            lines.append(f"    {res.gripper}: {_entry_line(res.entry)}")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
