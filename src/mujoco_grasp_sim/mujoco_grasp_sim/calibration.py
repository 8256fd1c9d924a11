"""Calibration against reality, held out: our trials on the authors' published pose pairs.

The authors (Joyce et al.) published, per estimator and object, the GT and estimated poses
of every true-positive detection (``pose_data_*.npz``, metres) and the outcome of their
own MuJoCo trial with each gripper (``*-results.txt``). This runs our simulator on the same
pose pairs and compares outcome by outcome.

The protocol cannot flatter itself:
- a cell is (dataset, object, gripper); the published data has two estimators per cell,
  ZebraPose and GDRNPP: one is the tuning part, the other the held-out part, then the
  other way round (two folds);
- two things are tuned, both on the tuning part only: per gripper one global physical
  setting (``GLOBAL_CANDIDATES``: the grip force as configured, or weaker; the authors'
  hands are not published, and a weaker grip is what the public MuJoCo Franka model
  has), chosen by the pooled agreement of the gripper's cells; then per cell which of
  six reference-grasp placements (``PLACEMENTS``: as designed, moved 5 mm deeper,
  5 or 15 mm shallower along the approach, or 5 mm to either side along the closing axis)
  agrees best. The held-out part is then scored with
  those choices, never seen by them. "As designed": a shipped grasp that carries a
  placement adopted from an earlier calibration (``calibrated_offset_mm``, chosen on both
  estimators' data) is moved back to its design first, so that choice cannot leak in;
- beside it, on the same held-out trials, two baselines fitted on the tuning part: the
  constant predictor (the tuning part's majority outcome in the cell) and a threshold rule
  (success iff translation error <= a and rotation error <= b, the (a, b) that agrees best
  with the tuning part). The simulator is worth running only where it beats them;
- a choice may also be scored against a second target (``TargetGap``: the mean gap of
  success rates the calibration's trials are not part of; grasp_eval.joint_calibration
  uses the paper's large-error rows), never against the held-out part;
- and, as an upper bound and not a result, the ceiling of the per-cell choice: the
  placement that agrees best with the held-out trials themselves. Where even that misses
  a goal, no tuning of the placements can reach it.

    python -m mujoco_grasp_sim.calibration --published DIR --dataset ycbv|lmo --out FILE.json
        [--dataset-dir BOP_DIR] [--per-cell N] [--seed S] [--jobs J] [--gripper G,...]
        [--objects 1,5,...] [--no-tuning]
    python -m mujoco_grasp_sim.calibration --markdown FILE.json ...   # tables for docs/

Simulated trials are appended to ``FILE.json.trials.jsonl`` as they finish; a run that is
interrupted resumes from it without redoing a trial.
"""
from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import sys
import time
from collections import defaultdict
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Sequence

import numpy as np

from grasp_eval_core import errors
from grasp_eval_core.errors import InputError
from grasp_eval_core.se3 import make_T
from grasp_eval_core import study

from . import config as cfg

# Global settings a gripper may choose from on its tuning part (gripper YAML overrides).
# The range spans the datasheet grip (Franka Hand 70 N continuous; our tendon hand 60 N) down
# to the few newtons of a soft position servo (the public MuJoCo Franka model's ~100 N/m
# servo squeezes a 70 mm object with ~7 N).
GLOBAL_CANDIDATES: dict[str, dict[str, dict[str, Any]]] = {
    "as_configured": {},
    "grip_25N": {"parallel": {"actuator": {"force_limit_n": 25.0}},
                 "underactuated": {"actuator": {"max_tendon_force_n": 25.0}}},
    "grip_10N": {"parallel": {"actuator": {"force_limit_n": 10.0}},
                 "underactuated": {"actuator": {"max_tendon_force_n": 10.0}}},
}
# Reference-grasp placements a cell may choose from on its tuning part: the hand moved by
# this offset (mm) in its own frame (z: along the approach, +: deeper into the object; y:
# along the closing axis). Why sideways too: the published outcomes of some cells depend
# on the sign of the error (e.g. the mustard bottle with the Franka Hand fails when the
# estimate is off towards +y of the model), which a grasp centred between the fingers
# cannot show and a grasp nearer one side does.
PLACEMENTS: dict[str, tuple[float, float, float]] = {
    "reference": (0.0, 0.0, 0.0), "deeper_5mm": (0.0, 0.0, 5.0), "shallower_5mm": (0.0, 0.0, -5.0),
    "shallower_15mm": (0.0, 0.0, -15.0), "closing_+5mm": (0.0, 5.0, 0.0),
    "closing_-5mm": (0.0, -5.0, 0.0)}
