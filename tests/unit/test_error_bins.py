"""Success against error, published and simulated (grasp_eval/error_bins.py): the bins and
the per-cell report."""
from __future__ import annotations

import math

import pytest

from grasp_eval.error_bins import ROTATION_BINS_DEG, binned, markdown, report


def test_binned_counts_each_pair_once_and_gives_both_rates() -> None:
    bins = binned([1.0, 3.0, 3.5, 20.0], [1, 1, 0, 0], [1, 1, 1, 1], ROTATION_BINS_DEG)
    assert [b["pairs"] for b in bins] == [1, 2, 0, 0, 1]
    assert bins[1]["published"] == pytest.approx(0.5) and bins[1]["simulated"] == 1.0
    assert math.isnan(bins[2]["published"])  # an empty bin has no rate
    assert (bins[0]["lo"], bins[0]["hi"]) == (0.0, 2.0)


def test_report_and_markdown_per_cell() -> None:
    rows = [{"obj_id": 5, "gripper": "parallel", "published": p, "sim": s, "re_deg": re, "te_mm": te}
            for p, s, re, te in [(1, 1, 1.0, 3.0), (0, 1, 10.0, 30.0), (0, 0, 10.0, 50.0)]]
    (cell,) = report(rows)["cells"]
    assert (cell["pairs"], cell["published"]) == (3, pytest.approx(1 / 3))
    assert cell["simulated"] == pytest.approx(2 / 3)
    text = markdown({"cells": [cell]})
    assert "**object 5, parallel** (3 pairs; published 0.333, simulated 0.667)" in text
    assert "| rotation error | 0-2 deg | 8-16 deg |" in text
    assert "| translation error | 0-5 mm | 20-40 mm | ≥40 mm |" in text
