"""The grasp leaderboard: a run's estimators ranked among published ones, by grasp success and
by BOP recall, on the same objects.

A cell is one (dataset, gripper, estimator, object) with its trial count, its successes and
the sums of its pose pairs' BOP19 recalls (:class:`Cell`). The shipped reference cells (the
published estimators re-simulated with this project's reference grasps on real meshes,
``data/leaderboard_reference.json``) and a run's own cells are pooled the same way:

- rows are per (dataset, gripper), restricted to the objects the run covers there, so that
  every estimator is compared on the same objects (like for like);
- success rate and recalls are pooled over the pose pairs of those objects, as the BOP
  toolkit pools recall over the instances of a dataset;
- ranks: 1 = best, ties share the better rank (1, 1, 3), a row without a value has none.

BOP19 recall (Hodan et al., the BOP toolkit): a pose is correct under MSSD when its error is
below tau * the object's diameter, tau = 0.05, 0.10, ..., 0.50; under MSPD when it is below
tau * (image width / 640) px, tau = 5, 10, ..., 50. AR_MSSD and AR_MSPD are the recalls
averaged over the thresholds; ``ar`` is their mean. The BOP score also averages VSD, which
needs the test images' depth; the datasets may lack it, so VSD is left out and ``ar`` is
the mean of two, not three. Recall is over the pose pairs a trial was run for (matched
estimates), not over every annotated instance: a missed detection has no trial.
"""
from __future__ import annotations

import json
import math
import sys
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import astuple, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from grasp_eval_core.errors import InputError

MSSD_THRESHOLDS = tuple(round(0.05 * k, 2) for k in range(1, 11))  # x object diameter
MSPD_THRESHOLDS_PX = tuple(5.0 * k for k in range(1, 11))          # x image width / 640
REFERENCE_FILE = Path(__file__).parent / "data" / "leaderboard_reference.json"
RUN, REFERENCE = "run", "reference"


def recall_mssd(mssd_mm: float, diameter_mm: float) -> float:
    """Share of the BOP19 MSSD thresholds under which this pose is correct (0..1)."""
    return float(np.mean([mssd_mm < t * diameter_mm for t in MSSD_THRESHOLDS]))


def recall_mspd(mspd_px: float, image_width_px: float = 640.0) -> float:
    """Share of the BOP19 MSPD thresholds under which this pose is correct (0..1)."""
    r = image_width_px / 640.0
    return float(np.mean([mspd_px < t * r for t in MSPD_THRESHOLDS_PX]))


@dataclass(frozen=True)
class Cell:
    """One (dataset, gripper, estimator, object): trials, successes, summed recalls."""

    dataset: str
    gripper: str
    estimator: str
    obj_id: int
    n: int              # trials with an outcome
    n_success: int
    n_recall: int       # of them, pose pairs with both MSSD and MSPD
    sum_recall_mssd: float
    sum_recall_mspd: float

    @property
    def key(self) -> tuple[str, str, str, int]:
        return self.dataset, self.gripper, self.estimator, self.obj_id


CELL_COLUMNS = tuple(f.name for f in fields(Cell))


def cells_from_trials(rows: Iterable[Any], diameters_mm: Mapping[tuple[str, int], float],
                      image_width_px: Mapping[str, float] | None = None) -> list[Cell]:
    """The cells of a trials table. ``diameters_mm[(dataset, obj_id)]`` gives the MSSD
    thresholds; a pose pair without a diameter, MSSD or MSPD counts for success only."""
    widths = image_width_px or {}
    acc: dict[tuple[str, str, str, int], list[float]] = {}
    for r in rows:
        if r.success is None:
            continue
        a = acc.setdefault((r.dataset, r.gripper, r.estimator, int(r.obj_id)), [0, 0, 0, 0.0, 0.0])
        a[0] += 1
        a[1] += bool(r.success)
        d = diameters_mm.get((r.dataset, int(r.obj_id)))
        if d is not None and _finite(r.mssd_mm) and _finite(r.mspd_px):
            a[2] += 1
            a[3] += recall_mssd(r.mssd_mm, d)
            a[4] += recall_mspd(r.mspd_px, widths.get(r.dataset, 640.0))
    return [Cell(*k, n=int(a[0]), n_success=int(a[1]), n_recall=int(a[2]),
                 sum_recall_mssd=float(a[3]), sum_recall_mspd=float(a[4]))
            for k, a in sorted(acc.items())]


def _finite(v: float | None) -> bool:
    return v is not None and math.isfinite(v)


@dataclass(frozen=True)
class LeaderboardRow:
    """One estimator's row of one (dataset, gripper) leaderboard."""

    dataset: str
    gripper: str
    estimator: str
    source: str           # "run" (this run's estimator) or "reference" (shipped)
    n_objects: int        # of the run's objects, those this estimator has trials of
    n_trials: int
    success_rate: float
    rank_success: int | None
    ar_mssd: float
    ar_mspd: float
    ar: float
    rank_ar: int | None


LEADERBOARD_COLUMNS = tuple(f.name for f in fields(LeaderboardRow))


