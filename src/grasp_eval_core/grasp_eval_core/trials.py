"""The per-trial table: one CSV row per (pose pair, gripper), shared by every package.

Columns (in this order)::

    estimator,dataset,scene_id,im_id,obj_id,gt_id,gripper,score,visib_fract,
    gt_R,gt_t,est_R,est_t,success,fail_stage,final_dev_mm,re_deg,te_mm,te_view_mm,
    add_s_mm,mssd_mm,mspd_px

R is 9 space-separated values row-major, t 3 values in mm, both camera-from-model, so any
row can be simulated again. ``success`` is 1/0, or empty when not simulated yet; the
other outcome and metric columns may be empty. Floats are written with ``repr`` (the
shortest text that reads back to the same float), so a table round-trips exactly.

A trial is keyed by its TrialId (``TrialRow.id``: the TRIAL_KEY columns). Before a gripper
is chosen, the same pose pair is a PosePair (``TrialRow.pose_pair``, ``PosePair.trial``).
TrialsWriter appends one row at a time and flushes it to disk, so an interrupted run keeps
every finished trial and resumes where it stopped.
"""
from __future__ import annotations

import contextlib
import csv
import dataclasses
import io
import math
import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .errors import InputError
from .ids import PosePairId, TrialId, name_problem
from .se3 import make_T, rotation_problem

TRIAL_COLUMNS: tuple[str, ...] = (
    "estimator", "dataset", "scene_id", "im_id", "obj_id", "gt_id", "gripper", "score",
    "visib_fract", "gt_R", "gt_t", "est_R", "est_t", "success", "fail_stage",
    "final_dev_mm", "re_deg", "te_mm", "te_view_mm", "add_s_mm", "mssd_mm", "mspd_px",
)
# The columns of a trial's id (TrialId: the pose pair's PosePairId, then the gripper).
TRIAL_KEY: tuple[str, ...] = ("estimator", "dataset", "scene_id", "im_id", "obj_id", "gt_id",
                              "gripper")
_INT_COLS = ("scene_id", "im_id", "obj_id", "gt_id")
_STR_COLS = ("estimator", "dataset", "gripper")
_MATRIX_COLS = ("gt_R", "est_R")
_VECTOR_COLS = ("gt_t", "est_t")
_FLOAT_COLS = ("score", "visib_fract", "final_dev_mm", "re_deg", "te_mm", "te_view_mm",
               "add_s_mm", "mssd_mm", "mspd_px")
_ORTHO_TOL = 2e-2  # as for results files: rejects garbage, accepts LM-O-grade GT

_POSE_COLS = ("gt_R", "est_R", "gt_t", "est_t")
_POSE_SHAPES = {"gt_R": (3, 3), "est_R": (3, 3), "gt_t": (3,), "est_t": (3,)}


class _WithPoses:
    """Array normalisation and field-by-field equality of PosePair and TrialRow."""

    def __post_init__(self) -> None:
        # Normalise arrays once so every consumer can rely on shape and dtype.
        for name in _POSE_COLS:
            arr = np.asarray(getattr(self, name), dtype=float).reshape(_POSE_SHAPES[name])
            object.__setattr__(self, name, arr)

    def __eq__(self, other: object) -> bool:
        if type(other) is not type(self):
            return NotImplemented
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            a, b = getattr(self, f.name), getattr(other, f.name)
            if isinstance(a, np.ndarray):
                if not np.array_equal(a, b):
                    return False
            elif a != b:
                return False
        return True

    __hash__ = None  # mutable-looking arrays inside; ``id`` is the hashable identity

    @property
    def T_gt_mm(self) -> np.ndarray:
        """4x4 GT camera-from-model transform, translation in mm."""
        return make_T(self.gt_R, self.gt_t)  # type: ignore[attr-defined]

    @property
    def T_est_mm(self) -> np.ndarray:
        """4x4 estimated camera-from-model transform, translation in mm."""
        return make_T(self.est_R, self.est_t)  # type: ignore[attr-defined]


