"""BOP results files: one test per class of bad row, skip mode, streaming, names."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from grasp_eval_core.bop import BopDataset
from grasp_eval_core.demo_dataset import make_demo_dataset
from grasp_eval_core.errors import InputError
from grasp_eval_core.results import (ReadReport, estimator_name_from_path,
                                          iter_bop_results, read_bop_results)

HEADER = "scene_id,im_id,obj_id,score,R,t,time"
R0 = Rotation.from_euler("xyz", [10, 20, 30], degrees=True).as_matrix()


def row(scene=48, im=1, obj=2, score="0.9", R=R0, t="10 -20 800", time="0.1") -> str:
    r = R if isinstance(R, str) else " ".join(repr(float(v)) for v in np.ravel(R))
    return f"{scene},{im},{obj},{score},{r},{t},{time}"


@pytest.fixture(scope="module")
def ds(tmp_path_factory) -> BopDataset:
    return BopDataset(make_demo_dataset(tmp_path_factory.mktemp("demo"), seed=1, n_scenes=1,
                                        images_per_scene=2))


def write(tmp_path: Path, *lines: str, header: bool = True) -> Path:
    p = tmp_path / "m_ycbv-test.csv"
    p.write_text("\n".join(([HEADER] if header else []) + list(lines)) + "\n")
    return p


def test_good_rows(tmp_path, ds):
    p = write(tmp_path, row(), row(im=2, obj=3, score="0.5", time="-1"))
    ests, rep = read_bop_results(p, ds)
    assert rep.rows == 2 and rep.reorthonormalised == 0 and rep.skipped == []
    e = ests[0]
    assert (e.scene_id, e.im_id, e.obj_id, e.line) == (48, 1, 2, 2)
    np.testing.assert_array_equal(e.R, R0)
    np.testing.assert_array_equal(e.t_mm, [10, -20, 800])
    assert e.score == 0.9 and e.time_s == 0.1 and ests[1].line == 3


def test_header_optional_and_whitespace(tmp_path):
    p = tmp_path / "x.csv"
    p.write_text(" scene_id , im_id,obj_id,score,R,t,time \n\n" + row().replace(",", " , ") + "\n")
    assert read_bop_results(p)[1].rows == 1
    p.write_text(row() + "\n" + row(im=5) + "\n")
    ests, _ = read_bop_results(p)
    assert [e.im_id for e in ests] == [1, 5]


def test_wrong_header(tmp_path):
    p = tmp_path / "x.csv"
    p.write_text("scene,image,obj,score,R,t,time\n" + row() + "\n")
    with pytest.raises(InputError, match="header"):
        read_bop_results(p)


@pytest.mark.parametrize("bad,match", [
    (row() + ",extra", "expected 7 comma-separated fields"),
    ("48,1,2,0.9", "expected 7"),
    (row(t="1 2"), "t needs 3"),
    (row(R="1 0 0 0 1 0 0 0"), "R needs 9"),
    (row(t="1 nan 3"), "NaN or infinity"),
    (row(t="1 inf 3"), "NaN or infinity"),
    (row(score="nan"), "score is not finite"),
    (row(score="high"), "score must be a number"),
    (row(time="soon"), "time must be a number"),
    (row(scene="x"), "scene_id must be an integer"),
    (row(R=R0 * 1.1), "not orthonormal"),
    (row(R=R0 @ np.diag([1.0, 1.0, -1.0])), "reflection"),
])
def test_bad_row_classes(tmp_path, bad, match):
    p = write(tmp_path, row(), bad)
    with pytest.raises(InputError, match=match) as exc:
        read_bop_results(p)
    assert exc.value.line == 3 and exc.value.source == str(p)
    assert f"{p}:3:" in str(exc.value)


@pytest.mark.parametrize("bad,match", [
    (row(obj=77), "obj_id 77 is not an object"),
    (row(scene=12), "scene 12 is not in dataset"),
    (row(im=999), "image 999 is not in scene 48"),
])
def test_rows_checked_against_dataset(tmp_path, ds, bad, match):
    p = write(tmp_path, bad)
    assert read_bop_results(p)[1].rows == 1  # fine without a dataset
    with pytest.raises(InputError, match=match):
        read_bop_results(p, ds)


def test_slightly_off_rotation_is_reorthonormalised(tmp_path):
    R = R0 + 1e-4 * np.arange(9).reshape(3, 3) / 9
    ests, rep = read_bop_results(write(tmp_path, row(R=R), row()))
    assert rep.reorthonormalised == 1
    np.testing.assert_allclose(ests[0].R @ ests[0].R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(ests[0].R) == pytest.approx(1.0)
    np.testing.assert_allclose(ests[0].R, R0, atol=1e-3)


def test_orthonormality_tolerance_is_1e3_by_default_and_adjustable(tmp_path):
    R = R0.copy()
    R[0] *= 1.0025  # max |R R^T - I| = 5e-3: beyond the default 1e-3
    path = write(tmp_path, row(R=R))
    with pytest.raises(InputError, match=r":2: R is not orthonormal .* > 0.001"):
        read_bop_results(path)
    ests, rep = read_bop_results(path, ortho_tol=1e-2)
    assert rep.reorthonormalised == 1
    np.testing.assert_allclose(ests[0].R @ ests[0].R.T, np.eye(3), atol=1e-12)


def test_empty_file(tmp_path):
    p = tmp_path / "e.csv"
    p.write_text("")
    with pytest.raises(InputError, match="empty"):
        read_bop_results(p)
    p.write_text("\n  \n")
    with pytest.raises(InputError, match="empty"):
        read_bop_results(p)


def test_header_only_is_zero_rows(tmp_path):
    assert read_bop_results(write(tmp_path))[1].rows == 0


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="cannot open"):
        read_bop_results(tmp_path / "nope.csv")


def test_skip_mode_counts(tmp_path, ds):
    p = write(tmp_path, row(), row(obj=77), row(t="1 2"), row(im=2), row(R=R0 * 2))
    ests, rep = read_bop_results(p, ds, on_bad_row="skip")
    assert [e.line for e in ests] == [2, 5]
    assert rep.rows == 2 and [ln for ln, _ in rep.skipped] == [3, 4, 6]
    assert "obj_id 77" in rep.skipped[0][1]
    assert "3 bad rows skipped" in rep.summary()


def test_streaming_is_lazy(tmp_path):
    # A bad row far down is reached only when iterated that far.
    p = write(tmp_path, *([row()] * 50), "garbage")
    it = iter_bop_results(p, report=(rep := ReadReport(p)))
    first = [next(it) for _ in range(10)]
    assert len(first) == 10 and rep.rows == 10
    with pytest.raises(InputError, match=":52:"):
        list(it)


def test_empty_time_is_unknown(tmp_path):
    ests, rep = read_bop_results(write(tmp_path, row(time="")))
    assert ests[0].time_s == -1.0 and rep.missing_time == 1


def test_estimator_name_from_path():
    assert estimator_name_from_path("/x/cnos-fastsammegapose_lmo-test_16ab01bd-f020.csv") \
        == "cnos-fastsammegapose"
    assert estimator_name_from_path("zebrapose_ycbv-test.csv") == "zebrapose"
    assert estimator_name_from_path("ycbv-3-gdrnpp.csv") == "ycbv-3-gdrnpp"
    assert estimator_name_from_path("my_estimates.csv") == "my_estimates"