def competition_ranks(values: Sequence[float]) -> list[int | None]:
    """Rank 1 = highest; equal values share the better rank (1, 1, 3); NaN gets None."""
    out: list[int | None] = []
    for v in values:
        out.append(None if math.isnan(v)
                   else 1 + sum(1 for w in values if not math.isnan(w) and w > v))
    return out


def _pooled(dataset: str, gripper: str, estimator: str, source: str,
            cells: Sequence[Cell]) -> dict[str, Any]:
    n = sum(c.n for c in cells)
    n_rec = sum(c.n_recall for c in cells)
    ar_mssd = sum(c.sum_recall_mssd for c in cells) / n_rec if n_rec else math.nan
    ar_mspd = sum(c.sum_recall_mspd for c in cells) / n_rec if n_rec else math.nan
    return dict(dataset=dataset, gripper=gripper, estimator=estimator, source=source,
                n_objects=len({c.obj_id for c in cells}), n_trials=n,
                success_rate=sum(c.n_success for c in cells) / n if n else math.nan,
                ar_mssd=ar_mssd, ar_mspd=ar_mspd, ar=0.5 * (ar_mssd + ar_mspd))


def _ranked(rows: list[dict[str, Any]]) -> list[LeaderboardRow]:
    by_success = competition_ranks([r["success_rate"] for r in rows])
    by_ar = competition_ranks([r["ar"] for r in rows])
    ranked = [LeaderboardRow(**r, rank_success=a, rank_ar=b) for r, a, b in zip(rows, by_success, by_ar)]
    return sorted(ranked, key=lambda r: (r.rank_success is None, r.rank_success or 0,
                                         r.source != RUN, r.estimator))


def _groups(cells: Sequence[Cell]) -> list[tuple[str, str]]:
    """The (dataset, gripper) pairs of ``cells`` in the paper's order (YCB-V, LM-O; parallel,
    underactuated), others after them by name."""
    from metrics_node.aggregate import DATASET_ORDER, GRIPPER_ORDER

    def rank(v: str, order: Sequence[str]) -> tuple[int, str]:
        return (order.index(v) if v in order else len(order), v)

    return sorted({(c.dataset, c.gripper) for c in cells},
                  key=lambda k: (rank(k[0], DATASET_ORDER), rank(k[1], GRIPPER_ORDER)))


def _estimators(cells: Sequence[Cell]) -> list[str]:
    return list(dict.fromkeys(c.estimator for c in cells))


def leaderboard(run_cells: Sequence[Cell], reference_cells: Sequence[Cell]) -> list[LeaderboardRow]:
    """Per (dataset, gripper) of the run: each run estimator and each reference estimator,
    pooled over the objects the run covers there, ranked by success rate and by ``ar``.
    A reference estimator with no trial on those objects has no row."""
    out: list[LeaderboardRow] = []
    for dataset, gripper in _groups(run_cells):
        mine = [c for c in run_cells if (c.dataset, c.gripper) == (dataset, gripper)]
        objects = {c.obj_id for c in mine}
        theirs = [c for c in reference_cells if (c.dataset, c.gripper) == (dataset, gripper)
                  and c.obj_id in objects]
        rows = [_pooled(dataset, gripper, e, RUN, [c for c in mine if c.estimator == e])
                for e in _estimators(mine)]
        rows += [_pooled(dataset, gripper, e, REFERENCE, [c for c in theirs if c.estimator == e])
                 for e in _estimators(theirs)]
        out += _ranked(rows)
    return out


def reference_leaderboard(cells: Sequence[Cell]) -> list[LeaderboardRow]:
    """The reference estimators alone, per (dataset, gripper), on the objects all of them
    have trials of there."""
    out: list[LeaderboardRow] = []
    for dataset, gripper in _groups(cells):
        group = [c for c in cells if (c.dataset, c.gripper) == (dataset, gripper)]
        names = _estimators(group)
        common = set.intersection(*({c.obj_id for c in group if c.estimator == e} for e in names))
        out += _ranked([_pooled(dataset, gripper, e, REFERENCE,
                                [c for c in group if c.estimator == e and c.obj_id in common])
                        for e in names])
    return out


def run_leaderboard(rows: Sequence[Any], datasets: Iterable[Path | str] = (),
                    reference: Path | str | None = None) -> list[LeaderboardRow]:
    """The leaderboard of a run's trials: its cells (recalls scaled by the ``datasets``'
    diameters and image widths) among the reference file's (default the shipped one)."""
    diameters, widths = recall_scales(datasets)
    try:
        shipped = read_reference(reference or REFERENCE_FILE).cells
    except InputError as e:  # the run's own rows are still worth writing
        print(f"grasp-eval: warning: {e}; the leaderboard has this run's rows only",
              file=sys.stderr)
        shipped = ()
    return leaderboard(cells_from_trials(rows, diameters, widths), shipped)