# Not a candidate: the grasps as shipped (with any placement an earlier calibration adopted),
# as `grasp-eval run` uses them; for checks of the simulator as it is (large_error.py).
AS_WRITTEN = "as_written"


def candidate_name(setting: str, placement: str) -> str:
    """A simulated variant: global setting and placement, e.g. ``grip_25N/deeper_5mm``."""
    return f"{setting}/{placement}"


def _agreement(rows: Iterable[dict[str, Any]]) -> float:
    rows = list(rows)
    return float(np.mean([r["sim"] == r["published"] for r in rows])) if rows else -1.0


# A second target a choice may be scored on besides the tuning part's agreement: for a
# candidate and some (obj_id, gripper) cells, the mean |simulated - published| success rate
# of rows whose trials are not the calibration's (grasp_eval.joint_calibration: the paper's
# large-error rows); None where it has no row of those cells.
TargetGap = Callable[[str, Sequence[tuple[int, str]]], "float | None"]


def _score(agreement: float, candidate: str, cells: Sequence[tuple[int, str]],
           target_gap: TargetGap | None) -> float:
    """What a choice maximises: the tuning part's agreement, less the target's mean |gap|
    (one unit of gap costs one unit of agreement) where there is a target."""
    gap = target_gap(candidate, cells) if target_gap is not None and agreement >= 0 else None
    return agreement if gap is None else agreement - gap


def chosen_settings(rows: list[dict[str, Any]], tune_on: str,
                    target_gap: TargetGap | None = None) -> dict[str, str]:
    """Per gripper, the global setting whose reference placement agrees best with the
    tuning part, pooled over the gripper's cells (less ``target_gap``'s mean |gap| of those
    cells, if given; ties: GLOBAL_CANDIDATES order)."""
    out = {}
    for grip in sorted({r["gripper"] for r in rows}):
        tune = [r for r in rows if r["gripper"] == grip and r["estimator"] == tune_on]
        cells = sorted({(r["obj_id"], grip) for r in tune})
        agree = {g: _agreement(r for r in tune if r["candidate"] == candidate_name(g, "reference"))
                 for g in GLOBAL_CANDIDATES}
        score = {g: _score(a, candidate_name(g, "reference"), cells, target_gap)
                 for g, a in agree.items()}
        out[grip] = max((g for g in agree if agree[g] >= 0),
                        key=lambda g: (score[g], -list(GLOBAL_CANDIDATES).index(g)))
    return out


@dataclass
class PublishedTrial:
    estimator: str
    obj_id: int
    gripper: str
    index: int  # 0-based row in the npz
    T_gt: np.ndarray  # camera-from-model, metres
    T_est: np.ndarray
    success: int
    te_mm: float  # the authors' errors (symmetry-aware), for the threshold baseline
    re_deg: float


def published_trials(root: Path, dataset: str = "ycbv",
                     grippers: tuple[str, ...] = cfg.GRIPPERS) -> list[PublishedTrial]:
    """Every published (pose pair, gripper, outcome) of a dataset's study objects.

    The authors' layout is read by grasp_eval_core.published.read_published (the one reader);
    ``index`` is the pose pair's row within its (estimator, object) file.
    """
    from grasp_eval_core.published import read_published

    objects = study.STUDY_OBJECTS[dataset]
    trials: list[PublishedTrial] = []
    seen: dict[tuple[str, int, str], int] = defaultdict(int)
    for row in read_published(root):
        if row.dataset != dataset or row.obj_id not in objects or row.gripper not in grippers:
            continue
        k = seen[(row.estimator, row.obj_id, row.gripper)]
        seen[(row.estimator, row.obj_id, row.gripper)] += 1
        T_gt, T_est = row.T_gt_mm, row.T_est_mm
        T_gt[:3, 3] *= 1e-3
        T_est[:3, 3] *= 1e-3
        trials.append(PublishedTrial(row.estimator, row.obj_id, row.gripper, k, T_gt, T_est,
                                     int(bool(row.success)), float(row.te_mm), float(row.re_deg)))
    return trials


