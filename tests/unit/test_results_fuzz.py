"""Fuzz the BOP results reader with mutations of a valid row (hypothesis, bounded in time).

Whatever the line, the reader either yields a valid Estimate (finite t, a proper rotation:
orthonormal to 1e-9 when re-orthonormalised, within 1e-6 when kept as written, det +1, and
the very numbers of the file) or raises InputError naming the file (and the line, except for
a file that is not UTF-8 text). No other exception type may escape. With
``on_bad_row="skip"`` row problems never raise: every non-blank line is either an estimate
or a counted skipped row.
"""
from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from grasp_eval_core.bop import BopDataset
from grasp_eval_core.demo_dataset import make_demo_dataset
from grasp_eval_core.errors import InputError
from grasp_eval_core.results import HEADER, ReadReport, iter_bop_results

HEAD = ",".join(HEADER)
FUZZ = settings(max_examples=300, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])
_counter = itertools.count()


@pytest.fixture(scope="module")
def env(tmp_path_factory: pytest.TempPathFactory) -> dict:
    root = make_demo_dataset(tmp_path_factory.mktemp("fuzzdemo"), seed=0, n_scenes=1,
                             images_per_scene=1)
    ds = BopDataset(root)
    gt = ds.gt(48, 1)[0]
    fields = ["48", "1", str(gt.obj_id), "0.9", " ".join(repr(float(v)) for v in gt.R.ravel()),
              " ".join(repr(float(v)) for v in gt.t_mm), "0.25"]
    return {"ds": ds, "fields": fields, "dir": tmp_path_factory.mktemp("fuzz")}


# ---------------------------------------------------------------------------- the grammar

_special_floats = st.sampled_from(["nan", "NaN", "-nan", "inf", "-inf", "Infinity", "1e400",
                                   "-1e400", "1e308", "1e-320", "0", "-0", "", " ", "1e", ".",
                                   "0x10", "1_0", "١", "1,5", "+", "--1", "1e+", "9" * 400])
_float_text = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.floats(min_value=-1e6, max_value=1e6).map(lambda x: f"{x:.6g}"),
    _special_floats)
_junk = st.one_of(st.text(max_size=30),
                  st.binary(max_size=30).map(lambda b: b.decode("latin-1")),
                  _special_floats)


@st.composite
def mutated_row(draw, base: list[str]) -> str:
    """A line derived from the valid row by a few grammar-level mutations."""
    fields = list(base)
    for _ in range(draw(st.integers(0, 3))):
        op = draw(st.sampled_from(["drop", "insert", "replace", "number", "vector_len",
                                   "vector_value", "perturb_R", "int", "separator", "bytes"]))
        i = draw(st.integers(0, max(len(fields) - 1, 0)))
        if op == "drop" and fields:
            del fields[i]
        elif op == "insert":
            fields.insert(i, draw(_junk))
        elif op == "replace" and fields:
            fields[i] = draw(_junk)
        elif op == "number" and fields:
            fields[i] = draw(_float_text)
        elif op == "vector_len" and len(fields) > 5:
            j = draw(st.sampled_from([4, 5]))
            parts = fields[j].split()
            k = draw(st.integers(0, 12))
            fields[j] = " ".join((parts * 2)[:k])
        elif op == "vector_value" and len(fields) > 5:
            j = draw(st.sampled_from([4, 5]))
            parts = fields[j].split() or ["0"]
            parts[draw(st.integers(0, len(parts) - 1))] = draw(_float_text)
            fields[j] = " ".join(parts)
        elif op == "perturb_R" and len(fields) > 4:
            # Near-rotations on both sides of the thresholds (1e-6 keep, 1e-3 reject).
            try:
                vals = [float(p) for p in fields[4].split()]
            except ValueError:
                continue
            if not vals:
                continue
            k = draw(st.integers(0, len(vals) - 1))
            eps = draw(st.sampled_from([1e-9, 1e-7, 5e-7, 2e-6, 1e-4, 9e-4, 1.1e-3, 0.1, -2.0]))
            vals[k] = vals[k] * (1 + eps) + eps
            fields[4] = " ".join(repr(v) for v in vals)
        elif op == "int" and len(fields) > 2:
            j = draw(st.integers(0, 2))
            fields[j] = draw(st.one_of(st.integers(-2**70, 2**70).map(str),
                                       st.sampled_from(["48", "1", "2", "4", "12", "99", "0",
                                                        "-1", "1.0", "4 8", "", "0048"])))
        elif op == "separator":
            sep = draw(st.sampled_from([";", "\t", "|", ", ", " ,", ",,"]))
            line = ",".join(fields)
            n = draw(st.integers(1, 6))
            return line.replace(",", sep, n)
        elif op == "bytes":
            fields.append(draw(st.text(alphabet=st.characters(codec="utf-8"), max_size=10)))
    return ",".join(fields)