@dataclass(frozen=True, eq=False)
class PosePair(_WithPoses):
    """A GT/estimate pose pair, before any gripper: what the bridge sends and the metrics
    measure. Its trial with one gripper is ``trial(gripper)``."""

    estimator: str
    dataset: str
    scene_id: int
    im_id: int
    obj_id: int
    gt_id: int
    score: float | None
    visib_fract: float | None
    gt_R: np.ndarray       # (3, 3) camera-from-model
    gt_t: np.ndarray       # (3,) mm
    est_R: np.ndarray      # (3, 3)
    est_t: np.ndarray      # (3,) mm

    @property
    def id(self) -> PosePairId:
        """The pair's identity (the TRIAL_KEY columns but the gripper)."""
        return PosePairId(self.estimator, self.dataset, self.scene_id, self.im_id, self.obj_id,
                          self.gt_id)

    def trial(self, gripper: str, **outcome: Any) -> TrialRow:
        """This pair's trial with `gripper`, with outcome fields (success, ...) if given."""
        return TrialRow(**{f.name: getattr(self, f.name) for f in dataclasses.fields(self)},
                        gripper=gripper, **outcome)


_PAIR_FIELDS = tuple(f.name for f in dataclasses.fields(PosePair))


@dataclass(frozen=True, eq=False)
class TrialRow(_WithPoses):
    """One trial: a GT/estimate pose pair, a gripper, and (once known) its outcome.

    Flat, in the table's column order, so a row is its CSV line; ``id`` and ``pose_pair``
    give the structured views."""

    estimator: str
    dataset: str
    scene_id: int
    im_id: int
    obj_id: int
    gt_id: int
    gripper: str
    score: float | None
    visib_fract: float | None
    gt_R: np.ndarray       # (3, 3) camera-from-model
    gt_t: np.ndarray       # (3,) mm
    est_R: np.ndarray      # (3, 3)
    est_t: np.ndarray      # (3,) mm
    success: bool | None = None
    fail_stage: str | None = None
    final_dev_mm: float | None = None
    re_deg: float | None = None
    te_mm: float | None = None
    te_view_mm: float | None = None
    add_s_mm: float | None = None
    mssd_mm: float | None = None
    mspd_px: float | None = None

    @property
    def id(self) -> TrialId:
        """The trial's identity (the TRIAL_KEY columns)."""
        return TrialId(PosePairId(self.estimator, self.dataset, self.scene_id, self.im_id,
                                  self.obj_id, self.gt_id), self.gripper)

    @property
    def pose_pair(self) -> PosePair:
        """The pose pair this trial ran (the row without gripper and outcome)."""
        return PosePair(**{name: getattr(self, name) for name in _PAIR_FIELDS})

    def with_outcome(self, **changes: Any) -> TrialRow:
        """Copy with some fields changed (success, fail_stage, metrics ...)."""
        return dataclasses.replace(self, **changes)


def final_dev_mm_from_m(metres: float) -> float | None:
    """A trial's final deviation in mm for the table; None where none was measured (NaN:
    an infeasible grasp is not simulated)."""
    value = float(metres)
    return None if math.isnan(value) else 1000.0 * value


# ---------------------------------------------------------------------------- formatting


def _fmt_float(x: float | None) -> str:
    return "" if x is None else repr(float(x))


def _fmt_array(a: np.ndarray) -> str:
    return " ".join(repr(float(v)) for v in np.asarray(a, dtype=float).ravel())


def _check_text(name: str, value: str) -> None:
    problem = name_problem(name, value)
    if problem:
        raise ValueError(problem)