def subsample(trials: list[PublishedTrial], per_cell: int, seed: int) -> list[PublishedTrial]:
    """At most ``per_cell`` random trials per (estimator, object, gripper), fixed seed."""
    if per_cell <= 0:
        return trials
    cells: dict[tuple, list[PublishedTrial]] = defaultdict(list)
    for t in trials:
        cells[(t.estimator, t.obj_id, t.gripper)].append(t)
    out = []
    for key in sorted(cells):
        rows = cells[key]
        # one generator per cell, seeded by the cell itself: a cell's sample does not depend
        # on which other cells (grippers, estimators) are in the run
        est, obj, grip = key
        rng = np.random.default_rng([seed, obj, sum(map(ord, est)), sum(map(ord, grip))])
        pick = rng.choice(len(rows), size=min(per_cell, len(rows)), replace=False)
        out.extend(rows[i] for i in sorted(pick))
    return out


# --- agreement statistics (pure) ------------------------------------------------------

def cohen_kappa(a: Sequence[int], b: Sequence[int]) -> float:
    """Cohen's kappa of two binary labelings; NaN where chance agreement is 1 (one class)."""
    a, b = np.asarray(a, dtype=bool), np.asarray(b, dtype=bool)
    if len(a) == 0:
        return float("nan")
    p_o = float(np.mean(a == b))
    pa, pb = float(a.mean()), float(b.mean())
    p_e = pa * pb + (1 - pa) * (1 - pb)
    return float("nan") if p_e >= 1.0 else (p_o - p_e) / (1.0 - p_e)


def fit_threshold_rule(te_mm: Sequence[float], re_deg: Sequence[float],
                       success: Sequence[int]) -> tuple[float, float]:
    """(a, b) maximising agreement of "success iff te <= a and re <= b" with ``success``.

    Thresholds range over the observed errors and infinity (ties: the larger thresholds,
    so an all-success part gives the rule "always success").
    """
    te, re = np.asarray(te_mm, float), np.asarray(re_deg, float)
    y = np.asarray(success, dtype=bool)
    best, best_ab = -1.0, (float("inf"), float("inf"))
    for a in np.append(np.unique(te), np.inf)[::-1]:
        ok_t = te <= a
        for b in np.append(np.unique(re), np.inf)[::-1]:
            agree = float(np.mean((ok_t & (re <= b)) == y)) if len(y) else 0.0
            if agree > best + 1e-12:
                best, best_ab = agree, (float(a), float(b))
    return best_ab


def _scores(pred: np.ndarray, truth: np.ndarray) -> dict[str, float]:
    return {"agreement": float(np.mean(pred == truth)) if len(truth) else float("nan"),
            "kappa": cohen_kappa(pred, truth), "rate": float(np.mean(pred)) if len(pred) else float("nan")}


def _best_placement(rows: list[dict[str, Any]], names: dict[str, str],
                    cell: tuple[int, str] | None = None,
                    target_gap: TargetGap | None = None) -> tuple[str, float]:
    """The placement whose candidate (``names[placement]``) agrees best with ``rows`` (less
    ``target_gap`` of ``cell``, if given), and its agreement (ties: PLACEMENTS order;
    placements not simulated on them are skipped)."""
    agree = {p: _agreement(r for r in rows if r["candidate"] == c) for p, c in names.items()}
    score = {p: _score(a, names[p], [cell] if cell else [], target_gap if cell else None)
             for p, a in agree.items()}
    best = max((p for p in agree if agree[p] >= 0),
               key=lambda p: (score[p], -list(PLACEMENTS).index(p)))
    return best, agree[best]


