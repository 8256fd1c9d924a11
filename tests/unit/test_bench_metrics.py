"""`bench metrics` on a small cylinder: every row printed, values checked against the references.

The figures themselves are the benchmark's business (timings are not asserted); what is
tested is that the command runs end to end, prints a row per metric, error level and batch,
and reports agreement with the BOP-definition references only when the values agree.
"""
from __future__ import annotations

import re

import pytest

from metrics_node import bench, pose_error

ARGS = ["--vertices", "1500", "--repeats", "3", "--reference-repeats", "2"]
ROW = re.compile(r"^\s+(ADD|ADI|MSSD|MSPD)( x\d+)?\s+(small|typical)\s+([\d.]+)\s+([\d.]+)\s+([\d.]+)x\s+(\S+)$")


def _rows(out: str) -> list[tuple[str, str, float]]:
    rows = []
    for line in out.splitlines():
        m = ROW.match(line)
        if m:
            rows.append((m.group(1) + (m.group(2) or ""), m.group(3), float(m.group(7))))
    return rows


def test_bench_metrics_prints_every_metric_and_agrees_with_the_references(capsys):
    assert bench.main(ARGS) == 0
    out = capsys.readouterr().out
    rows = _rows(out)
    names = {name for name, _, _ in rows}
    assert {"ADD", "ADI", "MSSD", "MSPD", "ADI x30", "MSSD x30", "MSPD x30"} <= names, out
    assert {level for _, level, _ in rows} == {"small", "typical"}
    assert len(rows) == 2 * 7
    assert all(diff <= 1e-9 for _, _, diff in rows), out
    assert "values: ours == reference to 1e-9 relative on every pose" in out


def test_bench_metrics_reports_a_difference_and_exits_non_zero(capsys, monkeypatch):
    # A metric off by 1e-6 relative must be caught by the benchmark's own comparison.
    true_adi = pose_error.adi
    monkeypatch.setattr(pose_error, "adi", lambda *a: true_adi(*a) * (1.0 + 1e-6))
    assert bench.main(ARGS) == 1
    out = capsys.readouterr().out
    assert "values DIFFER from the reference" in out
    adi_rows = [diff for name, _, diff in _rows(out) if name == "ADI"]
    assert adi_rows and all(diff == pytest.approx(1e-6, rel=1e-3) for diff in adi_rows)


def test_ours_and_the_reference_are_timed_side_by_side_in_every_round():
    # Each round runs every pose of one side, then of the other, so a slow spell of a shared
    # machine falls on both; each pose keeps its best time and the last round's values.
    calls = []

    def ours(k):
        calls.append(("ours", k))
        return 10 * k

    def theirs(k):
        calls.append(("theirs", k))
        return 20 * k

    (a, a_ms), (b, b_ms) = bench._side_by_side([(ours, [(1,), (2,), (3,)]), (theirs, [(1,)])], 2)
    assert calls == [("ours", 1), ("ours", 2), ("ours", 3), ("theirs", 1)] * 2
    assert a == [10, 20, 30] and b == [20]
    assert len(a_ms) == 3 and len(b_ms) == 1 and all(0.0 <= t < 1e3 for t in a_ms + b_ms)