def format_row(row: TrialRow, columns: tuple[str, ...] = TRIAL_COLUMNS) -> list[str]:
    """The CSV cells of a row in the given column order (unknown columns left empty)."""
    for name in _STR_COLS:
        _check_text(name, getattr(row, name))
    if row.fail_stage is not None:
        _check_text("fail_stage", row.fail_stage)
    for name in _FLOAT_COLS:
        v = getattr(row, name)
        if v is not None and not math.isfinite(float(v)):
            raise ValueError(f"{name} must be finite or None, got {v!r}")
    for name in _MATRIX_COLS + _VECTOR_COLS:
        if not np.all(np.isfinite(getattr(row, name))):
            raise ValueError(f"{name} must be finite")
    cells: dict[str, str] = {}
    for name in TRIAL_COLUMNS:
        v = getattr(row, name)
        if name in _INT_COLS:
            cells[name] = str(int(v))
        elif name in _STR_COLS:
            cells[name] = v
        elif name in _MATRIX_COLS or name in _VECTOR_COLS:
            cells[name] = _fmt_array(v)
        elif name == "success":
            cells[name] = "" if v is None else ("1" if v else "0")
        elif name == "fail_stage":
            cells[name] = v or ""
        else:
            cells[name] = _fmt_float(v)
    return [cells.get(c, "") for c in columns]


# ---------------------------------------------------------------------------- parsing


class _BadCell(Exception):
    def __init__(self, column: str, problem: str) -> None:
        super().__init__(f"column {column}: {problem}")


def _parse_cell(name: str, text: str) -> Any:
    text = text.strip()
    if name in _INT_COLS:
        try:
            return int(text)
        except ValueError:
            raise _BadCell(name, f"expected an integer, got {text!r}") from None
    if name in _STR_COLS:
        if not text:
            raise _BadCell(name, "must not be empty")
        problem = name_problem(name, text)  # the rule format_row writes by
        if problem:
            raise _BadCell(name, problem.split(" ", 1)[1])
        return text
    if name == "success":
        if text in ("", "1", "0"):
            return None if text == "" else text == "1"
        raise _BadCell(name, f"expected 1, 0 or empty, got {text!r}")
    if name == "fail_stage":
        return text or None
    if name in _MATRIX_COLS or name in _VECTOR_COLS:
        n = 9 if name in _MATRIX_COLS else 3
        parts = text.split()
        if len(parts) != n:
            raise _BadCell(name, f"expected {n} space-separated numbers, got {len(parts)}")
        try:
            arr = np.array([float(p) for p in parts], dtype=float)
        except ValueError:
            raise _BadCell(name, f"not all numbers: {text!r}") from None
        if not np.all(np.isfinite(arr)):
            raise _BadCell(name, "contains NaN or infinity")
        if n == 9:
            R = arr.reshape(3, 3)
            problem = rotation_problem(R, _ORTHO_TOL)
            if problem:
                raise _BadCell(name, f"not a rotation matrix ({problem})")
            return R
        return arr
    # optional float
    if text == "":
        return None
    try:
        v = float(text)
    except ValueError:
        raise _BadCell(name, f"expected a number or empty, got {text!r}") from None
    if not math.isfinite(v):
        raise _BadCell(name, f"not finite ({text})")
    return v


def _check_header(header: list[str], path: Path) -> dict[str, int]:
    """Column index of every known column; missing required columns are an error."""
    header = [h.strip() for h in header]
    missing = [c for c in TRIAL_COLUMNS if c not in header]
    if missing:
        raise InputError(f"trials table lacks column(s) {', '.join(missing)} "
                         f"(header: {','.join(header)})", source=path, line=1)
    dup = {c for c in header if header.count(c) > 1}
    if dup:
        raise InputError(f"duplicate column(s) {', '.join(sorted(dup))}", source=path, line=1)
    return {c: header.index(c) for c in TRIAL_COLUMNS}


def _row_from_cells(cells: list[str], index: dict[str, int], n_header: int,
                    path: Path, line: int) -> TrialRow:
    if len(cells) != n_header:
        raise InputError(f"expected {n_header} cells, got {len(cells)}", source=path, line=line)
    try:
        values = {c: _parse_cell(c, cells[i]) for c, i in index.items()}
    except _BadCell as exc:
        raise InputError(str(exc), source=path, line=line) from None
    return TrialRow(**values)