def holdout(rows: list[dict[str, Any]], published: list[PublishedTrial], tune_on: str,
            target_gap: TargetGap | None = None) -> dict[str, Any]:
    """One fold: tune on estimator ``tune_on``, score every other estimator's sampled trials.

    ``rows``: simulated trials (estimator, obj_id, gripper, index, candidate, sim,
    published, te_mm, re_deg); ``published``: every published trial (the baselines' fit);
    ``target_gap``: a second target the choices are scored on (never the held-out part).
    """
    settings = chosen_settings(rows, tune_on, target_gap)
    by_cell: dict[tuple[int, str], list[dict]] = defaultdict(list)
    for r in rows:
        by_cell[(r["obj_id"], r["gripper"])].append(r)
    fit_rows: dict[tuple[int, str], list[PublishedTrial]] = defaultdict(list)
    for t in published:
        if t.estimator == tune_on:
            fit_rows[(t.obj_id, t.gripper)].append(t)
    cells, pooled = [], defaultdict(list)
    for (obj, grip), rs in sorted(by_cell.items()):
        tune = [r for r in rs if r["estimator"] == tune_on]
        test = [r for r in rs if r["estimator"] != tune_on]
        if not tune or not test:
            continue
        names = {p: candidate_name(settings[grip], p) for p in PLACEMENTS}
        placement, tune_agreement = _best_placement(tune, names, (obj, grip), target_gap)
        chosen = names[placement]
        # The ceiling: the placement that agrees best on the held-out trials themselves, what
        # no choice made on the tuning part can beat (an upper bound, not a result).
        best, _ = _best_placement(test, names)
        best_sim = {(r["estimator"], r["index"]): r["sim"] for r in test
                    if r["candidate"] == names[best]}
        test = sorted((r for r in test if r["candidate"] == chosen),
                      key=lambda r: (r["estimator"], r["index"]))
        # every placement is simulated on the same pose pairs: the ceiling on the same trials
        ceiling = np.array([best_sim[(r["estimator"], r["index"])] for r in test], dtype=bool)
        truth = np.array([r["published"] for r in test], dtype=bool)
        sim = np.array([r["sim"] for r in test], dtype=bool)
        fit = fit_rows[(obj, grip)]
        majority = bool(np.mean([t.success for t in fit]) >= 0.5)
        const = np.full(len(test), majority)
        a, b = fit_threshold_rule([t.te_mm for t in fit], [t.re_deg for t in fit],
                                  [t.success for t in fit])
        rule = np.array([r["te_mm"] <= a and r["re_deg"] <= b for r in test], dtype=bool)
        cell = {"obj_id": obj, "gripper": grip, "n": len(test), "chosen": chosen,
                "tune_agreement": tune_agreement, "published_rate": float(truth.mean()),
                "sim": _scores(sim, truth), "constant": _scores(const, truth),
                "threshold": _scores(rule, truth), "threshold_te_mm": a, "threshold_re_deg": b,
                "ceiling": _scores(ceiling, truth), "ceiling_placement": best}
        cells.append(cell)
        for name, pred in (("sim", sim), ("constant", const), ("threshold", rule),
                           ("ceiling", ceiling)):
            pooled[name].append((pred, truth))
    total = {}
    for name, parts in pooled.items():
        pred = np.concatenate([p for p, _ in parts])
        truth = np.concatenate([t for _, t in parts])
        total[name] = _scores(pred, truth)
    within = sum(abs(c["sim"]["rate"] - c["published_rate"]) <= 0.10 for c in cells)
    return {"tune_on": tune_on, "settings": settings, "cells": cells, "pooled": total,
            "n_cells": len(cells),
            "cells_rate_within_0.10": int(within),
            "n_trials": int(sum(c["n"] for c in cells))}


# --- running the trials -----------------------------------------------------------------

_RUNNERS: dict[tuple[str, str], Any] = {}
_WORKER_CFG: dict[str, Any] = {}


def _init_worker(dataset_dir: str, overrides: dict[str, Any]) -> None:
    if _WORKER_CFG != {"dataset_dir": dataset_dir, "overrides": overrides}:
        _RUNNERS.clear()  # built for another dataset or configuration (jobs 1: this process)
    _WORKER_CFG.update(dataset_dir=dataset_dir, overrides=overrides)