def disagreements(rows: Sequence[LeaderboardRow]) -> list[str]:
    """One line per (dataset, gripper) whose two rankings order some pair of estimators
    the other way round (ties are no disagreement)."""
    lines = []
    for dataset, gripper in dict.fromkeys((r.dataset, r.gripper) for r in rows):
        group = [r for r in rows if (r.dataset, r.gripper) == (dataset, gripper)
                 and r.rank_success is not None and r.rank_ar is not None]
        swapped = [(a, b) for a in group for b in group
                   if a.rank_success < b.rank_success and a.rank_ar > b.rank_ar]
        if swapped:
            by_s = " > ".join(r.estimator for r in sorted(group, key=lambda r: r.rank_success))
            by_a = " > ".join(r.estimator for r in sorted(group, key=lambda r: r.rank_ar))
            lines.append(f"{dataset} {gripper}: the rankings disagree: by grasp success "
                         f"{by_s}; by BOP recall (AR) {by_a}")
    return lines


# -- files -----------------------------------------------------------------------------------
def _fmt(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return "" if math.isnan(v) else f"{v:.4f}"
    return str(v)


def write_leaderboard_csv(path: Path | str, rows: Sequence[LeaderboardRow]) -> Path:
    from metrics_node.aggregate import write_table_csv

    return write_table_csv(path, LEADERBOARD_COLUMNS, rows, digits=4)


def markdown_leaderboard(rows: Sequence[LeaderboardRow], note: str = "") -> str:
    """The tables.md section: one table per (dataset, gripper), disagreements under it."""
    if not rows:
        return ""
    lines = ["", "## Leaderboard: grasp success and BOP recall", "",
             "Pooled over the pose pairs of the objects this run covers, for every estimator. "
             "AR = mean of AR_MSSD and AR_MSPD (BOP19 thresholds; VSD left out: it needs depth "
             "images). Reference rows: the published estimators re-simulated with this "
             "project's reference grasps on the real meshes." + (f" {note}" if note else ""), ""]
    for dataset, gripper in dict.fromkeys((r.dataset, r.gripper) for r in rows):
        group = [r for r in rows if (r.dataset, r.gripper) == (dataset, gripper)]
        lines += [f"### {dataset}, {gripper}", "",
                  "| estimator | source | objects | trials | success rate | rank | AR_MSSD "
                  "| AR_MSPD | AR | rank |", "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
        lines += [f"| {r.estimator} | {r.source} | {r.n_objects} | {r.n_trials} | "
                  f"{_fmt(r.success_rate)} | {_fmt(r.rank_success)} | {_fmt(r.ar_mssd)} | "
                  f"{_fmt(r.ar_mspd)} | {_fmt(r.ar)} | {_fmt(r.rank_ar)} |" for r in group]
        lines += [""] + [f"{d}." for d in disagreements(group)] + [""]
    return "\n".join(lines)


@dataclass(frozen=True)
class Reference:
    """The shipped reference results: cells and what they were made from."""

    cells: tuple[Cell, ...]
    fingerprint: str
    made: dict[str, Any]   # command, code version, mesh checksums, date


def write_reference(path: Path | str, cells: Sequence[Cell], fingerprint: str,
                    made: Mapping[str, Any]) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    head = {"fingerprint": fingerprint, "made": dict(made), "columns": list(CELL_COLUMNS)}
    rows = [json.dumps([round(v, 9) if isinstance(v, float) else v for v in astuple(c)])
            for c in sorted(cells, key=lambda c: c.key)]
    text = json.dumps(head, indent=1)[:-2]  # one cell a line: a rebuild's diff reads per cell
    path.write_text(text + ',\n "cells": [\n  ' + ",\n  ".join(rows) + "\n ]\n}\n")
    return path


def read_reference(path: Path | str = REFERENCE_FILE) -> Reference:
    """The reference file; InputError naming the file and what is wrong with it."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
        if doc["columns"] != list(CELL_COLUMNS):
            raise InputError(f"columns {doc['columns']} are not {list(CELL_COLUMNS)}", source=path)
        cells = tuple(Cell(*row) for row in doc["cells"])
        return Reference(cells, str(doc["fingerprint"]), dict(doc["made"]))
    except FileNotFoundError:
        raise InputError("no such leaderboard reference file", source=path) from None
    except (json.JSONDecodeError, KeyError, TypeError) as e:
        raise InputError(f"not a leaderboard reference file ({type(e).__name__}: {e})",
                         source=path) from None


def recall_scales(datasets: Iterable[Path | str]) -> tuple[dict[tuple[str, int], float],
                                                          dict[str, float]]:
    """From BOP dataset folders: (diameter in mm per (dataset, obj_id) from models_info.json,
    image width in px per dataset from camera.json, 640 where it has none)."""
    from grasp_eval_core.bop import BopDataset, load_json

    diameters: dict[tuple[str, int], float] = {}
    widths: dict[str, float] = {}
    for d in datasets:
        ds = BopDataset(Path(d), models_only=True)
        diameters.update({(ds.name, o): float(info.diameter_mm)
                          for o, info in ds.models_info.items()})
        camera = Path(d) / "camera.json"
        if camera.is_file():
            widths[ds.name] = float(load_json(camera, "camera").get("width", 640.0))
    return diameters, widths
