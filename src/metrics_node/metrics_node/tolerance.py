"""Tolerance tables: how accurate an estimate must be to grasp this object with this hand.

Two views per (dataset, object, gripper):

- **margins** of the reference grasp (measured by the simulator, ``mujoco_grasp_sim.margins``):
  the offset along each hand axis and the turn about each at which the zero-error grasp
  starts to fail, the smaller of the two signs;
- **tolerance from the run's trials**, per error component: the error ``e90`` below which at
  least 90% of the trials succeed. Trials are sorted by that component; ``e90`` is the
  largest error whose cumulative success rate (of all trials with at most that error) is
  still >= 90%, the paper's cumulative failure curve read at 10%. When even the largest
  error keeps 90%, ``e90`` is only a lower bound (``*_bound`` is True). The 95% interval is
  a bootstrap (percentiles of ``BOOTSTRAP`` resamples, fixed seed). With fewer than
  ``MIN_TRIALS`` trials the cell is left empty. The components: translation along the
  camera ray (``te_view_mm``), across it, and rotation; the other components vary
  meanwhile, as they do in the run.
"""
from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from grasp_eval_core.errors import InputError

LEVEL = 0.9
MIN_TRIALS = 20
BOOTSTRAP = 200
AXES = ("x", "y", "z")
COMPONENTS = ("ray_mm", "across_mm", "rot_deg")
MARGINS_FILE = "margins.json"  # in a run directory, beside run.json (written by the run script)
MARGIN_KEYS = tuple(f"{kind}_{sign}{a}_{unit}" for kind, unit in (("offset", "m"), ("turn", "rad"))
                    for a in AXES for sign in "+-")


def e90(errors: Sequence[float], success: Sequence[bool], level: float = LEVEL) -> tuple[float, bool]:
    """(largest error whose cumulative success rate is >= level, whether it is only a lower
    bound because every prefix keeps the level). 0.0 when no prefix keeps it."""
    x = np.asarray(errors, dtype=float)
    s = np.asarray(success, dtype=float)
    order = np.argsort(x, kind="stable")
    x, s = x[order], s[order]
    rate = np.cumsum(s) / np.arange(1, len(s) + 1)
    # Only where the error steps up: tied errors are admitted together.
    last_of_tie = np.append(x[1:] > x[:-1], True)
    ok = np.flatnonzero((rate >= level - 1e-12) & last_of_tie)
    if not ok.size:
        return 0.0, False
    return float(x[ok[-1]]), bool(ok[-1] == len(x) - 1)


def e90_interval(errors: Sequence[float], success: Sequence[bool], level: float = LEVEL,
                 resamples: int = BOOTSTRAP, seed: int = 0) -> tuple[float, float]:
    """95% bootstrap percentile interval of :func:`e90`."""
    x = np.asarray(errors, dtype=float)
    s = np.asarray(success, dtype=bool)
    rng = np.random.default_rng(seed)
    draws = [e90(x[i], s[i], level)[0] for i in rng.integers(0, len(x), (resamples, len(x)))]
    lo, hi = np.percentile(draws, [2.5, 97.5])
    return float(lo), float(hi)


def components(row: Any) -> dict[str, float]:
    """The trial's error along the camera ray, across it (mm) and in rotation (deg)."""
    te, view = row.te_mm, row.te_view_mm
    across = math.sqrt(max(te * te - view * view, 0.0)) if None not in (te, view) else math.nan
    return {"ray_mm": math.nan if view is None else float(view), "across_mm": across,
            "rot_deg": math.nan if row.re_deg is None else float(row.re_deg)}


@dataclass(frozen=True)
class ToleranceRow:
    dataset: str
    obj_id: int
    gripper: str
    # reference grasp margins (smaller sign), empty when not measured
    margin_x_mm: float
    margin_y_mm: float
    margin_z_mm: float
    margin_rx_deg: float
    margin_ry_deg: float
    margin_rz_deg: float
    # from the run's trials
    n_trials: int
    e90_ray_mm: float
    e90_ray_lo: float
    e90_ray_hi: float
    e90_ray_bound: bool
    e90_across_mm: float
    e90_across_lo: float
    e90_across_hi: float
    e90_across_bound: bool
    e90_rot_deg: float
    e90_rot_lo: float
    e90_rot_hi: float
    e90_rot_bound: bool


TOLERANCE_COLUMNS = tuple(f.name for f in fields(ToleranceRow))


def margin_cells(margins: Mapping[str, float] | None) -> dict[str, float]:
    """``mujoco_grasp_sim.margins.grasp_margins``'s dict (m, rad, per sign) as the table's
    six margins (mm, deg), each the smaller of its two signs."""
    out = {}
    for a in AXES:
        if margins:
            out[f"margin_{a}_mm"] = 1000.0 * min(margins[f"offset_+{a}_m"], margins[f"offset_-{a}_m"])
            out[f"margin_r{a}_deg"] = math.degrees(min(margins[f"turn_+{a}_rad"], margins[f"turn_-{a}_rad"]))
        else:
            out[f"margin_{a}_mm"] = out[f"margin_r{a}_deg"] = math.nan
    return out