def _moved_grasps(grasps: dict[tuple[int, str], Any],
                  offset_mm: Sequence[float]) -> dict[tuple[int, str], Any]:
    """The reference grasps as designed (without the placement an earlier calibration
    adopted, ``calibrated_offset``) with the hand moved by ``offset_mm`` in its own frame."""
    def moved(ref: Any) -> Any:
        shift = np.asarray(offset_mm, dtype=float) / 1000.0 - np.asarray(ref.calibrated_offset)
        return replace(ref, T_obj_hand=ref.T_obj_hand @ make_T(np.eye(3), shift),
                       calibrated_offset=(0.0, 0.0, 0.0))

    return {k: (ref if ref.infeasible else moved(ref)) for k, ref in grasps.items()}


def _runner(gripper: str, candidate: str) -> Any:
    if (gripper, candidate) not in _RUNNERS:
        from grasp_eval_core.bop import BopDataset

        from .grasp_source import GraspSource, GraspSourceSettings
        from .trial import TrialRunner

        setting, placement = candidate.split("/")
        dataset = BopDataset(Path(_WORKER_CFG["dataset_dir"]), models_only=True)
        base, hand_made = config_settings(_WORKER_CFG["overrides"], "--config")
        gripper_over = cfg.deep_update(dict(base.gripper or {}),
                                       GLOBAL_CANDIDATES[setting].get(gripper, {}))
        runner = TrialRunner(dataset, gripper, replace(base, gripper=gripper_over))
        # the placement is an override of the grasps as written (no scene is built yet),
        # from the grasp as designed ("reference" too, where a placement was adopted)
        written = GraspSource(runner, GraspSourceSettings(hand_made=hand_made)).reference_grasps
        # the moved grasps stand for the written ones (read once, above); the rest are planned
        given = written if placement == AS_WRITTEN else _moved_grasps(written, PLACEMENTS[placement])
        moved = GraspSourceSettings(given=given, hand_made=False)
        _RUNNERS[(gripper, candidate)] = (runner, GraspSource(runner, moved, errors.notice))
    return _RUNNERS[(gripper, candidate)]


CONFIG_KEYS = ("sim", "gripper", "objects", "hand_made_grasps")


def config_settings(overrides: dict[str, Any], source: str) -> tuple[Any, bool]:
    """A ``--config`` file's TrialSettings (its keys sim, gripper, objects) and whether the
    hand-made grasps are used (``hand_made_grasps``, default true; false: every grasp is
    synthesised)."""
    from .trial import TrialSettings

    unknown = sorted(set(overrides) - set(CONFIG_KEYS))
    if unknown:
        raise InputError(f"unknown key {unknown[0]} (expected {', '.join(CONFIG_KEYS)})", source=source)
    hand_made = overrides.get("hand_made_grasps", True)
    if not isinstance(hand_made, bool):
        raise InputError(f"hand_made_grasps: expected true or false, got {hand_made!r}", source=source)
    return TrialSettings(sim=overrides.get("sim"), gripper=overrides.get("gripper"),
                         objects=overrides.get("objects")), hand_made


def trial_key(t: PublishedTrial, candidate: str) -> str:
    return f"{t.estimator}/{t.obj_id}/{t.gripper}/{t.index}/{candidate}"


def _run_one(task: tuple[PublishedTrial, str]) -> dict[str, Any]:
    t, candidate = task
    runner, grasps = _runner(t.gripper, candidate)
    out = runner.run(grasps.get(t.obj_id), t.T_gt, t.T_est)
    return {"key": trial_key(t, candidate), "estimator": t.estimator, "obj_id": t.obj_id,
            "gripper": t.gripper, "index": t.index, "candidate": candidate,
            "published": t.success, "sim": int(out.success), "fail_stage": out.fail_stage,
            "te_mm": t.te_mm, "re_deg": t.re_deg, "wall_time_s": out.wall_time_s}


def demo_dataset_dir(cache: Path | None = None) -> Path:
    """The demo dataset (YCB-V proxies), made once under the cache folder."""
    from grasp_eval_core.demo_dataset import make_demo_dataset

    root = cfg.cache_dir(cache) / "demo_dataset"
    marker = root / "ycbv" / "models" / "models_info.json"
    if marker.is_file():
        return marker.parent.parent
    return Path(make_demo_dataset(root, seed=0))