# ---------------------------------------------------------------------------- the checks


def _file(env: dict, lines: list[str], header: bool, raw: tuple[int, bytes] | None = None) -> Path:
    """Write the lines (UTF-8); ``raw`` = (position, bytes) splices raw bytes in."""
    p = env["dir"] / f"m{next(_counter)}_ycbv-test.csv"
    data = ("\n".join(([HEAD] if header else []) + lines) + "\n").encode("utf-8")
    if raw is not None:
        pos = raw[0] % (len(data) + 1)
        data = data[:pos] + raw[1] + data[pos:]
    p.write_bytes(data)
    return p


def _row_numbers(text: str, n: int) -> list[float] | None:
    try:
        vals = [float(x) for x in text.split()]
    except ValueError:
        return None
    return vals if len(vals) == n else None


def _check_estimate(est, raw_fields: list[str] | None, fixed: bool) -> None:
    R, t = est.R, est.t_mm
    assert R.shape == (3, 3) and t.shape == (3,)
    assert np.all(np.isfinite(R)) and np.all(np.isfinite(t))
    assert math.isfinite(est.score) and math.isfinite(est.time_s)
    dev = np.abs(R @ R.T - np.eye(3)).max()
    assert dev < (1e-9 if fixed else 1.01e-6), dev
    assert abs(np.linalg.det(R) - 1.0) < 1e-5
    if raw_fields is not None:  # no silently wrong numbers: what the file says
        assert np.array_equal(t, np.array(_row_numbers(raw_fields[5], 3)))
        if not fixed:
            assert np.array_equal(R.ravel(), np.array(_row_numbers(raw_fields[4], 9)))
        assert (est.scene_id, est.im_id, est.obj_id) == tuple(int(x) for x in raw_fields[:3])


def _read_all(path: Path, dataset: BopDataset, on_bad_row: str):
    report = ReadReport(path)
    n_before = 0
    out = []
    for est in iter_bop_results(path, dataset, on_bad_row=on_bad_row, report=report):
        out.append((est, report.reorthonormalised > n_before))
        n_before = report.reorthonormalised
    return out, report


@FUZZ
@given(data=st.data())
def test_fuzz_error_mode(env, data):
    lines = data.draw(st.lists(mutated_row(env["fields"]), min_size=1, max_size=3))
    header = data.draw(st.booleans())
    raw = data.draw(st.one_of(st.none(), st.none(), st.none(),
                              st.tuples(st.integers(0, 10**6), st.binary(min_size=1, max_size=6))))
    p = _file(env, lines, header, raw)
    try:
        out, report = _read_all(p, env["ds"], "error")
    except InputError as exc:
        event(f"InputError: {exc.problem.split(' ')[0]}")
        assert exc.source == str(p)
        assert exc.line is not None or exc.problem.startswith(
            ("not a text (UTF-8) file", "results file is empty")), str(exc)
        assert str(exc).startswith(str(p))
        return
    event(f"{len(out)} estimates")
    if raw is not None:
        return  # spliced bytes may shift lines: the numbers are checked on clean files
    by_line = {i + 1 + int(header): ln for i, ln in enumerate(lines)}
    for est, fixed in out:
        raw = by_line.get(est.line)
        fields = [f.strip() for f in raw.strip().split(",")] if raw is not None else None
        _check_estimate(est, fields if fields and len(fields) == 7 else None, fixed)
    assert report.rows == len(out)


@FUZZ
@given(data=st.data())
def test_fuzz_skip_mode_never_raises_for_rows(env, data):
    lines = data.draw(st.lists(mutated_row(env["fields"]), min_size=1, max_size=4))
    p = _file(env, lines, header=True)
    out, report = _read_all(p, env["ds"], "skip")
    event(f"{len(report.skipped)} skipped, {report.reorthonormalised} re-orthonormalised")
    for est, fixed in out:
        _check_estimate(est, None, fixed)
    with open(p, encoding="utf-8", newline="") as f:
        content_lines = [i for i, ln in enumerate(f, start=1) if ln.strip()][1:]
    assert report.rows == len(out)
    assert report.rows + len(report.skipped) == len(content_lines)
    assert sorted([e.line for e, _ in out] + [ln for ln, _ in report.skipped]) == content_lines
    assert all(problem for _, problem in report.skipped)


def test_fuzz_base_row_is_valid(env):
    # The grammar's starting point reads back exactly (so the fuzz explores real mutations).
    p = _file(env, [",".join(env["fields"])], header=True)
    out, report = _read_all(p, env["ds"], "error")
    assert len(out) == 1 and report.skipped == []
    _check_estimate(out[0][0], env["fields"], out[0][1])
