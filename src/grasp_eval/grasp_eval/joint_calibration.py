"""Calibration against both targets: the accurate estimators' published trials (one per
fold, held out as in mujoco_grasp_sim.calibration) and the paper's large-error rows
(large_error.py: DOPE and NCF, their success rates on drawn errors).

The held-out protocol is the calibration's, with one change: every choice (per gripper the
global setting, per cell the placement) maximises the tuning part's agreement less the
mean |simulated - published| success rate of the large-error target rows of the same
cells, under the same candidate (calibration.TargetGap). Neither target is the held-out
part: that is the other accurate estimator's trials, scored per trial beside the constant
and the threshold rule; and the EPOS rows (role "check", errors drawn the same way) are
simulated under each fold's choices and compared with their published rates, never fitted,
and so are the target rows drawn afresh (the next seed): the fitted rows' figures are
in-sample, the fresh ones say what the choices are worth. The same rows are scored with the
choices of the calibration alone (accurate trials only), so the report says what the
large-error target changed.

    python -m grasp_eval.joint_calibration --published DIR --dataset ycbv --dataset-dir BOP_DIR
        --out FILE.json [--per-cell 25] [--target-per-cell 30] [--seed S] [--jobs J]
        [--objects 5,12] [--gripper parallel,underactuated] [--config OVERRIDES.yaml]
    python -m grasp_eval.joint_calibration --markdown FILE.json

Trials go to FILE.json.trials.jsonl as they finish; an interrupted run resumes from it.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from grasp_eval_core.errors import InputError

from . import check_cli, large_error


START = "as_configured/reference"  # calibration.candidate_name: the designed grasps as configured


def simulated_rates(rows: list[dict[str, Any]]) -> dict[tuple[str, str, int, str], float]:
    """(candidate, paper row's estimator, obj_id, gripper) -> simulated success rate of
    drawn large-error rows."""
    by: dict[tuple[str, str, int, str], list[int]] = {}
    for r in rows:
        key = (r["candidate"], large_error.row_estimator(r["estimator"]), r["obj_id"], r["gripper"])
        by.setdefault(key, []).append(r["sim"])
    return {k: float(np.mean(v)) for k, v in by.items()}


def target_gap_of(rows: list[dict[str, Any]], rates: dict[tuple[str, int, str], float]):
    """calibration.TargetGap over simulated large-error rows: for a candidate and cells, the
    mean over the paper rows of those cells of |simulated rate - published rate| (None: no
    row of those cells was simulated under the candidate)."""
    sim = simulated_rates(rows)

    def gap(candidate: str, cells: Sequence[tuple[int, str]]) -> float | None:
        wanted = set(cells)
        gaps = [abs(sim[(candidate, est, obj, grip)] - rate) for (est, obj, grip), rate in rates.items()
                if (obj, grip) in wanted and (candidate, est, obj, grip) in sim]
        return float(np.mean(gaps)) if gaps else None

    return gap


def _rates(rows: list[large_error.PaperRow]) -> dict[tuple[str, int, str], float]:
    return {(r.estimator, r.obj_id, g): v for r in rows for g, v in r.success.items() if v is not None}


def _cell_rates(rows: list[dict[str, Any]], rates: dict[tuple[str, int, str], float],
                chosen: dict[tuple[int, str], str], names: dict[int, str] | None = None) -> list[dict[str, Any]]:
    """Per large-error row and gripper: published rate, simulated under ``chosen`` (the
    candidate per cell) and under the designed grasp as configured (the start)."""
    sim = simulated_rates(rows)
    return [{"estimator": est, "obj_id": obj, "object": (names or {}).get(obj, str(obj)),
             "gripper": grip, "published": rate, "candidate": chosen.get((obj, grip)),
             "start": sim.get((START, est, obj, grip)),
             "chosen": sim.get((chosen.get((obj, grip)), est, obj, grip))}
            for (est, obj, grip), rate in sorted(rates.items())]


def main(argv: list[str] | None = None) -> int:
    p = check_cli.parser("grasp_eval.joint_calibration", __doc__)
    p.add_argument("--per-cell", type=int, default=25, help="accurate trials per estimator and cell")
    p.add_argument("--target-per-cell", type=int, default=30, help="drawn trials per large-error row")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--objects", default="", help="comma-separated object ids (default: all study objects)")
    p.add_argument("--gripper", default="parallel,underactuated", help="comma-separated grippers")
    args = p.parse_args(argv)

    def compute() -> dict[str, Any]:
        from mujoco_grasp_sim import calibration as cal

        over = check_cli.overrides(args)
        objects = check_cli.object_ids(args.objects)
        grippers = check_cli.grippers(args.gripper)
        paper = large_error.paper_rows(args.dataset, grippers=grippers, objects=objects)
        targets = [r for r in paper if r.role == "target"]
        checks = [r for r in paper if r.role == "check"]
        if not targets:
            raise InputError(f"no large-error target rows for {args.dataset} in {large_error.ROWS_FILE.name}; "
                             "the calibration alone applies (python -m mujoco_grasp_sim.calibration)")
        t0 = time.perf_counter()
        published = [t for t in cal.published_trials(args.published, args.dataset, grippers)
                     if not objects or t.obj_id in objects]
        sample = cal.subsample(published, args.per_cell, args.seed)
        drawn_t = large_error.synthetic_trials(targets, published, args.dataset_dir,
                                               args.target_per_cell, args.seed)
        drawn_c = large_error.synthetic_trials(checks, published, args.dataset_dir,
                                               args.target_per_cell, args.seed)
        # the target rows drawn again (another seed): the fitted rows' figures are in-sample,
        # these say what the choices are worth on errors they were not chosen on
        drawn_f = large_error.synthetic_trials(targets, published, args.dataset_dir,
                                               args.target_per_cell, args.seed + 1)
        fit_names, fresh_names = {t.estimator for t in drawn_t}, {t.estimator for t in drawn_f}
        check_names = {t.estimator for t in drawn_c}
        estimators = sorted({t.estimator for t in sample})
        checkpoint = Path(f"{args.out}.trials.jsonl")

        def run(tasks: list[tuple[Any, str]]) -> list[dict[str, Any]]:
            tasks = list({cal.trial_key(*task): task for task in tasks}.values())
            return cal.run_trials(tasks, args.dataset_dir, args.jobs, checkpoint, over)

        # Phase 1: every global setting, designed grasps, on both targets.
        ref = [cal.candidate_name(g, "reference") for g in cal.GLOBAL_CANDIDATES]
        tasks = [(t, c) for t in sample + drawn_t for c in ref]
        rows = run(tasks)
        rates_t, rates_c = _rates(targets), _rates(checks)
        names = {r.obj_id: r.name for r in paper}

        def split(rs: list[dict[str, Any]]) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
            """The accurate estimators' rows, and the drawn rows the choices are made on."""
            return ([r for r in rs if "~synthetic~" not in r["estimator"]],
                    [r for r in rs if r["estimator"] in fit_names])

        # Phase 2: the placements under every setting some fold chose, with or without the target.
        accurate, synth = split(rows)
        gap = target_gap_of(synth, rates_t)
        settings = {(grip, g) for est in estimators for tg in (None, gap)
                    for grip, g in cal.chosen_settings(accurate, est, tg).items()}
        tasks += [(t, cal.candidate_name(g, pl)) for t in sample + drawn_t for grip, g in settings
                  if t.gripper == grip for pl in cal.PLACEMENTS]
        accurate, synth = split(run(tasks))
        gap = target_gap_of(synth, rates_t)
        folds = {"joint": [cal.holdout(accurate, published, est, gap) for est in estimators],
                 "accurate_only": [cal.holdout(accurate, published, est) for est in estimators]}
        # Phase 3: the EPOS check rows and the target rows drawn afresh, under each fold's
        # choices (and the start), never fitted.
        chosen_all = {(variant, f["tune_on"]): {(c["obj_id"], c["gripper"]): c["chosen"] for c in f["cells"]}
                      for variant, fs in folds.items() for f in fs}
        for t in drawn_c + drawn_f:
            chosen_here = {ch[(t.obj_id, t.gripper)] for ch in chosen_all.values() if (t.obj_id, t.gripper) in ch}
            tasks += [(t, c) for c in sorted({START} | chosen_here)]
        final = run(tasks)
        accurate, synth = split(final)
        fresh = [r for r in final if r["estimator"] in fresh_names]
        check_rows = [r for r in final if r["estimator"] in check_names]
        report: dict[str, Any] = {"dataset": args.dataset, "per_cell": args.per_cell,
                                  "target_per_cell": args.target_per_cell, "seed": args.seed,
                                  "overrides": over, "estimators": estimators, "variants": {}}
        for variant, fs in folds.items():
            report["variants"][variant] = []
            for f in fs:
                chosen = chosen_all[(variant, f["tune_on"])]
                report["variants"][variant].append({
                    "fold": f, "targets": _cell_rates(synth, rates_t, chosen, names),
                    "targets_fresh": _cell_rates(fresh, rates_t, chosen, names),
                    "checks": _cell_rates(check_rows, rates_c, chosen, names)})
        report["wall_s"] = time.perf_counter() - t0
        return report

    return check_cli.run(p, args, "joint_calibration", compute, markdown)


def _gap_summary(cells: list[dict[str, Any]], key: str) -> str:
    gaps = [abs(c[key] - c["published"]) for c in cells if c[key] is not None]
    if not gaps:
        return "–"
    # (no "|" inside a table cell: it would split the column)
    return f"{sum(g <= large_error.WITHIN for g in gaps)}/{len(gaps)} within {large_error.WITHIN}, " \
           f"mean abs. gap {float(np.mean(gaps)):.3f}"


def markdown(report: dict[str, Any]) -> str:
    lines = [f"### {report['dataset']}: choices on both targets against the accurate trials alone",
             "", "| choices made on | tuned on → scored on | simulator | constant | threshold rule "
             "| target rows (fitted) start → chosen | target rows drawn afresh start → chosen "
             "| EPOS check rows start → chosen |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    labels = {"joint": "accurate trials + large-error target", "accurate_only": "accurate trials only"}
    for variant, folds in report["variants"].items():
        for v in folds:
            f = v["fold"]
            held = [e for e in report["estimators"] if e != f["tune_on"]]
            pooled = f["pooled"]
            lines.append(
                f"| {labels.get(variant, variant)} | {f['tune_on']} → {', '.join(held)} | "
                + " | ".join(f"{pooled[k]['agreement']:.2f} / {pooled[k]['kappa']:.2f}"
                             for k in ("sim", "constant", "threshold"))
                + f" | {_gap_summary(v['targets'], 'start')} → {_gap_summary(v['targets'], 'chosen')}"
                + f" | {_gap_summary(v.get('targets_fresh', []), 'start')} → "
                  f"{_gap_summary(v.get('targets_fresh', []), 'chosen')}"
                + f" | {_gap_summary(v['checks'], 'start')} → {_gap_summary(v['checks'], 'chosen')} |")
    joint = report["variants"].get("joint", [])
    for v in joint:
        lines += ["", f"Per row, tuned on {v['fold']['tune_on']} (published / start / chosen, the "
                  "candidate chosen for the cell):", "",
                  "| estimator | role | object | gripper | published | start | chosen | candidate |",
                  "| --- | --- | --- | --- | ---: | ---: | ---: | --- |"]
        for role, cells in (("target", v["targets"]), ("target, drawn afresh", v.get("targets_fresh", [])),
                            ("check", v["checks"])):
            for c in cells:
                fmt = lambda x: "–" if x is None else f"{x:.3f}"  # noqa: E731
                lines.append(f"| {c['estimator']} | {role} | {c.get('object', c['obj_id'])} | {c['gripper']} | "
                             f"{c['published']:.3f} | {fmt(c['start'])} | {fmt(c['chosen'])} | "
                             f"{c['candidate'] or '–'} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.exit(main())