def _check_same_overrides(checkpoint: Path, overrides: dict[str, Any]) -> None:
    """A checkpoint holds the outcomes of one configuration: its overrides are kept beside
    it (``.config.json``), and a run with other overrides is refused rather than mixing in
    outcomes of another configuration."""
    side = Path(f"{checkpoint}.config.json")
    if side.is_file():
        try:
            kept = json.loads(side.read_text(encoding="utf-8"))
        except json.JSONDecodeError:
            raise InputError("not a JSON file (the overrides of its checkpoint)", source=side) from None
        if kept != json.loads(json.dumps(overrides)):
            made = f"with other --config overrides ({json.dumps(kept)})" if kept else "without --config"
            raise InputError(f"the trials in {checkpoint.name} were simulated {made}; give another --out",
                             source=side)
    elif checkpoint.is_file() and overrides:
        raise InputError(f"the trials in {checkpoint.name} were simulated without --config; "
                         "give another --out", source=checkpoint)
    else:
        side.parent.mkdir(parents=True, exist_ok=True)
        side.write_text(json.dumps(overrides), encoding="utf-8")


class SimulatorProcessDied(RuntimeError):
    """A simulator process ended without a result (killed, out of memory, a crash)."""


def _simulated(todo: list[tuple[PublishedTrial, str]], dataset_dir: Path, jobs: int,
               overrides: dict[str, Any]) -> Iterator[dict[str, Any]]:
    """Each task's row as it finishes: in this process for one job, else in ``jobs`` spawned
    processes. Spawned, not forked: a child forked from a process whose OpenMP threads
    have run (CoACD, in any earlier step of that process) hangs in its first decomposition
    (a pytest process that had decomposed a mesh waited out its 600 s timeout). The
    collision parts and synthesised grasps are made first, once, in readiness (two workers
    would otherwise decompose one object both at once). A process that dies ends the run
    with SimulatorProcessDied instead of a pool that waits for it forever."""
    if jobs <= 1 or len(todo) <= 1:
        _init_worker(str(dataset_dir), overrides)
        yield from map(_run_one, todo)
        return
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    from grasp_eval_core.bop import BopDataset

    from .readiness import check_can_simulate

    _, hand_made = config_settings(overrides, "--config")
    check_can_simulate(BopDataset(dataset_dir, models_only=True).name, {t.obj_id for t, _ in todo},
                       sorted({t.gripper for t, _ in todo}), dataset_dir=dataset_dir, jobs=jobs,
                       hand_made=hand_made)
    with ProcessPoolExecutor(min(jobs, len(todo)), mp_context=mp.get_context("spawn"),
                             initializer=_init_worker, initargs=(str(dataset_dir), overrides)) as pool:
        futures = [pool.submit(_run_one, task) for task in todo]
        try:
            for future in as_completed(futures):
                yield future.result()
        except BrokenProcessPool:
            raise SimulatorProcessDied(
                "a simulator process ended without a result (killed or out of memory?); the "
                "trials finished so far are kept and the same command resumes after them") from None
        finally:
            for future in futures:
                future.cancel()


