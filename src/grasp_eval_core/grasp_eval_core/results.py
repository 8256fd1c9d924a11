"""Read BOP19 results files (``scene_id,im_id,obj_id,score,R,t,time``), streaming.

One estimate per line: R is 9 space-separated values row-major, t is 3 values in mm
(camera-from-model), time is seconds per image (-1 when unknown). Every row is validated;
a bad row raises InputError naming file and line, or with ``on_bad_row="skip"`` is
recorded in a ReadReport and skipped. The file is read line by line, so memory stays
bounded for any file size.

Rotations: float32 output is orthonormal to about 1e-7, so a deviation
``max|R R^T - I|`` up to 1e-6 is kept as written. Above that, up to ``ortho_tol`` (default
1e-3), the matrix is projected to the nearest rotation (SVD) and counted in
``ReadReport.reorthonormalised``. Above ``ortho_tol``, or with det(R) < 0 (a reflection), the
row is bad. Some real files need a looser tolerance (the LM-O ground truth written as a
results file deviates by up to 9.6e-3, a quarter of its rows by more than 1e-3): the
commands take ``--ortho-tol``.
"""
from __future__ import annotations

import argparse
import math
import re
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TYPE_CHECKING

import numpy as np

from .errors import InputError
from .se3 import make_T, orthonormalize

if TYPE_CHECKING:
    from .bop import BopDataset

HEADER = ("scene_id", "im_id", "obj_id", "score", "R", "t", "time")
ORTHO_KEEP_TOL = 1e-6   # float32 round-off: keep as written
ORTHO_TOL = 1e-3        # default: beyond this the row is rejected (see module doc)
UNKNOWN_TIME = -1.0     # BOP's value for "time not reported"


@dataclass(frozen=True, eq=False)
class Estimate:
    """One row of a results file (camera-from-model, mm)."""

    scene_id: int
    im_id: int
    obj_id: int
    score: float
    R: np.ndarray
    t_mm: np.ndarray
    time_s: float
    line: int  # 1-based line in the file it came from (0 when not from a file)

    @property
    def T_mm(self) -> np.ndarray:
        """4x4 camera-from-model transform, translation in mm."""
        return make_T(self.R, self.t_mm)


@dataclass
class ReadReport:
    """What reading one results file found (filled while streaming)."""

    path: Path | str
    rows: int = 0                 # estimates returned
    reorthonormalised: int = 0    # rotations projected back to SO(3)
    skipped: list[tuple[int, str]] = field(default_factory=list)  # (line, problem)
    missing_time: int = 0         # rows with an empty time field (read as -1)

    def summary(self) -> str:
        """One line for the user."""
        parts = [f"{self.rows} estimates"]
        if self.reorthonormalised:
            parts.append(f"{self.reorthonormalised} rotations re-orthonormalised")
        if self.skipped:
            parts.append(f"{len(self.skipped)} bad rows skipped")
        if self.missing_time:
            parts.append(f"{self.missing_time} rows without time")
        return f"{self.path}: " + ", ".join(parts)


def _clip(text: str, limit: int = 80) -> str:
    """A piece of the user's file for an error message: quoted, at most `limit` characters."""
    return repr(text) if len(text) <= limit else repr(text[:limit]) + f"... ({len(text)} characters)"


class _BadRow(Exception):
    pass