@contextlib.contextmanager
def _as_input_error(path: Path, reader: Any) -> Iterator[None]:
    """A table that is not UTF-8 text or not CSV: one InputError naming file and line."""
    try:
        yield
    except UnicodeDecodeError as exc:
        raise InputError(f"not a text (UTF-8) file: {exc.reason}", source=path,
                         line=reader.line_num + 1) from None
    except csv.Error as exc:
        raise InputError(f"not a valid CSV row: {exc}", source=path, line=reader.line_num) from None


def _read_keys(path: Path) -> tuple[tuple[str, ...], set[TrialId]]:
    """The header and the trial keys of a table, parsing only the key columns (fast)."""
    keys: set[TrialId] = set()
    with open(path, "r", encoding="utf-8", newline="") as f:
        reader = csv.reader(f)
        with _as_input_error(path, reader):
            header = [h.strip() for h in next(reader, [])]
            index = _check_header(header, path)
            key_idx = [index[c] for c in TRIAL_KEY]
            for cells in reader:
                if not cells or all(not c.strip() for c in cells):
                    continue
                if len(cells) != len(header):
                    raise InputError(f"expected {len(header)} cells, got {len(cells)}",
                                     source=path, line=reader.line_num)
                try:
                    values = [_parse_cell(c, cells[i]) for c, i in zip(TRIAL_KEY, key_idx)]
                    keys.add(TrialId(PosePairId(*values[:-1]), values[-1]))
                except _BadCell as exc:
                    raise InputError(str(exc), source=path, line=reader.line_num) from None
    return tuple(header), keys


def read_trials(path: Path | str) -> list[TrialRow]:
    """Read and validate a whole trials table. Extra columns are ignored."""
    path = Path(path)
    if not path.is_file():
        raise InputError("trials table not found", source=path)
    rows: list[TrialRow] = []
    seen: dict[TrialId, int] = {}
    with open(path, "r", encoding="utf-8-sig", newline="") as f:
        reader = csv.reader(f)
        with _as_input_error(path, reader):
            header = next(reader, None)
            if header is None:
                raise InputError("trials table is empty (no header)", source=path)
            index = _check_header(header, path)
            for cells in reader:
                line = reader.line_num
                if not cells or all(not c.strip() for c in cells):
                    continue
                row = _row_from_cells(cells, index, len(header), path, line)
                if row.id in seen:
                    raise InputError(f"duplicate trial {row.id} (first on line "
                                     f"{seen[row.id]})", source=path, line=line)
                seen[row.id] = line
                rows.append(row)
    return rows


# ---------------------------------------------------------------------------- writing


class DuplicateTrialError(InputError):
    """A trial with the same key is already in the table."""