def tolerance_table(rows: Sequence[Any], margins: Mapping[tuple[str, int, str], Mapping[str, float]]
                    | None = None, min_trials: int = MIN_TRIALS) -> list[ToleranceRow]:
    """One row per (dataset, object, gripper) of ``rows`` (every estimator pooled)."""
    cells: dict[tuple[str, int, str], list[Any]] = {}
    for r in rows:
        if r.success is not None:
            cells.setdefault((r.dataset, int(r.obj_id), r.gripper), []).append(r)
    out = []
    for key in sorted(cells):
        trials = cells[key]
        values: dict[str, Any] = {}
        for c in COMPONENTS:
            comp = np.asarray([components(t)[c] for t in trials])
            ok = np.asarray([bool(t.success) for t in trials])
            keep = np.isfinite(comp)
            name = c.rsplit("_", 1)[0]
            if keep.sum() >= min_trials:
                v, bound = e90(comp[keep], ok[keep])
                lo, hi = e90_interval(comp[keep], ok[keep])
            else:
                v = lo = hi = math.nan
                bound = False
            values.update({f"e90_{c}": v, f"e90_{name}_lo": lo, f"e90_{name}_hi": hi,
                           f"e90_{name}_bound": bound})
        out.append(ToleranceRow(*key, **margin_cells((margins or {}).get(key)),
                                n_trials=len(trials), **values))
    return out


def write_margins(path: Path | str, margins: Mapping[tuple[str, int, str], Mapping[str, float]]) -> Path:
    """Margins as JSON: {"DATASET OBJ GRIPPER": {"offset_+x_m": ..., ...}}."""
    path = Path(path)
    path.write_text(json.dumps({f"{d} {o} {g}": dict(m) for (d, o, g), m in sorted(margins.items())},
                               indent=1) + "\n")
    return path


def read_margins(path: Path | str) -> dict[tuple[str, int, str], dict[str, float]]:
    """The margins file of :func:`write_margins`; InputError naming the file and the entry."""
    from grasp_eval_core.bop import load_json

    path = Path(path)
    doc = load_json(path, "margins file")
    if not isinstance(doc, dict):
        raise InputError("not a margins file (expected an object of entries)", source=path)
    out = {}
    for key, m in doc.items():
        parts = key.split(" ")
        if len(parts) != 3 or not parts[1].isdigit():
            raise InputError(f"not a margins file: key {key!r} is not 'DATASET OBJ_ID GRIPPER'",
                             source=path)
        missing = [k for k in MARGIN_KEYS if not isinstance(m, dict) or k not in m]
        if missing:
            raise InputError(f"not a margins file: {key}: missing {missing[0]}", source=path)
        try:
            out[(parts[0], int(parts[1]), parts[2])] = {k: float(m[k]) for k in MARGIN_KEYS}
        except (TypeError, ValueError):
            raise InputError(f"not a margins file: {key}: a margin is not a number", source=path) from None
    return out


def _fmt(v: float) -> str:
    return "" if math.isnan(v) else f"{v:.2f}"


def write_tolerance_csv(path: Path | str, rows: Sequence[ToleranceRow]) -> Path:
    from metrics_node.aggregate import write_table_csv

    return write_table_csv(path, TOLERANCE_COLUMNS, rows, digits=2)


def _e90_text(r: ToleranceRow, name: str, unit_key: str) -> str:
    v = getattr(r, f"e90_{unit_key}")
    if math.isnan(v):
        return ""
    lo, hi = getattr(r, f"e90_{name}_lo"), getattr(r, f"e90_{name}_hi")
    if v == 0.0:
        return f"never 90% [{lo:.1f}, {hi:.1f}]"
    return f"{'≥' if getattr(r, f'e90_{name}_bound') else ''}{v:.1f} [{lo:.1f}, {hi:.1f}]"


def markdown_tolerance(rows: Sequence[ToleranceRow]) -> str:
    if not rows:
        return ""
    lines = ["", "## Tolerance", "",
             "Margins: the offset (mm) along and the turn (deg) about each hand axis at which "
             "the reference grasp, without any other error, starts to fail (smaller sign; "
             "60 mm and 45 deg are the search's bounds: no failure up to there; empty: not "
             "measured). e90: the error below which at least 90% of this run's "
             "trials succeed, with its 95% bootstrap interval (≥: every trial's error keeps "
             f"90%, a lower bound; never 90%: even the trials with the smallest such errors "
             f"succeed less often, as the other components vary in this run; empty: fewer than "
             f"{MIN_TRIALS} trials).", "",
             "| dataset | object | gripper | x | y | z | rx | ry | rz | trials | e90 along ray (mm) "
             "| e90 across ray (mm) | e90 rotation (deg) |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        m = [_fmt(getattr(r, f"margin_{a}")) for a in
             ("x_mm", "y_mm", "z_mm", "rx_deg", "ry_deg", "rz_deg")]
        lines.append(f"| {r.dataset} | {r.obj_id} | {r.gripper} | " + " | ".join(m)
                     + f" | {r.n_trials} | {_e90_text(r, 'ray', 'ray_mm')} | "
                     f"{_e90_text(r, 'across', 'across_mm')} | {_e90_text(r, 'rot', 'rot_deg')} |")
    return "\n".join(lines) + "\n"