def _int_field(text: str, name: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise _BadRow(f"{name} must be an integer, got {_clip(text)}") from None


def _float_field(text: str, name: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise _BadRow(f"{name} must be a number, got {_clip(text)}") from None
    if not math.isfinite(v):
        raise _BadRow(f"{name} is not finite ({text})")
    return v


def _vector(text: str, n: int, name: str) -> list[float]:
    parts = text.split()
    if len(parts) != n:
        raise _BadRow(f"{name} needs {n} space-separated numbers, got {len(parts)}")
    vals = []
    for p in parts:
        try:
            v = float(p)
        except ValueError:
            raise _BadRow(f"{name} has a non-number {_clip(p)}") from None
        if not math.isfinite(v):
            raise _BadRow(f"{name} contains NaN or infinity ({p})")
        vals.append(v)
    return vals


def _rotation(v: list[float], tol: float = ORTHO_TOL) -> tuple[np.ndarray, bool]:
    """Checked rotation matrix and whether it had to be re-orthonormalised.

    The checks run on plain floats: for one 3x3 matrix that is several times faster than
    numpy, which matters for files with millions of rows."""
    r0, r1, r2 = v[0:3], v[3:6], v[6:9]
    dev = max(abs(r0[0] * r0[0] + r0[1] * r0[1] + r0[2] * r0[2] - 1.0),
              abs(r1[0] * r1[0] + r1[1] * r1[1] + r1[2] * r1[2] - 1.0),
              abs(r2[0] * r2[0] + r2[1] * r2[1] + r2[2] * r2[2] - 1.0),
              abs(r0[0] * r1[0] + r0[1] * r1[1] + r0[2] * r1[2]),
              abs(r0[0] * r2[0] + r0[1] * r2[1] + r0[2] * r2[2]),
              abs(r1[0] * r2[0] + r1[1] * r2[1] + r1[2] * r2[2]))  # max |R R^T - I|
    if dev > tol:
        raise _BadRow(f"R is not orthonormal (max |R R^T - I| = {dev:.3g} > {tol:g}; "
                      "--ortho-tol accepts more)")
    det = (r0[0] * (r1[1] * r2[2] - r1[2] * r2[1]) - r0[1] * (r1[0] * r2[2] - r1[2] * r2[0])
           + r0[2] * (r1[0] * r2[1] - r1[1] * r2[0]))
    if det < 0:
        raise _BadRow(f"R is a reflection (det = {det:.3f}), not a rotation")
    R = np.array(v, dtype=float).reshape(3, 3)
    if dev > ORTHO_KEEP_TOL:
        return orthonormalize(R), True
    return R, False


def _is_header(fields: list[str]) -> bool:
    return bool(fields) and not re.fullmatch(r"[+-]?\d+", fields[0])


def _parse_row(fields: list[str], line: int, dataset: BopDataset | None,
               scenes: frozenset[int], ortho_tol: float = ORTHO_TOL) -> tuple[Estimate, bool, bool]:
    """Validated estimate, whether R was re-orthonormalised, whether time was empty."""
    if len(fields) != len(HEADER):
        raise _BadRow(f"expected {len(HEADER)} comma-separated fields "
                      f"({','.join(HEADER)}), got {len(fields)}")
    scene_id = _int_field(fields[0], "scene_id")
    im_id = _int_field(fields[1], "im_id")
    obj_id = _int_field(fields[2], "obj_id")
    score = _float_field(fields[3], "score")
    R, fixed = _rotation(_vector(fields[4], 9, "R"), ortho_tol)
    t = np.array(_vector(fields[5], 3, "t"), dtype=float)
    missing_time = fields[6] == ""
    time_s = UNKNOWN_TIME if missing_time else _float_field(fields[6], "time")
    if dataset is not None:
        if obj_id not in dataset.models_info:
            raise _BadRow(f"obj_id {obj_id} is not an object of dataset {dataset.name}")
        if scene_id not in scenes:
            raise _BadRow(f"scene {scene_id} is not in dataset {dataset.name} "
                          f"(split {dataset.split})")
        if not dataset.has_image(scene_id, im_id):
            raise _BadRow(f"image {im_id} is not in scene {scene_id} of dataset {dataset.name}")
    return Estimate(scene_id, im_id, obj_id, score, R, t, time_s, line), fixed, missing_time


def _numbered_lines(f: Any) -> Iterator[tuple[int, bytes]]:
    """(line number, bytes) of a binary file, lines ended by \\n, \\r\\n or \\r (as text mode)."""
    lineno = 0
    for chunk in f:
        for piece in chunk.splitlines() or [b""]:
            lineno += 1
            yield lineno, piece


def iter_bop_results(path: Path | str, dataset: BopDataset | None = None,
                     on_bad_row: str = "error", report: ReadReport | None = None,
                     ortho_tol: float = ORTHO_TOL) -> Iterator[Estimate]:
    """Yield the estimates of a BOP results file one by one (validated, see module doc).

    ``on_bad_row``: "error" raises InputError at the first bad row; "skip" records
    (line, problem) in ``report.skipped`` and goes on. The header line is optional.
    """
    if on_bad_row not in ("error", "skip"):
        raise ValueError(f"on_bad_row must be 'error' or 'skip', not {on_bad_row!r}")
    path = Path(path)
    if report is None:
        report = ReadReport(path)
    try:
        f = open(path, "rb")  # decoded line by line, so a bad byte is reported with its line
    except OSError as exc:
        raise InputError(f"cannot open results file: {exc.strerror or exc}", source=path) from None
    seen_content = False
    scenes = frozenset(dataset.scene_ids()) if dataset is not None else frozenset()
    with f:
        for lineno, raw_bytes in _numbered_lines(f):
            problem = None
            if b"\x00" in raw_bytes:  # binary data, or UTF-16 text
                problem = "not a text (UTF-8) file: it contains NUL bytes (binary? UTF-16?)"
            else:
                try:
                    raw = raw_bytes.decode("utf-8-sig" if lineno == 1 else "utf-8")  # BOM is fine
                except UnicodeDecodeError as exc:
                    problem = f"not a text (UTF-8) file: {exc.reason} at byte {exc.start}"
            if problem is not None:
                # On the first line the whole file is unreadable; later, one row is bad.
                if on_bad_row == "error" or not seen_content:
                    raise InputError(problem, source=path, line=lineno)
                report.skipped.append((lineno, problem))
                continue
            text = raw.strip()
            if not text:
                continue
            fields = [p.strip() for p in text.split(",")]
            if not seen_content:
                seen_content = True
                if _is_header(fields):
                    if tuple(fields) != HEADER:
                        raise InputError(f"header must be {','.join(HEADER)}, got {_clip(text)}",
                                         source=path, line=lineno)
                    continue
            try:
                est, fixed, missing_time = _parse_row(fields, lineno, dataset, scenes, ortho_tol)
            except _BadRow as exc:
                if on_bad_row == "error":
                    raise InputError(str(exc), source=path, line=lineno) from None
                report.skipped.append((lineno, str(exc)))
                continue
            report.rows += 1
            report.reorthonormalised += int(fixed)
            report.missing_time += int(missing_time)
            yield est
    if not seen_content:
        raise InputError("results file is empty (expected a header "
                         f"{','.join(HEADER)} and one estimate per line)", source=path)


def read_bop_results(path: Path | str, dataset: BopDataset | None = None,
                     on_bad_row: str = "error", ortho_tol: float = ORTHO_TOL,
                     ) -> tuple[list[Estimate], ReadReport]:
    """Read a whole results file into memory; see iter_bop_results."""
    report = ReadReport(Path(path))
    estimates = list(iter_bop_results(path, dataset, on_bad_row, report, ortho_tol))
    return estimates, report


_BOP_NAME = re.compile(r"^([^_]+)_([A-Za-z0-9]+)-([A-Za-z0-9]+)(?:_.*)?$")


def estimator_name_from_path(path: Path | str) -> str:
    """Estimator name from a results file name.

    BOP convention ``METHOD_DATASET-SPLIT[_anything].csv`` gives METHOD (e.g.
    ``cnos-fastsammegapose_lmo-test_16ab...csv`` -> ``cnos-fastsammegapose``); any other
    name gives its stem.
    """
    stem = Path(path).stem
    m = _BOP_NAME.match(stem)
    return m.group(1) if m else stem


def results_obj_ids(path: Path | str) -> set[int]:
    """The object ids a results file names (its third column), in one light pass.

    For checks before a run starts (can every object be simulated?); rows that do not parse
    are left to :func:`iter_bop_results`, which reports them with their line.
    """
    ids: set[int] = set()
    try:
        with open(path, "rb") as f:
            for line in f:
                fields = line.split(b",", 3)
                if len(fields) == 4 and fields[2].strip().isdigit():
                    ids.add(int(fields[2]))
    except OSError as exc:
        raise InputError(f"cannot open results file: {exc.strerror or exc}", source=path) from None
    return ids


def add_results_options(parser: argparse.ArgumentParser) -> None:
    """--on-bad-row and --ortho-tol: how a results file's rows are checked."""
    parser.add_argument("--on-bad-row", choices=("error", "skip"), default="error",
                        help="a bad results row stops the command (default) or is reported and skipped")
    parser.add_argument("--ortho-tol", type=float, default=ORTHO_TOL,
                        help=f"largest max|R R^T - I| accepted (then re-orthonormalised; default {ORTHO_TOL:g})")
