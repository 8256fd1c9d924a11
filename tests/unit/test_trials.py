"""The per-trial table: round trip, validation, resumable appends."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from grasp_eval_core.errors import InputError
from grasp_eval_core.ids import PosePairId, TrialId
from grasp_eval_core.trials import (TRIAL_COLUMNS, TRIAL_KEY, DuplicateTrialError, PosePair,
                                    TrialRow, TrialsWriter, read_trials, write_trials)


def make_row(im_id: int = 1, gripper: str = "parallel", **kw) -> TrialRow:
    rng = np.random.default_rng(im_id)
    base = dict(estimator="zebrapose", dataset="ycbv", scene_id=48, im_id=im_id, obj_id=5,
                gt_id=0, gripper=gripper, score=0.75, visib_fract=0.93,
                gt_R=Rotation.random(random_state=im_id).as_matrix(),
                gt_t=rng.normal(size=3) * 100 + [0, 0, 800],
                est_R=Rotation.random(random_state=im_id + 100).as_matrix(),
                est_t=rng.normal(size=3) * 100 + [0, 0, 800])
    base.update(kw)
    return TrialRow(**base)


def test_columns_and_key():
    assert TRIAL_COLUMNS[:7] == TRIAL_KEY
    assert [f.name for f in dataclasses.fields(TrialRow)] == list(TRIAL_COLUMNS)
    r = make_row()
    assert r.id == TrialId(PosePairId("zebrapose", "ycbv", 48, 1, 5, 0), "parallel")
    assert str(r.id) == "zebrapose/ycbv/48/1/5/0/parallel"
    assert r.T_gt_mm.shape == (4, 4) and r.T_gt_mm[3, 3] == 1.0


def test_pose_pair_and_trial_are_views_of_one_row():
    r = make_row(3, gripper="underactuated", success=False, fail_stage="lift", te_mm=4.5)
    pair = r.pose_pair
    assert isinstance(pair, PosePair) and not hasattr(pair, "gripper")
    assert pair.id == r.id.pose_pair and str(pair.id) == "zebrapose/ycbv/48/3/5/0"
    np.testing.assert_array_equal(pair.est_t, r.est_t)
    assert pair.score == r.score and pair.visib_fract == r.visib_fract
    # Back to the trial: the pair, the gripper and the outcome given, nothing else.
    assert pair.trial("underactuated", success=False, fail_stage="lift", te_mm=4.5) == r
    assert pair.trial("parallel").id == pair.id.trial("parallel")
    assert pair.trial("parallel").success is None
    moved = dataclasses.replace(pair, est_t=pair.est_t + 1.0)
    assert moved.id == pair.id and moved != pair  # same pair, another pose: the arrays count
    with pytest.raises(TypeError):
        hash(pair)  # the arrays are not hashable: the id is


def test_round_trip_is_exact(tmp_path):
    rows = [make_row(1), make_row(2, success=True, fail_stage=None, re_deg=3.25, te_mm=12.5),
            make_row(3, gripper="underactuated", success=False, fail_stage="lift",
                     final_dev_mm=81.0, add_s_mm=5.5, mssd_mm=9.0, mspd_px=4.0,
                     te_view_mm=11.0, score=None, visib_fract=None)]
    p = tmp_path / "t.csv"
    assert write_trials(p, rows) == 3
    back = read_trials(p)
    assert back == rows
    assert back[0].success is None and back[1].success is True and back[2].success is False
    assert back[2].fail_stage == "lift" and back[2].score is None
    assert p.read_text().splitlines()[0] == ",".join(TRIAL_COLUMNS)


def test_missing_column_is_an_error(tmp_path):
    p = tmp_path / "t.csv"
    write_trials(p, [make_row()])
    lines = p.read_text().splitlines()
    cols = lines[0].split(",")
    i = cols.index("est_t")
    p.write_text("\n".join(",".join(c for j, c in enumerate(ln.split(",")) if j != i)
                           for ln in lines) + "\n")
    with pytest.raises(InputError, match="lacks column.*est_t"):
        read_trials(p)


def test_extra_columns_are_ignored(tmp_path):
    p = tmp_path / "t.csv"
    write_trials(p, [make_row()])
    lines = p.read_text().splitlines()
    p.write_text("note," + lines[0] + "\nhello," + lines[1] + "\n")
    assert read_trials(p) == [make_row()]
    # The writer keeps such a table's column layout when appending.
    with TrialsWriter(p) as w:
        w.write(make_row(2))
    assert read_trials(p) == [make_row(), make_row(2)]
    assert p.read_text().splitlines()[2].startswith(",zebrapose,")


@pytest.mark.parametrize("column,value,match", [
    ("scene_id", "x", "column scene_id: expected an integer"),
    ("success", "yes", "column success: expected 1, 0 or empty"),
    ("gt_R", "1 0 0", "column gt_R: expected 9"),
    ("est_R", "2 0 0 0 2 0 0 0 2", "column est_R: not a rotation"),
    ("est_t", "1 nan 3", "column est_t: contains NaN"),
    ("re_deg", "abc", "column re_deg: expected a number"),
    ("estimator", "", "column estimator: must not be empty"),
    ("dataset", "ycbv/test", "column dataset: 'ycbv/test' must not contain '/'"),  # an id field
])
def test_bad_cells_name_line_and_column(tmp_path, column, value, match):
    p = tmp_path / "t.csv"
    write_trials(p, [make_row(1), make_row(2)])
    lines = p.read_text().splitlines()
    cells = lines[2].split(",")
    cells[TRIAL_COLUMNS.index(column)] = value
    lines[2] = ",".join(cells)
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=match) as exc:
        read_trials(p)
    assert exc.value.line == 3


def test_duplicates_in_file_are_an_error(tmp_path):
    p = tmp_path / "t.csv"
    write_trials(p, [make_row(1)])
    p.write_text(p.read_text() + p.read_text().splitlines()[1] + "\n")
    with pytest.raises(InputError, match="duplicate trial"):
        read_trials(p)
    with pytest.raises(DuplicateTrialError):
        write_trials(tmp_path / "u.csv", [make_row(1), make_row(1)])


def test_writer_appends_and_refuses_duplicates(tmp_path):
    p = tmp_path / "sub" / "t.csv"
    with TrialsWriter(p) as w:
        w.write(make_row(1))
        w.write(make_row(1, gripper="underactuated"))
        with pytest.raises(DuplicateTrialError, match="already in the table"):
            w.write(make_row(1, success=True))
        assert w.has(make_row(1).id) and len(w) == 2
    with TrialsWriter(p) as w:
        assert len(w) == 2 and w.has(TrialId.parse("zebrapose/ycbv/48/1/5/0/underactuated"))
        assert w.keys == {make_row(1).id, make_row(1, gripper="underactuated").id}
        assert not w.has(make_row(2).id)
        w.write(make_row(2))
        with pytest.raises(DuplicateTrialError):
            w.write(make_row(1))
    assert [r.id for r in read_trials(p)] == [make_row(i, g).id for i, g in
                                                 [(1, "parallel"), (1, "underactuated"),
                                                  (2, "parallel")]]
    assert p.read_text().count("estimator,") == 1  # header written once


def test_writer_resumes_after_truncated_last_line(tmp_path):
    p = tmp_path / "t.csv"
    with TrialsWriter(p) as w:
        w.write(make_row(1))
        w.write(make_row(2))
    text = p.read_text()
    cut = text[: text.rstrip("\n").rfind("\n") + 1 + 40]  # row 2 half written (crash)
    p.write_text(cut)
    with pytest.raises(InputError):
        read_trials(p)  # the partial line is a bad row for a reader
    with TrialsWriter(p) as w:
        assert w.truncated_bytes == 40
        assert len(w) == 1 and not w.has(make_row(2).id)
        w.write(make_row(2))
    assert read_trials(p) == [make_row(1), make_row(2)]


def test_writer_with_partial_header(tmp_path):
    p = tmp_path / "t.csv"
    p.write_text("estimator,dataset,sce")
    with TrialsWriter(p) as w:
        w.write(make_row(1))
    assert read_trials(p) == [make_row(1)]


def test_row_validation_on_write(tmp_path):
    with TrialsWriter(tmp_path / "t.csv") as w:
        with pytest.raises(ValueError, match="estimator"):
            w.write(make_row(estimator="a,b"))
        with pytest.raises(ValueError, match="re_deg"):
            w.write(make_row(re_deg=float("nan")))
        assert len(w) == 0


def test_errored_trials_log_survives_a_cut_line_and_names_a_bad_one(tmp_path):
    from grasp_eval_core.ids import TrialId
    from grasp_eval_core.trials import ErroredTrials

    log = ErroredTrials(tmp_path / "trials.csv")
    assert log.path.name == "trials.errored.csv" and log.read() == {}
    trial = TrialId.parse("est/ycbv/48/1/5/0/parallel")
    log.append(trial, "RuntimeError: boom,\nand more")
    assert log.read() == {trial: "RuntimeError: boom, and more"}
    with open(log.path, "a", encoding="utf-8") as f:
        f.write("est/ycbv/48/1/6/0/para")  # a crash in the middle of a write
    assert log.read() == {trial: "RuntimeError: boom, and more"}
    log.path.write_text("trial_id,error\nnot-an-id,x\n", encoding="utf-8")
    with pytest.raises(InputError, match=r"trials.errored.csv:2: trial id .not-an-id"):
        log.read()