def write_trials(path: Path | str, rows: Iterable[TrialRow]) -> int:
    """Write a whole table (replacing the file atomically); returns the row count."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    seen: set[TrialId] = set()
    n = 0
    with open(tmp, "w", encoding="utf-8", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(TRIAL_COLUMNS)
        for row in rows:
            cells = format_row(row)  # checks the fields before they make an id
            if row.id in seen:
                tmp.unlink(missing_ok=True)
                raise DuplicateTrialError(f"duplicate trial {row.id}", source=path)
            seen.add(row.id)
            w.writerow(cells)
            n += 1
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    return n


class TrialsWriter:
    """Append trials to a table, one durable row at a time; resumes an existing table.

    On open: a new (or empty) file gets the header; an existing one has its header checked
    and the keys of its rows loaded, after cutting off a partial last line (what a crash in
    the middle of a write leaves). ``write`` refuses a key already present.
    """

    def __init__(self, path: Path | str, fsync: bool = True) -> None:
        self.path = Path(path)
        self.fsync = fsync
        self._keys: set[TrialId] = set()
        self._columns: tuple[str, ...] = TRIAL_COLUMNS
        self._file: io.TextIOWrapper | None = None
        self.truncated_bytes = 0  # size of the partial last line cut off on open

    # -- context manager
    def __enter__(self) -> TrialsWriter:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def open(self) -> None:
        """Open (create or resume) the table."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        new = True
        if self.path.exists():
            self._cut_partial_line()
            new = self.path.stat().st_size == 0
            if not new:
                self._load_existing()
        self._file = open(self.path, "a", encoding="utf-8", newline="")
        self._writer = csv.writer(self._file, lineterminator="\n")
        if new:
            self._writer.writerow(self._columns)
            self._sync()

    def close(self) -> None:
        """Flush and close."""
        if self._file is not None:
            self._sync()
            self._file.close()
            self._file = None

    def _cut_partial_line(self) -> None:
        with open(self.path, "rb+") as f:
            data = f.read()
            if data and not data.endswith(b"\n"):
                keep = data.rfind(b"\n") + 1  # 0 when even the header is partial
                self.truncated_bytes = len(data) - keep
                f.truncate(keep)

    def _load_existing(self) -> None:
        self._columns, keys = _read_keys(self.path)
        self._keys.update(keys)

    def _sync(self) -> None:
        assert self._file is not None
        self._file.flush()
        if self.fsync:
            os.fsync(self._file.fileno())

    # -- API
    def has(self, trial: TrialId) -> bool:
        """True when this trial is already in the table."""
        return trial in self._keys

    def __len__(self) -> int:
        return len(self._keys)

    @property
    def keys(self) -> frozenset[TrialId]:
        """Ids of every trial in the table."""
        return frozenset(self._keys)

    def write(self, row: TrialRow) -> None:
        """Append one trial and flush it to disk; a duplicate key raises DuplicateTrialError."""
        if self._file is None:
            raise RuntimeError("TrialsWriter is not open (use it in a with block)")
        cells = format_row(row, self._columns)  # checks the fields before they make an id
        key = row.id
        if key in self._keys:
            raise DuplicateTrialError(f"trial {key} is already in the table",
                                      source=self.path)
        self._writer.writerow(cells)
        self._sync()
        self._keys.add(key)


class ErroredTrials:
    """The trials of a table that could not run, and why: ``<table>.errored.csv`` beside it.

    One durable line per trial (``trial_id,error``), so that a metrics node restarted in the
    middle of a run still counts the trials it had acknowledged as errored: the bridge does
    not send those again. A later run over the same table retries them (they are not in the
    table); one that then succeeds is no longer counted as errored by its reader.
    """

    COLUMNS = ("trial_id", "error")

    def __init__(self, table: Path | str) -> None:
        table = Path(table)
        self.path = table.with_name(table.stem + ".errored.csv")

    def read(self) -> dict[TrialId, str]:
        """Every errored trial logged so far, with its error; {} without a log. A partial
        last line (a crash in the middle of a write) is left out; any other bad line is an
        InputError naming the file and line."""
        if not self.path.exists():
            return {}
        out: dict[TrialId, str] = {}
        text = self.path.read_text(encoding="utf-8")
        lines = text.splitlines(keepends=True)
        if lines and not lines[-1].endswith("\n"):
            lines.pop()
        reader = csv.reader(lines)
        with _as_input_error(self.path, reader):
            header = next(reader, None)
            if header is not None and tuple(header) != self.COLUMNS:
                raise InputError(f"header must be {','.join(self.COLUMNS)}, got {','.join(header)}",
                                 source=self.path, line=1)
            for cells in reader:
                if len(cells) != 2:
                    raise InputError(f"expected 2 cells, got {len(cells)}", source=self.path,
                                     line=reader.line_num)
                try:
                    out[TrialId.parse(cells[0])] = cells[1]
                except InputError as exc:
                    raise InputError(str(exc), source=self.path, line=reader.line_num) from None
        return out

    def append(self, trial: TrialId, error: str) -> None:
        """Log one errored trial, flushed to disk before it returns."""
        new = not self.path.exists() or self.path.stat().st_size == 0
        with open(self.path, "a", encoding="utf-8", newline="") as f:
            w = csv.writer(f, lineterminator="\n")
            if new:
                w.writerow(self.COLUMNS)
            w.writerow((str(trial), " ".join(error.split())))  # one line, whatever it said
            f.flush()
            os.fsync(f.fileno())
