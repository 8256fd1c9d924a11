"""Aggregation of trials into per-cell summaries (paper Tables I-III).

A cell is one (estimator, dataset, object, gripper). Its summary holds the medians of the
pose errors, the 90th percentile of the translation error, the grasp success rate and the
area under the cumulative failure-rate curve (AUC) of each metric.

Conventions, stated once:
- A trial whose ``success`` is unknown (not simulated, or the simulation errored) is left
  out of the success rate and of every AUC, and counted in ``n_no_outcome``; its pose
  errors still enter the medians (they do not depend on the outcome).
- Missing (None) or non-finite metric values are ignored by the statistic that needs them;
  a statistic with no values left is NaN, never 0.
- Percentiles use numpy's default ("linear": interpolation between the two closest ranks,
  as in ``numpy.percentile``).
"""
from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Sequence
from dataclasses import astuple, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from grasp_eval_core.errors import InputError
from grasp_eval_core.study import GRIPPERS

# Paper order of the four AUC metrics (Table III) and the trial-table column each uses.
AUC_METRICS: dict[str, str] = {"re": "re_deg", "te": "te_mm", "add_s": "add_s_mm", "mssd": "mssd_mm"}
GRIPPER_ORDER = GRIPPERS
# The paper's order (Tables I-III); names not listed follow in order of first appearance.
DATASET_ORDER = ("ycbv", "lmo")
ESTIMATOR_ORDER = ("dope", "ncf", "epos", "gdrnpp", "zebrapose")


def failure_curve(metric_values: ArrayLike, success: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """The cumulative failure curve of a set of trials: ``(x_k, y_k)`` for k = 1..n.

    Trials are sorted by the metric, ascending (stable, so ties keep their input order);
    ``y_k`` is the failure rate among the first k trials and ``x_k = 100 k / n`` the share
    of trials admitted (%). Pairs with a NaN metric or an unknown (None/NaN) outcome are
    dropped first.
    """
    values = np.asarray(metric_values, dtype=float).reshape(-1)
    outcome = np.asarray([np.nan if s is None else float(s) for s in np.ravel(success)])
    if values.shape != outcome.shape:
        raise InputError(f"{values.size} metric values but {outcome.size} outcomes")
    keep = np.isfinite(values) & np.isfinite(outcome)
    values, outcome = values[keep], outcome[keep]
    failed = (outcome[np.argsort(values, kind="stable")] == 0).astype(float)
    k = np.arange(1, len(values) + 1)
    return 100.0 * k / max(len(values), 1), np.cumsum(failed) / k


def auc_failure(metric_values: ArrayLike, success: ArrayLike) -> float:
    """Area under the cumulative grasp-failure curve of one cell (paper Table III).

    The trapezoidal area under :func:`failure_curve`, so it lies in [0, 100): 0 when every
    trial succeeds, ``100 (n - 1) / n`` when every one fails. NaN when no trial has both a
    metric value and an outcome.
    """
    x, y = failure_curve(metric_values, success)
    return float(np.trapezoid(y, x)) if len(x) else math.nan


@dataclass(frozen=True)
class SummaryRow:
    """One cell of the summary table; errors in deg / mm / px, rates in [0, 1]."""

    estimator: str
    dataset: str
    obj_id: int
    gripper: str
    n: int
    re_med_deg: float
    te_med_mm: float
    te_p90_mm: float
    add_s_med_mm: float
    mssd_med_mm: float
    mspd_med_px: float
    success_rate: float
    auc_re: float
    auc_te: float
    auc_add_s: float
    auc_mssd: float
    n_no_outcome: int = 0


SUMMARY_COLUMNS: tuple[str, ...] = tuple(f.name for f in fields(SummaryRow))


def _values(rows: Sequence[Any], column: str) -> np.ndarray:
    return np.asarray([math.nan if getattr(r, column) is None else float(getattr(r, column))
                       for r in rows], dtype=float)


def _nan_stat(values: np.ndarray, stat) -> float:
    finite = values[np.isfinite(values)]
    return float(stat(finite)) if finite.size else math.nan


def _outcomes(rows: Sequence[Any]) -> list[float | None]:
    return [None if r.success is None else float(bool(r.success)) for r in rows]


def summarize_cell(rows: Sequence[Any]) -> SummaryRow:
    """Summary of the trials of one cell (all rows share estimator, dataset, obj_id, gripper)."""
    first = rows[0]
    outcomes = _outcomes(rows)
    known = [s for s in outcomes if s is not None]
    med = {c: _nan_stat(_values(rows, c), np.median)
           for c in ("re_deg", "te_mm", "add_s_mm", "mssd_mm", "mspd_px")}
    aucs = {f"auc_{name}": auc_failure(_values(rows, col), outcomes)
            for name, col in AUC_METRICS.items()}
    return SummaryRow(
        estimator=first.estimator, dataset=first.dataset, obj_id=int(first.obj_id),
        gripper=first.gripper, n=len(rows),
        re_med_deg=med["re_deg"], te_med_mm=med["te_mm"],
        te_p90_mm=_nan_stat(_values(rows, "te_mm"), lambda v: np.percentile(v, 90)),
        add_s_med_mm=med["add_s_mm"], mssd_med_mm=med["mssd_mm"], mspd_med_px=med["mspd_px"],
        success_rate=float(np.mean(known)) if known else math.nan,
        n_no_outcome=len(rows) - len(known), **aucs)


def _order(values: Iterable[str], preferred: Sequence[str] = ()) -> dict[str, int]:
    """Rank: preferred names first (in that order), then first appearance."""
    rank: dict[str, int] = {p: i for i, p in enumerate(preferred)}
    for v in values:
        rank.setdefault(v, len(rank))
    return rank


def summarize(rows: Sequence[Any]) -> list[SummaryRow]:
    """One SummaryRow per (estimator, dataset, obj_id, gripper).

    Order: datasets and estimators in the paper's order (YCB-V, LM-O; DOPE, NCF, EPOS,
    GDRNPP, ZebraPose), others as they first appear in ``rows``; objects by id; grippers
    parallel, underactuated, then any other.
    """
    cells: dict[tuple, list[Any]] = {}
    for r in rows:
        cells.setdefault((r.estimator, r.dataset, int(r.obj_id), r.gripper), []).append(r)
    ds_rank = _order((r.dataset for r in rows), DATASET_ORDER)
    est_rank = _order((r.estimator for r in rows), ESTIMATOR_ORDER)
    grip_rank = _order((r.gripper for r in rows), GRIPPER_ORDER)
    keys = sorted(cells, key=lambda k: (ds_rank[k[1]], est_rank[k[0]], k[2], grip_rank[k[3]]))
    return [summarize_cell(cells[k]) for k in keys]


def _fmt(v: Any, digits: int | None) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "1" if v else "0"
    if isinstance(v, float):
        return "" if math.isnan(v) else repr(v) if digits is None else f"{v:.{digits}f}"
    return str(v)


def write_table_csv(path: Path | str, columns: Sequence[str], rows: Iterable[Any],
                    digits: int | None = None) -> Path:
    """Write dataclass rows as CSV: floats in full precision (or ``digits`` decimals),
    NaN and None as empty cells, booleans as 1/0. The report's tables all go through here."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(columns)
        w.writerows([_fmt(v, digits) for v in astuple(row)] for row in rows)
    return path


def write_summary_csv(path: Path | str, summary: Iterable[SummaryRow]) -> Path:
    """Write the summary table (full float precision, NaN as an empty cell)."""
    return write_table_csv(path, SUMMARY_COLUMNS, summary)