def run_trials(tasks: list[tuple[PublishedTrial, str]], dataset_dir: Path, jobs: int,
               checkpoint: Path, overrides: dict[str, Any] | None = None) -> list[dict[str, Any]]:
    """Every task's simulated row; rows already in ``checkpoint`` (JSON lines) are reused,
    new ones appended as they finish, so an interrupted run resumes where it stopped."""
    done: dict[str, dict[str, Any]] = {}
    _check_same_overrides(checkpoint, overrides or {})
    if checkpoint.is_file():
        kept = []
        for line in checkpoint.read_text(encoding="utf-8").splitlines():
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue  # a line cut off by the interruption: that trial runs again
            done[row["key"]] = row
            kept.append(line + "\n")
        checkpoint.write_text("".join(kept), encoding="utf-8")  # without the cut-off line
    todo = [task for task in tasks if trial_key(*task) not in done]
    print(f"calibration: {len(tasks)} trials, {len(tasks) - len(todo)} already done "
          f"({checkpoint.name}), {len(todo)} to run on {jobs} process(es)", file=sys.stderr)
    if todo:
        checkpoint.parent.mkdir(parents=True, exist_ok=True)
        with open(checkpoint, "a", encoding="utf-8") as fh:
            t0 = time.perf_counter()
            for i, row in enumerate(_simulated(todo, dataset_dir, jobs, overrides or {}), 1):
                done[row["key"]] = row
                fh.write(json.dumps(row) + "\n")
                fh.flush()
                if i % 100 == 0 or i == len(todo):
                    print(f"  {i}/{len(todo)} ({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
    return [done[trial_key(*task)] for task in tasks]


def run_as_written(trials: list[PublishedTrial], dataset_dir: Path, jobs: int,
                   out: Path, overrides: dict[str, Any] | None = None) -> list[dict[str, Any]]:
    """Every trial simulated as shipped (the grasps as written, nothing tuned; or with a
    ``--config`` file's overrides), checkpointed in ``out``.trials.jsonl: the checks of
    grasp_eval.large_error and grasp_eval.error_bins."""
    return run_trials([(t, f"as_configured/{AS_WRITTEN}") for t in trials], dataset_dir, jobs,
                      Path(f"{out}.trials.jsonl"), overrides)


# --- report -------------------------------------------------------------------------------

def _fmt(x: float) -> str:
    return "–" if x != x else f"{x:.2f}"  # NaN (kappa of a one-class cell)


def markdown(report: dict[str, Any]) -> str:
    """The held-out tables of one calibration report, for docs/calibration.md."""
    lines = [f"### {report['dataset']} on {report['meshes']} ({report['n_sampled']} sampled "
             f"pose pairs x gripper, {report['per_cell']} per estimator and cell, seed "
             f"{report['seed']})", ""]
    for fold in report["folds"]:
        held = ", ".join(sorted({r for r in report["estimators"] if r != fold["tune_on"]}))
        p = fold["pooled"]
        chosen = ", ".join(f"{g} {v}" for g, v in sorted(fold["settings"].items()))
        lines += [f"Tuned on {fold['tune_on']} (global setting: {chosen}), held out: {held} "
                  f"({fold['n_trials']} trials). "
                  f"Pooled agreement / kappa: simulator {_fmt(p['sim']['agreement'])} / "
                  f"{_fmt(p['sim']['kappa'])}, constant {_fmt(p['constant']['agreement'])} / "
                  f"{_fmt(p['constant']['kappa'])}, threshold rule "
                  f"{_fmt(p['threshold']['agreement'])} / {_fmt(p['threshold']['kappa'])}; "
                  f"cells with the success rate within 0.10: {fold['cells_rate_within_0.10']}"
                  f"/{fold['n_cells']}."
                  + (f" Ceiling of the per-cell placement (chosen on the held-out trials "
                     f"themselves): {_fmt(p['ceiling']['agreement'])} / "
                     f"{_fmt(p['ceiling']['kappa'])}." if "ceiling" in p else ""), "",
                  "| object | gripper | n | theirs | ours | agree | kappa | const agree | rule agree "
                  "| rule kappa | rule (te mm, re deg) | grasp chosen |",
                  "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
        for c in fold["cells"]:
            a, b = c["threshold_te_mm"], c["threshold_re_deg"]
            rule = "always" if a == float("inf") and b == float("inf") else f"{a:.1f}, {b:.1f}"
            lines.append(f"| {c['obj_id']} | {c['gripper']} | {c['n']} | {c['published_rate']:.2f} "
                         f"| {c['sim']['rate']:.2f} | {_fmt(c['sim']['agreement'])} "
                         f"| {_fmt(c['sim']['kappa'])} | {_fmt(c['constant']['agreement'])} "
                         f"| {_fmt(c['threshold']['agreement'])} | {_fmt(c['threshold']['kappa'])} "
                         f"| {rule} | {c['chosen']} |")
        lines.append("")
    return "\n".join(lines)


def report_markdown(path: Path, markdown_of: Callable[[dict[str, Any]], str]) -> str:
    """The tables of a finished report file (``--markdown FILE`` of the check commands): an
    unreadable file, or one that is not such a report, is an InputError naming it."""
    try:
        report = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"not a report: {exc}", source=path) from None
    try:
        return markdown_of(report)
    except KeyError as exc:
        problem = f"no {exc} key"
    except (TypeError, IndexError, AttributeError) as exc:
        problem = f"unexpected layout ({exc})"
    raise InputError(f"not a report of this command: {problem}", source=path)


def main(argv: list[str] | None = None) -> int:
    try:
        return _main(argv)
    except InputError as exc:  # bad input: one line naming it, never a traceback
        print(f"calibration: error: {exc}", file=sys.stderr)
        return 2
    except SimulatorProcessDied as exc:
        print(f"calibration: error: {exc}", file=sys.stderr)
        return 1


def _main(argv: list[str] | None) -> int:
    ap = argparse.ArgumentParser(prog="python -m mujoco_grasp_sim.calibration", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--markdown", type=Path, nargs="+", metavar="REPORT.json",
                    help="print the held-out tables of finished reports and exit")
    ap.add_argument("--published", type=Path, help="the joyce2025 folder")
    ap.add_argument("--dataset", choices=sorted(study.STUDY_OBJECTS), default="ycbv")
    ap.add_argument("--out", type=Path, help="JSON report to write")
    ap.add_argument("--per-cell", type=int, default=25,
                    help="trials per estimator and cell (0: all)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--gripper", default=",".join(cfg.GRIPPERS))
    ap.add_argument("--objects", help="comma-separated object ids (default: all study objects)")
    ap.add_argument("--no-tuning", action="store_true",
                    help="only the configuration and reference grasps as written")
    ap.add_argument("--config", type=Path, help="YAML overrides: sim, gripper, objects (TrialSettings) "
                    "and hand_made_grasps (false: synthesised grasps only)")
    ap.add_argument("--dataset-dir", type=Path, help="BOP dataset with the object meshes "
                    "(default for ycbv: the demo dataset's proxies, made under the cache)")
    ap.add_argument("--label", help="what the meshes are, for the report (default: the "
                    "dataset folder's name, or 'the demo proxies')")
    args = ap.parse_args(argv)
    if args.markdown:
        for path in args.markdown:
            print(report_markdown(path, markdown))
        return 0
    if args.published is None or args.out is None:
        ap.error("--published and --out are required (or --markdown REPORT.json)")
    grippers = tuple(g.strip() for g in args.gripper.split(",") if g.strip())
    for g in grippers:
        cfg.check_gripper(g)
    if args.dataset_dir is None and args.dataset != "ycbv":
        ap.error(f"--dataset-dir is required for {args.dataset} (no proxies: give its BOP folder)")
    overrides = cfg.load_yaml(args.config) if args.config else {}
    if args.config:
        config_settings(overrides, str(args.config))  # a bad key: named now, not in a worker
    dataset_dir = args.dataset_dir or demo_dataset_dir()
    published = published_trials(args.published, args.dataset, grippers)
    if args.objects:
        keep = {int(x) for x in args.objects.split(",")}
        published = [t for t in published if t.obj_id in keep]
    sample = subsample(published, args.per_cell, args.seed)
    estimators = sorted({t.estimator for t in sample})
    checkpoint = Path(f"{args.out}.trials.jsonl")
    t0 = time.perf_counter()
    # Phase 1: every global setting with the reference placement; phase 2: the placements
    # under the settings some fold chose (the others are never needed).
    settings = ["as_configured"] if args.no_tuning else list(GLOBAL_CANDIDATES)
    tasks = [(t, candidate_name(g, "reference")) for t in sample for g in settings]
    rows = run_trials(tasks, dataset_dir, args.jobs, checkpoint, overrides)
    if not args.no_tuning:
        chosen = {(est, grip): g for est in estimators
                  for grip, g in chosen_settings(rows, est).items()}
        tasks += [(t, candidate_name(chosen[(est, t.gripper)], p)) for t in sample
                  for est in estimators for p in PLACEMENTS if p != "reference"
                  if (est, t.gripper) in chosen]
        tasks = list({trial_key(*task): task for task in tasks}.values())
        rows = run_trials(tasks, dataset_dir, args.jobs, checkpoint, overrides)
    report = {"dataset": args.dataset, "meshes": args.label or (args.dataset_dir.name if args.dataset_dir
                                                                 else "the demo proxies"),
              "per_cell": args.per_cell, "seed": args.seed, "n_sampled": len(sample),
              "n_simulated": len(rows), "estimators": estimators, "overrides": overrides,
              "tuned": not args.no_tuning,
              "folds": [holdout(rows, published, est) for est in estimators],
              "wall_s": time.perf_counter() - t0}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=1))
    print(markdown(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
