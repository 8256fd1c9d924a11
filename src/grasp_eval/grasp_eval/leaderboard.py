"""``grasp-eval leaderboard``: the shipped reference results, and how they are rebuilt.

Without ``--build`` it prints the reference leaderboard (the published estimators, per
dataset and gripper) and where the file comes from. With ``--build`` it re-simulates the
published pose pairs with this project's reference grasps on the meshes of the given BOP
folders, both grippers:

- the paper authors' pose pairs (``--published``: ZebraPose and GDRNPP, YCB-V and LM-O),
  with their BOP toolkit MSSD / MSPD (the authors' BOP-Metrics files);
- each ``--results NAME=FILE`` (a BOP19 results CSV, e.g. the MegaPose LM-O submission),
  matched to the dataset's ground truth as a run does (``--min-visib``, the run's default),
  its MSSD / MSPD computed here (metrics_node.pose_error, equal to the BOP toolkit's).

Trials go to ``--work``/trials_<dataset>.csv one durable row at a time, so an interrupted
build resumes without redoing a trial. The cells and a note of how they were made (the
command, the code version, the simulator's fingerprint and the meshes' checksums) go to
``--out`` (default: the shipped file, metrics_node/data/leaderboard_reference.json).
"""
from __future__ import annotations

import argparse
import datetime
import hashlib
import subprocess
import sys
from pathlib import Path
from typing import Any

from grasp_eval_core.errors import InputError

REPO_ROOT = Path(__file__).resolve().parents[3]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--build", action="store_true", help="re-simulate and write the reference file")
    parser.add_argument("--published", type=Path, metavar="DIR",
                        help="the paper authors' published data (Pose-Estimates/, ...)")
    parser.add_argument("--dataset", type=Path, action="append", default=[], metavar="DIR",
                        help="BOP dataset folder with the real meshes (models/); repeat per dataset")
    parser.add_argument("--results", action="append", default=[], metavar="NAME=FILE",
                        help="a BOP19 results CSV to add as estimator NAME")
    parser.add_argument("--min-visib", type=float, default=0.5,
                        help="GT instances below this visibility are not matched (the run's default)")
    parser.add_argument("--objects", default="", help="only these object ids (comma-separated)")
    parser.add_argument("--work", type=Path, help="folder for the trials tables (resumable)")
    parser.add_argument("--out", type=Path, default=None, help="the reference file: written by --build, else read (default: the shipped one)")
    parser.add_argument("--jobs", type=int, default=1, help="simulator processes")


def _relative(text: str) -> str:
    """A command-line word with any path reduced to its last part (no machine's paths)."""
    if "=" in text and not text.startswith("-"):
        name, _, value = text.partition("=")
        return f"{name}={Path(value).name}"
    return Path(text).name if "/" in text else text


def _code_version() -> str:
    try:
        out = subprocess.run(["git", "-C", str(REPO_ROOT), "describe", "--always", "--dirty"],
                             capture_output=True, text=True, timeout=10)
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _show(path: Path | None) -> int:
    from metrics_node import leaderboard as lb

    ref = lb.read_reference(path or lb.REFERENCE_FILE)
    board = lb.reference_leaderboard(ref.cells)
    sys.stdout.write(lb.markdown_leaderboard(board))
    made = ref.made
    print(f"\nmade with: {made.get('command', '?')} (code {made.get('code_version', '?')}, "
          f"simulator fingerprint {ref.fingerprint}, {made.get('date', '?')})")
    return 0


def _published_rows(root: Path, datasets: dict[str, Any], objects: set[int]) -> list[Any]:
    from grasp_eval_core.published import read_published

    return [r for r in read_published(root) if r.dataset in datasets
            and (not objects or r.obj_id in objects)]


