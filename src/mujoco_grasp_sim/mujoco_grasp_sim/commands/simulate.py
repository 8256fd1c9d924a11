"""``./grasp-eval simulate``: run every pose pair of a trials table through the simulator.

Rows are trials keyed by (estimator, dataset, scene, image, object, instance, gripper).
A row whose gripper is one of the asked grippers is simulated; a row for another known
gripper is skipped; a row whose gripper is ``any`` is a pose pair not yet assigned to a
gripper and becomes one trial per asked gripper. Results go to TRIALS_OUT.csv one durable
row at a time: a killed run, restarted with the same arguments, neither redoes nor
duplicates a finished trial. N worker processes each build their own models. Rows of
another dataset than --dataset's are skipped (with a note on stderr).
"""
from __future__ import annotations

import argparse
import multiprocessing as mp
import sys
import time
from pathlib import Path
from typing import Any


from grasp_eval_core.errors import InputError
from grasp_eval_core.trials import final_dev_mm_from_m
from grasp_eval_core.study import GRIPPERS

UNASSIGNED = "any"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("trials", type=Path, metavar="TRIALS.csv")
    parser.add_argument("--dataset", type=Path, required=True, help="BOP dataset folder (meshes)")
    parser.add_argument("--out", type=Path, required=True, metavar="TRIALS_OUT.csv")
    parser.add_argument("--gripper", default=",".join(GRIPPERS),
                        help="comma-separated grippers to simulate (default: both)")
    parser.add_argument("--jobs", type=int, default=1, help="worker processes")


def parse_grippers(text: str) -> tuple[str, ...]:
    grippers = tuple(g.strip() for g in text.split(",") if g.strip())
    bad = [g for g in grippers if g not in GRIPPERS]
    if bad or not grippers:
        raise InputError(f"--gripper: unknown gripper(s) {', '.join(bad) or '(none)'}; "
                         f"known: {', '.join(GRIPPERS)}")
    return grippers


def select(rows: list[Any], grippers: tuple[str, ...], source: Path) -> list[Any]:
    """The trials to run: asked grippers kept, 'any' expanded, other grippers skipped."""
    todo = []
    for i, row in enumerate(rows, start=2):  # line 1 is the header
        if row.gripper == UNASSIGNED:
            todo.extend(row.with_outcome(gripper=g) for g in grippers)
        elif row.gripper in grippers:
            todo.append(row)
        elif row.gripper not in GRIPPERS:
            raise InputError(f"unknown gripper {row.gripper!r} (known: {', '.join(GRIPPERS)}, "
                             f"or {UNASSIGNED!r})", source=source, line=i)
    return todo


_STATE: dict[str, Any] = {}


def _init(dataset_dir: str) -> None:
    _STATE.clear()
    _STATE["dataset_dir"] = dataset_dir


def _runner(gripper: str) -> Any:
    key = f"runner_{gripper}"
    if key not in _STATE:
        from grasp_eval_core.bop import BopDataset

        from ..grasp_source import runner_and_grasps

        if "dataset" not in _STATE:
            _STATE["dataset"] = BopDataset(Path(_STATE["dataset_dir"]), models_only=True)
        _STATE[key] = runner_and_grasps(_STATE["dataset"], gripper)
    return _STATE[key]


def simulate_row(row: Any) -> tuple[Any, float]:
    """The row with its simulated outcome, and the trial's wall time."""
    T_gt, T_est = row.T_gt_mm.copy(), row.T_est_mm.copy()
    T_gt[:3, 3] /= 1000.0
    T_est[:3, 3] /= 1000.0
    runner, grasps = _runner(row.gripper)
    out = runner.run(grasps.get(row.obj_id), T_gt, T_est)
    return row.with_outcome(success=bool(out.success), fail_stage=out.fail_stage,
                            final_dev_mm=final_dev_mm_from_m(out.final_dev_m)), out.wall_time_s


def run(args: argparse.Namespace) -> int:
    from grasp_eval_core.trials import TrialsWriter, read_trials

    grippers = parse_grippers(args.gripper)
    if not args.dataset.is_dir():
        raise InputError("dataset folder not found", source=args.dataset)
    if args.jobs < 1:
        raise InputError(f"--jobs must be at least 1 (got {args.jobs})")
    if args.out.resolve() == args.trials.resolve():
        raise InputError("--out must not be the input table", source=args.out)
    from grasp_eval_core.bop import BopDataset

    name = BopDataset(args.dataset, models_only=True).name
    rows = read_trials(args.trials)
    other = sorted({r.dataset for r in rows if r.dataset != name})
    if other:  # never simulate one dataset's poses with another's meshes
        n_other = sum(r.dataset != name for r in rows)
        print(f"simulate: skipping {n_other} rows of dataset(s) {', '.join(other)} "
              f"(--dataset is {name!r})", file=sys.stderr)
    todo = [r for r in select(rows, grippers, args.trials) if r.dataset == name]
    _check_reference_grasps(todo, args.dataset, args.jobs)
    with TrialsWriter(args.out) as writer:
        pending = [r for r in todo if not writer.has(r.id)]
        done_before = len(todo) - len(pending)
        print(f"simulate: {len(todo)} trials ({done_before} already in {args.out}), "
              f"{len(pending)} to run on {args.jobs} process(es)", file=sys.stderr)
        t0 = time.perf_counter()
        last = t0
        n_ok = 0
        results = _results(pending, args.jobs, str(args.dataset))
        for i, (row, _wall) in enumerate(results, start=1):
            writer.write(row)
            n_ok += bool(row.success)
            now = time.perf_counter()
            if now - last > 5.0 or i == len(pending):
                rate = i / (now - t0)
                eta = (len(pending) - i) / rate if rate > 0 else float("nan")
                print(f"simulate: {i}/{len(pending)} done, {n_ok} succeeded, "
                      f"{rate:.2f} trials/s, ETA {eta:.0f} s", file=sys.stderr)
                last = now
    return 0


def _results(rows: list[Any], jobs: int, dataset_dir: str):  # type: ignore[no-untyped-def]
    if jobs == 1 or len(rows) <= 1:
        _init(dataset_dir)
        for row in rows:
            yield simulate_row(row)
        return
    ctx = mp.get_context("spawn")  # fresh interpreters: no state shared with the parent
    with ctx.Pool(jobs, initializer=_init, initargs=(dataset_dir,)) as pool:
        yield from pool.imap(simulate_row, rows, chunksize=1)


def _check_reference_grasps(rows: list[Any], dataset_dir: Path, jobs: int) -> None:
    """Before any work: every object of the table has a model; uncached collision parts are
    computed and those without a hand-made reference grasp get a synthesised one, here once
    (a notice line each), so the worker processes find them in the cache."""
    from grasp_eval_core.bop import BopDataset

    from ..readiness import check_can_simulate

    check_can_simulate(BopDataset(dataset_dir, models_only=True).name, {r.obj_id for r in rows},
                       sorted({r.gripper for r in rows}), dataset_dir=dataset_dir, jobs=jobs)
