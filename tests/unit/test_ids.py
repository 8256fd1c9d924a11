"""Pose pair and trial ids: one string form each, read back exactly, bad text named."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from grasp_eval_core.errors import InputError
from grasp_eval_core.ids import PosePairId, TrialId

PAIR = PosePairId("zebrapose", "ycbv", 48, 1, 5, 0)


def test_string_forms():
    assert str(PAIR) == "zebrapose/ycbv/48/1/5/0"
    assert str(PAIR.trial("parallel")) == "zebrapose/ycbv/48/1/5/0/parallel"
    assert str(PosePairId("e", "lmo", 2, 3, 1, -1)) == "e/lmo/2/3/1/-1"  # gt_id unknown


@pytest.mark.parametrize("pair", [PAIR, PosePairId("e", "lmo", 2, 3, 1, -1),
                                  PosePairId("lab-megapose.v2", "tless", 0, 0, 30, 12)])
def test_parse_reads_back_what_str_writes(pair):
    assert PosePairId.parse(str(pair)) == pair
    trial = TrialId(pair, "underactuated")
    assert TrialId.parse(str(trial)) == trial


_NAME = st.text(st.characters(blacklist_characters='\n\r/,"', blacklist_categories=("Cs",)), min_size=1)
_INT = st.integers(-1, 10**12)


@given(estimator=_NAME, dataset=_NAME,
       numbers=st.tuples(_INT, _INT, _INT, _INT), gripper=_NAME)
def test_any_valid_id_reads_back_as_itself(estimator, dataset, numbers, gripper):
    pair = PosePairId(estimator, dataset, *numbers)
    assert PosePairId.parse(str(pair)) == pair
    assert TrialId.parse(str(pair.trial(gripper))) == pair.trial(gripper)


@pytest.mark.parametrize("estimator,problem", [
    ("lab/megapose", "must not contain '/'"), ("lab,v2", "must not contain ','"),
    ('say "hi"', "must not contain '\"'"), ("a\nb", "must not contain a line break")])
def test_one_rule_for_names_in_ids_and_the_table(estimator, problem):
    """The ids and the trials table refuse the same names, with the same words."""
    from grasp_eval_core.trials import TrialRow, format_row

    with pytest.raises(ValueError, match=problem):
        PosePairId(estimator, "ycbv", 48, 1, 5, 0)
    with pytest.raises(InputError, match=problem):
        TrialId.parse(f"{estimator}/ycbv/48/1/5/0/parallel")
    row = TrialRow(estimator=estimator, dataset="ycbv", scene_id=48, im_id=1, obj_id=5, gt_id=0,
                   gripper="parallel", score=1.0, visib_fract=1.0, gt_R=np.eye(3),
                   gt_t=np.zeros(3), est_R=np.eye(3), est_t=np.zeros(3))
    with pytest.raises(ValueError, match=problem):
        format_row(row)


def test_ids_are_hashable_values_ordered_by_field():
    a = PosePairId("e", "ycbv", 48, 9, 5, 0)
    b = PosePairId("e", "ycbv", 48, 10, 5, 0)
    assert a < b and str(a) > str(b)  # by image number, not by text
    assert len({a, PosePairId("e", "ycbv", 48, 9, 5, 0), b}) == 2
    assert a.trial("parallel") < a.trial("underactuated") < b.trial("parallel")
    # Message and numpy integers make the same id (and hash) as plain ints.
    c = PosePairId("e", "ycbv", np.uint32(48), np.int64(9), 5, np.int32(0))
    assert c == a and hash(c) == hash(a) and type(c.scene_id) is int and str(c) == str(a)


@pytest.mark.parametrize("text,problem", [
    ("zebrapose/ycbv/48/1/5", "6 pose pair fields"),
    ("ycbv/48/1/5/0", "6 pose pair fields"),
    ("", "6 pose pair fields"),
    ("zebrapose/ycbv/48/1/five/0", "obj_id must be an integer, got 'five'"),
    ("zebrapose/ycbv/48/01/5/0", "im_id must be an integer, got '01'"),   # not the form str() writes
    ("zebrapose/ycbv/ 48/1/5/0", "scene_id must be an integer"),
    ("zebrapose/ycbv/48/1/5/+0", "gt_id must be an integer"),
    ("zebrapose/ycbv/48/1/5/-0", "gt_id must be an integer"),
    ("zebrapose//48/1/5/0", "dataset must be a non-empty string"),
    ("/ycbv/48/1/5/0", "estimator must be a non-empty string"),
])
def test_bad_pose_pair_ids_name_the_text_and_the_problem(text, problem):
    with pytest.raises(InputError) as exc:
        PosePairId.parse(text)
    assert repr(text) in str(exc.value) and problem in str(exc.value)


@pytest.mark.parametrize("text,problem", [
    ("zebrapose/ycbv/48/1/5/0", "6 pose pair fields"),  # a pose pair id: "0" taken as gripper
    ("zebrapose/ycbv/48/1/5/0/", "no gripper after the last '/'"),
    ("parallel", "no gripper"),
    ("zebrapose/ycbv/48/1/x/0/parallel", "obj_id must be an integer, got 'x'"),
])
def test_bad_trial_ids_name_the_text_and_the_problem(text, problem):
    with pytest.raises(InputError) as exc:
        TrialId.parse(text)
    assert repr(text) in str(exc.value) and problem in str(exc.value)


def test_fields_that_would_not_read_back_are_refused():
    with pytest.raises(ValueError, match="dataset 'ycbv/x' must not contain '/'"):
        PosePairId("e", "ycbv/x", 1, 1, 1, 0)
    with pytest.raises(ValueError, match="gripper 'a/b' must not contain '/'"):
        PAIR.trial("a/b")
    with pytest.raises(ValueError, match="gripper must be a non-empty string"):
        PAIR.trial("")
    with pytest.raises(ValueError, match="im_id must be an integer"):
        PosePairId("e", "ycbv", 48, 1.0, 5, 0)
    with pytest.raises(ValueError, match="gt_id must be an integer"):
        PosePairId("e", "ycbv", 48, 1, 5, True)
    with pytest.raises(ValueError, match="must be a PosePairId"):
        TrialId(str(PAIR), "parallel")