def _results_rows(spec: str, datasets: dict[str, Any], min_visib: float, objects: set[int],
                  grippers: tuple[str, ...]) -> list[Any]:
    """The trials of one results file: matched pose pairs with their MSSD and MSPD."""
    from metrics_node.pose_error import MetricsEngine
    from grasp_eval_core.pose_pairs import camera_k, pose_pairs_from_results

    name, _, file = spec.partition("=")
    if not name or not file:
        raise InputError(f"--results {spec!r}: expected NAME=FILE")
    path = Path(file)
    ds_name = next((d for d in datasets if f"_{d}-" in path.name), None)
    if ds_name is None:
        raise InputError(f"names none of the datasets given ({', '.join(datasets)}) as "
                         "METHOD_DATASET-SPLIT.csv", source=path)
    dataset = datasets[ds_name]
    pairs, sources = pose_pairs_from_results(dataset, [path], min_visib=min_visib, estimators=[name])
    print(f"leaderboard: {name}: {sources[0].match_summary}", file=sys.stderr)
    engine = MetricsEngine(dataset)
    rows = []
    for p in pairs:
        if objects and p.obj_id not in objects:
            continue
        e = engine.errors(p, camera_k(dataset, p))
        rows += [p.trial(g, re_deg=e["re_deg"], te_mm=e["te_mm"], te_view_mm=e["te_view_mm"],
                         add_s_mm=e["add_s_mm"], mssd_mm=e["mssd_mm"], mspd_px=e["mspd_px"])
                 for g in grippers]
    return rows


def _build(args: argparse.Namespace) -> int:
    from grasp_eval_core.bop import BopDataset
    from grasp_eval_core.study import GRIPPERS
    from grasp_eval_core.trials import TrialsWriter, read_trials
    from metrics_node import leaderboard as lb
    from mujoco_grasp_sim.commands import simulate
    from mujoco_grasp_sim.fingerprint import simulation_fingerprint

    if args.published is None and not args.results:
        raise InputError("--build needs --published DIR and/or --results NAME=FILE")
    if not args.dataset or args.work is None:
        raise InputError("--build needs --dataset DIR (each dataset's real meshes) and --work DIR")
    for d in args.dataset:
        if not d.is_dir():
            raise InputError("dataset folder not found", source=d)
    # A folder with test scenes (LM-O) also matches a results file; one with models/ only
    # (the YCB-V meshes) serves the published pairs.
    opened = [BopDataset(d, models_only=not (d / "test").is_dir()) for d in args.dataset]
    loaded = {ds.name: ds for ds in opened}
    datasets = {ds.name: d for ds, d in zip(opened, args.dataset)}
    objects = {int(o) for o in args.objects.split(",") if o.strip()}
    rows = _published_rows(args.published, loaded, objects) if args.published else []
    for spec in args.results:
        rows += _results_rows(spec, loaded, args.min_visib, objects, GRIPPERS)
    if not rows:
        raise InputError("no pose pairs of the given datasets and objects")
    args.work.mkdir(parents=True, exist_ok=True)
    metrics = {r.id: r for r in rows}  # the pose errors, whatever the trials table kept
    simulated: list[Any] = []
    for name, folder in datasets.items():
        mine = [r for r in rows if r.dataset == name]
        if not mine:
            continue
        todo = args.work / f"input_{name}.csv"
        todo.unlink(missing_ok=True)
        with TrialsWriter(todo) as w:
            for r in mine:
                w.write(r.with_outcome(success=None))
        out = args.work / f"trials_{name}.csv"
        simulate.run(argparse.Namespace(trials=todo, dataset=folder, out=out,
                                        gripper=",".join(GRIPPERS), jobs=args.jobs))
        wanted = {r.id for r in mine}
        simulated += [metrics[t.id].with_outcome(success=t.success) for t in read_trials(out)
                      if t.id in wanted]
    diameters, widths = lb.recall_scales(datasets.values())
    cells = lb.cells_from_trials(simulated, diameters, widths)
    meshes = {name: {str(o): hashlib.sha256(loaded[name].model_path(o).read_bytes()).hexdigest()
                     for o in sorted({c.obj_id for c in cells if c.dataset == name})}
              for name in datasets}
    made = {"command": " ".join(["grasp-eval", "leaderboard", *map(_relative, sys.argv[2:])]),
            "code_version": _code_version(), "date": datetime.date.today().isoformat(),
            "mesh_sha256": meshes}
    path = lb.write_reference(args.out or lb.REFERENCE_FILE, cells, simulation_fingerprint(), made)
    print(f"leaderboard: {len(cells)} cells from {len(simulated)} trials -> {path}", file=sys.stderr)
    return _show(path)


def run(args: argparse.Namespace) -> int:
    return _build(args) if args.build else _show(args.out)
