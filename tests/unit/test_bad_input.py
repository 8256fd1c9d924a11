"""Bad input, one test per class: every problem is an InputError naming file, line and problem.

The base is a one-scene, one-image demo dataset; each test breaks a copy of it (or of a
valid results / trials file) in one way and checks the exact kind of message the user gets.
Model-file problems that still load (not watertight, metres) are warnings (ModelWarning).
"""
from __future__ import annotations

import csv
import json
import os
import shutil
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import numpy as np
import pytest

from grasp_eval_core.bop import BopDataset, ModelWarning, load_model_mesh
from grasp_eval_core.demo_dataset import make_demo_dataset
from grasp_eval_core.errors import InputError
from pose_estimate_bridge.live import FramePlayer, LiveEstimate, LivePairing, RejectionLog
from grasp_eval_core.results import HEADER, read_bop_results
from grasp_eval_core.trials import TRIAL_COLUMNS, TrialRow, read_trials, write_trials

HEAD = ",".join(HEADER)
SCENE, IM = 48, 1  # the demo dataset's first scene and image
MAX_MESSAGE = 500  # a user-facing error must fit on a screen line or two
# The streamed big file. 64 MB is enough to tell streaming from accumulating: a reader that
# kept the rows would grow by about 3x the file (the control test below), ~190 MB against
# the 50 MB bound. A 1 GB file (4.7 million rows, ~0 MB growth measured) takes minutes:
# GRASP_EVAL_BIG_RESULTS_MB=1024.
SIZE_MB = float(os.environ.get("GRASP_EVAL_BIG_RESULTS_MB", 64))


# ---------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def demo_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Pristine demo dataset (never modified; tests break copies)."""
    return make_demo_dataset(tmp_path_factory.mktemp("demo"), seed=0, n_scenes=1,
                             images_per_scene=1)


@pytest.fixture(scope="module")
def dataset(demo_root: Path) -> BopDataset:
    return BopDataset(demo_root)


@pytest.fixture
def broken(demo_root: Path, tmp_path: Path) -> Path:
    """A private copy of the demo dataset to break."""
    dst = tmp_path / "ycbv"
    shutil.copytree(demo_root, dst)
    return dst


@pytest.fixture(scope="module")
def gt0(dataset: BopDataset):
    return dataset.gt(SCENE, IM)[0]


def _row(gt, *, scene: int = SCENE, im: int = IM, obj: int | None = None,
         R: str | None = None, t: str | None = None, score: str = "0.9", time: str = "0.1") -> str:
    R = R if R is not None else " ".join(repr(float(v)) for v in gt.R.ravel())
    t = t if t is not None else " ".join(repr(float(v)) for v in gt.t_mm)
    return f"{scene},{im},{gt.obj_id if obj is None else obj},{score},{R},{t},{time}"


def _write(tmp_path: Path, *lines: str, name: str = "est_ycbv-test.csv") -> Path:
    p = tmp_path / name
    p.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return p


def _error(path: Path, dataset: BopDataset | None = None, **kw) -> InputError:
    with pytest.raises(InputError) as exc:
        read_bop_results(path, dataset, **kw)
    return exc.value


def _assert_where(err: InputError, path: Path, line: int | None) -> None:
    """The message starts with FILE:LINE (or FILE) and is one short line."""
    msg = str(err)
    assert err.source == str(path)
    assert err.line == line
    prefix = f"{path}:{line}: " if line is not None else f"{path}: "
    assert msg.startswith(prefix), msg
    assert "\n" not in msg and len(msg) < MAX_MESSAGE, msg[:1000]


# ---------------------------------------------------------------------------- results CSV


def test_results_wrong_column_count(tmp_path, dataset, gt0):
    p = _write(tmp_path, HEAD, _row(gt0), _row(gt0) + ",extra")
    err = _error(p, dataset)
    _assert_where(err, p, 3)
    assert "expected 7 comma-separated fields" in err.problem and "got 8" in err.problem


def test_results_nan_in_t(tmp_path, dataset, gt0):
    p = _write(tmp_path, HEAD, _row(gt0, t="1 nan 700"))
    err = _error(p, dataset)
    _assert_where(err, p, 2)
    assert err.problem.startswith("t contains NaN or infinity")


def test_results_inf_in_R_and_score(tmp_path, dataset, gt0):
    p = _write(tmp_path, HEAD, _row(gt0, R="inf 0 0 0 1 0 0 0 1"))
    err = _error(p, dataset)
    _assert_where(err, p, 2)
    assert err.problem.startswith("R contains NaN or infinity")
    p = _write(tmp_path, HEAD, _row(gt0, score="-inf"), name="b.csv")
    err = _error(p, dataset)
    _assert_where(err, p, 2)
    assert err.problem.startswith("score is not finite")


def test_results_non_orthonormal_R(tmp_path, dataset, gt0):
    # 2e-3 off (beyond the default 1e-3): rejected; accepted with a looser --ortho-tol.
    p = _write(tmp_path, HEAD, _row(gt0, R="1.002 0 0 0 1 0 0 0 1"))
    err = _error(p, dataset)
    _assert_where(err, p, 2)
    assert "R is not orthonormal" in err.problem and "> 0.001" in err.problem
    assert "--ortho-tol" in err.problem
    ests, rep = read_bop_results(p, dataset, ortho_tol=1e-2)
    assert rep.reorthonormalised == 1
    R = ests[0].R
    assert np.abs(R @ R.T - np.eye(3)).max() < 1e-9 and np.linalg.det(R) > 0


def test_results_reflected_R(tmp_path, dataset, gt0):
    p = _write(tmp_path, HEAD, _row(gt0, R="-1 0 0 0 1 0 0 0 1"))
    err = _error(p, dataset)
    _assert_where(err, p, 2)
    assert err.problem.startswith("R is a reflection (det = -1.000)")


def test_results_unknown_obj_id(tmp_path, dataset, gt0):
    p = _write(tmp_path, HEAD, _row(gt0), _row(gt0, obj=99))
    err = _error(p, dataset)
    _assert_where(err, p, 3)
    assert err.problem == "obj_id 99 is not an object of dataset ycbv"


def test_results_unknown_scene(tmp_path, dataset, gt0):
    p = _write(tmp_path, HEAD, _row(gt0, scene=7))
    err = _error(p, dataset)
    _assert_where(err, p, 2)
    assert err.problem == "scene 7 is not in dataset ycbv (split test)"


def test_results_unknown_image(tmp_path, dataset, gt0):
    p = _write(tmp_path, HEAD, _row(gt0, im=999))
    err = _error(p, dataset)
    _assert_where(err, p, 2)
    assert err.problem == "image 999 is not in scene 48 of dataset ycbv"


def test_results_empty_file(tmp_path, dataset):
    p = tmp_path / "empty.csv"
    p.write_bytes(b"")
    err = _error(p, dataset)
    _assert_where(err, p, None)
    assert err.problem.startswith("results file is empty")


def test_results_header_only(tmp_path, dataset):
    # A header alone is a valid file with no estimates (a method that found nothing).
    p = _write(tmp_path, HEAD)
    ests, rep = read_bop_results(p, dataset)
    assert ests == [] and rep.rows == 0 and rep.skipped == []


def test_results_wrong_header(tmp_path, dataset, gt0):
    p = _write(tmp_path, "scene,image,obj,score,R,t,time", _row(gt0))
    err = _error(p, dataset)
    _assert_where(err, p, 1)
    assert err.problem.startswith(f"header must be {HEAD}")


def test_results_binary_garbage(tmp_path, dataset):
    p = tmp_path / "garbage.csv"
    p.write_bytes(bytes(range(256)) * 8)
    err = _error(p, dataset)
    _assert_where(err, p, 1)
    assert err.problem.startswith("not a text (UTF-8) file")


def test_results_utf16(tmp_path, dataset, gt0):
    p = tmp_path / "utf16.csv"
    p.write_text(HEAD + "\n" + _row(gt0) + "\n", encoding="utf-16")
    err = _error(p, dataset)
    _assert_where(err, p, 1)
    assert err.problem.startswith("not a text (UTF-8) file")


def test_results_utf8_bom_is_accepted(tmp_path, dataset, gt0):
    p = tmp_path / "bom.csv"
    p.write_text(HEAD + "\n" + _row(gt0) + "\n", encoding="utf-8-sig")
    ests, _ = read_bop_results(p, dataset)
    assert len(ests) == 1 and ests[0].obj_id == gt0.obj_id


def test_results_bad_byte_names_its_line(tmp_path, dataset, gt0):
    p = tmp_path / "badbyte.csv"
    p.write_bytes(f"{HEAD}\n{_row(gt0)}\n".encode() + _row(gt0).encode() + b"\xff\n")
    err = _error(p, dataset)
    _assert_where(err, p, 3)


def test_results_extremely_long_line_in_body(tmp_path, dataset, gt0):
    # A 2 MB line (e.g. a file whose newlines were lost): an error naming the line, and a
    # message of bounded size (no 2 MB echo of the line).
    long_line = ",".join([_row(gt0)] * 15000)
    p = _write(tmp_path, HEAD, _row(gt0), long_line)
    err = _error(p, dataset)
    _assert_where(err, p, 3)
    assert "expected 7 comma-separated fields" in err.problem


def test_results_long_bad_field_message_is_bounded(tmp_path, dataset, gt0):
    p = _write(tmp_path, HEAD, _row(gt0, score="x" * 1_000_000))
    err = _error(p, dataset)
    _assert_where(err, p, 2)


def test_results_long_bad_header_message_is_bounded(tmp_path, dataset):
    p = _write(tmp_path, "x" * 1_000_000)
    err = _error(p, dataset)
    _assert_where(err, p, 1)


# The child samples its current RSS (/proc/self/statm) every 10 000 rows: ru_maxrss would
# not do, a child forked from pytest starts with the parent's peak.
_RSS_CHILD = textwrap.dedent("""
    import os, sys, time
    from grasp_eval_core.results import iter_bop_results
    page = os.sysconf("SC_PAGE_SIZE")
    def rss_mb():
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * page / 2**20
    path, keep = sys.argv[1], sys.argv[2] == "keep"
    it = iter_bop_results(path)
    kept = [next(it)]  # warm up: imports, numpy, the first row
    before = peak = rss_mb()
    t0 = time.perf_counter()
    n = 1
    for est in it:
        n += 1
        if keep:
            kept.append(est)
        if n % 10000 == 0:
            peak = max(peak, rss_mb())
    dt = time.perf_counter() - t0
    peak = max(peak, rss_mb())
    print(n, peak - before, dt)
""")


def _big_results(path: Path, gt, size_mb: float) -> int:
    """A results file of about ``size_mb`` MB of one valid row repeated; returns the rows."""
    row = (_row(gt) + "\n").encode()
    blocks = int(size_mb * 2**20) // (len(row) * 10000)
    with open(path, "wb") as f:
        f.write((HEAD + "\n").encode())
        chunk = row * 10000
        for _ in range(blocks):
            f.write(chunk)
    return blocks * 10000


def _stream(path: Path, keep: bool = False) -> tuple[int, float, float]:
    """(rows, peak RSS growth in MB, seconds) of iterating the file in a fresh process."""
    out = subprocess.run([sys.executable, "-c", _RSS_CHILD, str(path), "keep" if keep else "count"],
                         capture_output=True, text=True, timeout=60 + path.stat().st_size / 2**20,
                         check=True).stdout.split()
    return int(out[0]), float(out[1]), float(out[2])


def test_results_big_file_streams_with_bounded_memory(tmp_path, gt0):
    """A big file (SIZE_MB: 64 MB, about 295 000 rows; 1 GB with the variable set) streams
    through iter_bop_results in a fresh process with a peak RSS growth under 50 MB
    (measured: ~0 MB at 1 GB)."""
    p = tmp_path / "big.csv"
    expected = _big_results(p, gt0, SIZE_MB)
    size_mb = p.stat().st_size / 2**20
    try:
        n, growth_mb, seconds = _stream(p)
    finally:
        p.unlink()  # do not leave the big file in pytest's kept tmp dirs
    assert n == expected and size_mb > 0.9 * SIZE_MB
    assert growth_mb < 50, f"peak RSS grew by {growth_mb:.1f} MB streaming {size_mb:.0f} MB"
    print(f"streamed {size_mb:.0f} MB ({n} rows) in {seconds:.1f} s, RSS growth {growth_mb:.1f} MB")


def test_rss_measurement_sees_a_reader_that_keeps_rows(tmp_path, gt0):
    """Control for the test above: keeping the estimates of a 10 MB file (40 000 rows)
    does show up as RSS growth (~30 MB), so a reader that accumulated rows would fail it."""
    p = tmp_path / "small.csv"
    _big_results(p, gt0, 10)
    n, growth_mb, _ = _stream(p, keep=True)
    assert n == 40000
    assert growth_mb > 20, growth_mb


def test_results_skip_mode_counts_bad_rows(tmp_path, dataset, gt0):
    p = _write(tmp_path, HEAD, _row(gt0), _row(gt0, t="nan 0 0"), "1,2", _row(gt0, obj=99),
               _row(gt0))
    ests, rep = read_bop_results(p, dataset, on_bad_row="skip")
    assert len(ests) == 2 and rep.rows == 2
    assert [line for line, _ in rep.skipped] == [3, 4, 5]
    assert "3 bad rows skipped" in rep.summary()


@pytest.mark.parametrize("content", [b"", bytes(range(256)), b"scene,image\n"])
def test_results_skip_mode_still_stops_for_whole_file_problems(tmp_path, dataset, content):
    # Empty, not UTF-8, wrong header: nothing to skip row by row.
    p = tmp_path / "whole.csv"
    p.write_bytes(content)
    err = _error(p, dataset, on_bad_row="skip")
    assert err.source == str(p)
    assert err.problem.startswith(("results file is empty", "not a text (UTF-8) file",
                                   "header must be"))


# ---------------------------------------------------------------------------- dataset


def test_dataset_missing_models_info(broken):
    (broken / "models" / "models_info.json").unlink()
    with pytest.raises(InputError) as exc:
        BopDataset(broken)
    err = exc.value
    assert err.source == str(broken / "models" / "models_info.json")
    assert err.problem == "models_info.json not found"


def test_dataset_malformed_json_names_file_and_line(broken):
    p = broken / "models" / "models_info.json"
    lines = p.read_text().splitlines()
    lines[2] = lines[2].replace(":", "", 1)  # line 3: a key without its colon
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError) as exc:
        BopDataset(broken)
    err = exc.value
    assert err.source == str(p) and err.line == 3
    assert str(err).startswith(f"{p}:3: malformed JSON in models_info.json")
    assert "Expecting ':' delimiter (column" in err.problem


def test_dataset_models_info_without_diameter(broken):
    p = broken / "models" / "models_info.json"
    info = json.loads(p.read_text())
    del info["4"]["diameter"]
    p.write_text(json.dumps(info))
    with pytest.raises(InputError) as exc:
        BopDataset(broken)
    assert exc.value.source == str(p)
    assert exc.value.problem == "object 4: missing key 'diameter'"


def test_dataset_missing_scene_gt(broken):
    gt_path = broken / "test" / f"{SCENE:06d}" / "scene_gt.json"
    gt_path.unlink()
    ds = BopDataset(broken)  # scenes load lazily: the error comes on first use
    with pytest.raises(InputError) as exc:
        ds.gt(SCENE, IM)
    assert exc.value.source == str(gt_path) and exc.value.problem == "scene_gt.json not found"


def test_dataset_scene_gt_with_8_rotation_values(broken):
    gt_path = broken / "test" / f"{SCENE:06d}" / "scene_gt.json"
    gt = json.loads(gt_path.read_text())
    gt[str(IM)][1]["cam_R_m2c"] = gt[str(IM)][1]["cam_R_m2c"][:8]
    gt_path.write_text(json.dumps(gt))
    with pytest.raises(InputError) as exc:
        BopDataset(broken).gt(SCENE, IM)
    assert exc.value.source == str(gt_path)
    assert exc.value.problem == f"image {IM} instance 1 cam_R_m2c: expected 9 numbers, got 8"


def test_dataset_results_against_broken_gt_is_input_error(broken, gt0, tmp_path):
    # The results reader touches the scene (has_image): the GT problem surfaces as InputError.
    gt_path = broken / "test" / f"{SCENE:06d}" / "scene_gt.json"
    gt_path.write_text("{\"1\": [")
    p = _write(tmp_path, HEAD, _row(gt0))
    with pytest.raises(InputError) as exc:
        read_bop_results(p, BopDataset(broken))
    assert exc.value.source == str(gt_path) and exc.value.line == 1
    assert "malformed JSON in scene_gt.json" in exc.value.problem


def test_dataset_empty_ply(broken):
    ply = broken / "models" / "obj_000004.ply"
    ply.write_text("ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\n"
                   "property float z\nelement face 0\nproperty list uchar int vertex_indices\n"
                   "end_header\n")
    ds = BopDataset(broken)
    with pytest.raises(InputError) as exc:
        ds.model_mesh(4)
    assert exc.value.source == str(ply)
    assert exc.value.problem.startswith(("PLY model is empty", "cannot read PLY model"))


def test_dataset_truncated_ply(broken):
    ply = broken / "models" / "obj_000004.ply"
    ply.write_bytes(ply.read_bytes()[:300])
    with pytest.raises(InputError) as exc:
        BopDataset(broken).model_mesh(4)
    assert exc.value.source == str(ply)
    assert exc.value.problem.startswith(("PLY model is empty", "cannot read PLY model"))


def test_dataset_non_watertight_ply_warns(broken):
    import trimesh

    ply = broken / "models" / "obj_000004.ply"
    mesh = trimesh.load(str(ply), file_type="ply", force="mesh")
    open_mesh = trimesh.Trimesh(mesh.vertices, mesh.faces[2:], process=False)
    ply.write_bytes(open_mesh.export(file_type="ply"))
    ds = BopDataset(broken)
    with pytest.warns(ModelWarning, match=r"obj_000004\.ply: mesh is not watertight"):
        ds.model_mesh(4)


def test_dataset_ply_in_metres_warns(broken):
    import trimesh

    ply = broken / "models" / "obj_000004.ply"
    mesh = trimesh.load(str(ply), file_type="ply", force="mesh")
    mesh.apply_scale(0.001)
    ply.write_bytes(mesh.export(file_type="ply"))
    ds = BopDataset(broken)
    with pytest.warns(ModelWarning, match=r"obj_000004\.ply: largest extent is 0\.1\d* "
                      r"\(models_info says 102\.\d mm\); looks like metres"):
        ds.model_mesh(4)


def test_dataset_pristine_model_loads_without_warning(dataset):
    with warnings.catch_warnings():
        warnings.simplefilter("error", ModelWarning)
        load_model_mesh(dataset.model_path(4), dataset.models_info[4])


def test_dataset_deeply_nested_json(broken):
    gt_path = broken / "test" / f"{SCENE:06d}" / "scene_gt.json"
    gt_path.write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(InputError) as exc:
        BopDataset(broken).gt(SCENE, IM)
    assert exc.value.source == str(gt_path)


def test_dataset_symmetries_not_a_list(broken):
    p = broken / "models" / "models_info.json"
    info = json.loads(p.read_text())
    info["4"]["symmetries_discrete"] = 5
    p.write_text(json.dumps(info))
    with pytest.raises(InputError) as exc:
        BopDataset(broken)
    assert exc.value.source == str(p) and "symmetries_discrete" in exc.value.problem


def test_dataset_symmetry_with_15_values(broken):
    p = broken / "models" / "models_info.json"
    info = json.loads(p.read_text())
    info["4"]["symmetries_discrete"] = [[1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0]]
    p.write_text(json.dumps(info))
    with pytest.raises(InputError) as exc:
        BopDataset(broken)
    assert exc.value.problem == "object 4 symmetries_discrete[0]: expected 16 numbers, got 15"


def test_dataset_visib_fract_out_of_range(broken):
    info_path = broken / "test" / f"{SCENE:06d}" / "scene_gt_info.json"
    info = json.loads(info_path.read_text())
    info[str(IM)][0]["visib_fract"] = 1.5
    info_path.write_text(json.dumps(info))
    with pytest.raises(InputError) as exc:
        BopDataset(broken).gt(SCENE, IM)
    assert exc.value.source == str(info_path) and "visib_fract" in exc.value.problem


# ---------------------------------------------------------------------------- trials CSV


@pytest.fixture
def trials_csv(tmp_path: Path, gt0) -> Path:
    rows = [TrialRow(estimator="m", dataset="ycbv", scene_id=SCENE, im_id=IM, obj_id=gt0.obj_id,
                     gt_id=0, gripper=g, score=0.9, visib_fract=0.8, gt_R=gt0.R, gt_t=gt0.t_mm,
                     est_R=gt0.R, est_t=gt0.t_mm) for g in ("parallel", "underactuated")]
    p = tmp_path / "trials.csv"
    write_trials(p, rows)
    return p


def test_trials_missing_column(trials_csv):
    lines = trials_csv.read_text().splitlines()
    cols = lines[0].split(",")
    i = cols.index("te_mm")
    trials_csv.write_text("\n".join(",".join(c for j, c in enumerate(line.split(",")) if j != i)
                                    for line in lines) + "\n")
    with pytest.raises(InputError) as exc:
        read_trials(trials_csv)
    assert exc.value.source == str(trials_csv) and exc.value.line == 1
    assert exc.value.problem.startswith("trials table lacks column(s) te_mm")


def test_trials_bad_number_in_cell(trials_csv):
    lines = trials_csv.read_text().splitlines()
    cells = lines[2].split(",")
    cells[TRIAL_COLUMNS.index("score")] = "0.9x"
    lines[2] = ",".join(cells)
    trials_csv.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError) as exc:
        read_trials(trials_csv)
    assert exc.value.line == 3
    assert str(exc.value) == f"{trials_csv}:3: column score: expected a number or empty, got '0.9x'"


def test_trials_nan_in_pose(trials_csv):
    lines = trials_csv.read_text().splitlines()
    cells = lines[1].split(",")
    cells[TRIAL_COLUMNS.index("est_t")] = "1 nan 3"
    lines[1] = ",".join(cells)
    trials_csv.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError) as exc:
        read_trials(trials_csv)
    assert str(exc.value) == f"{trials_csv}:2: column est_t: contains NaN or infinity"


def test_trials_duplicate_key(trials_csv):
    lines = trials_csv.read_text().splitlines()
    trials_csv.write_text("\n".join(lines + [lines[1]]) + "\n")
    with pytest.raises(InputError) as exc:
        read_trials(trials_csv)
    assert exc.value.line == 4
    assert exc.value.problem == (f"duplicate trial m/ycbv/{SCENE}/{IM}/{lines[1].split(',')[4]}"
                                 "/0/parallel (first on line 2)")


@pytest.mark.parametrize("kind", ["utf-16", "binary"])
def test_trials_not_utf8(trials_csv, kind):
    text = trials_csv.read_text()
    trials_csv.write_bytes(text.encode("utf-16") if kind == "utf-16" else bytes(range(256)) * 4)
    with pytest.raises(InputError) as exc:
        read_trials(trials_csv)
    assert exc.value.source == str(trials_csv)


def test_trials_huge_cell(trials_csv):
    with open(trials_csv, "a") as f:
        f.write("x" * 200_000 + "\n")
    with pytest.raises(InputError) as exc:
        read_trials(trials_csv)
    assert exc.value.source == str(trials_csv) and exc.value.line == 4


# ---------------------------------------------------------------------------- live input


@pytest.fixture
def pairing(dataset: BopDataset) -> LivePairing:
    player = FramePlayer([(SCENE, IM)], fps=2.0)
    player.start(10 * 10**9)
    p = LivePairing(dataset, player, frame_id="camera")
    p.mark_published(0, 10 * 10**9)
    return p


def _live(gt, *, stamp: int = 10 * 10**9, frame_id: str = "camera", quat=None, pos=None,
          obj: int | None = None) -> LiveEstimate:
    from grasp_eval_core.se3 import make_T, pos_quat_xyzw

    p, q = pos_quat_xyzw(make_T(gt.R, gt.t_mm / 1000.0))
    return LiveEstimate(obj_id=gt.obj_id if obj is None else obj,
                        position_m=p if pos is None else pos,
                        quat_xyzw=q if quat is None else quat, stamp_ns=stamp,
                        estimator="live", frame_id=frame_id)


def test_live_valid_estimate_pairs(pairing, gt0):
    out = pairing.pair(_live(gt0), now_ns=10 * 10**9 + 1)
    assert out.paired and out.gt.gt_id == gt0.gt_id
    assert np.allclose(out.pose_pair.est_R, gt0.R, atol=1e-9)


def test_live_unknown_stamp(pairing, gt0):
    out = pairing.pair(_live(gt0, stamp=10 * 10**9 + 250_000_000), now_ns=11 * 10**9)
    assert out.reason == "unknown_stamp"
    assert "no published frame has stamp 10.250000000" in out.detail
    assert "nearest: frame 0, +0.250000 s" in out.detail


def test_live_wrong_frame_id(pairing, gt0):
    out = pairing.pair(_live(gt0, frame_id="base_link"), now_ns=10 * 10**9)
    assert out.reason == "malformed"
    assert out.detail == "frame_id 'base_link', expected 'camera'"


@pytest.mark.parametrize("quat,pos,detail", [
    ((0.0, 0.0, float("nan"), 1.0), None, "NaN or infinite value in the pose"),
    (None, (0.0, float("inf"), 1.0), "NaN or infinite value in the pose"),
    ((0.0, 0.0, 0.0, 2.0), None, "quaternion norm 2 is not 1"),
    ((0.0, 0.0, 0.0, 0.0), None, "quaternion norm 0 is not 1"),
])
def test_live_nan_or_non_unit_quaternion(pairing, gt0, quat, pos, detail):
    out = pairing.pair(_live(gt0, quat=quat, pos=pos), now_ns=10 * 10**9)
    assert not out.paired and out.reason == "malformed" and out.detail == detail


def test_live_unknown_object(pairing, gt0):
    out = pairing.pair(_live(gt0, obj=99), now_ns=10 * 10**9)
    assert out.reason == "unknown_object" and out.detail == "object 99 is not in the dataset"


def test_live_flood_of_duplicates(pairing, gt0):
    n = 10000
    outs = [pairing.pair(_live(gt0), now_ns=10 * 10**9 + 1) for _ in range(n)]
    assert outs[0].paired and not any(o.paired for o in outs[1:])
    stats = pairing.stats()
    assert stats["paired"] == 1 and stats["rejected"]["duplicate"] == n - 1
    assert stats["estimates_received"] == n
    assert len(pairing._paired) == 1  # the flood does not grow the pairing state
    # The log is rate-limited: one line for the flood, then one summary at the end.
    log = RejectionLog()  # the default interval, 5 s
    assert log.interval_s == 5.0
    lines = [log.note(o.reason, o.detail, now_s=100.0) for o in outs[1:]]
    assert sum(x is not None for x in lines) == 1
    assert log.flush() == [f"{n - 2} more estimates rejected (duplicate)"]


# ---------------------------------------------------------------------------- configuration


def test_config_unknown_gripper(dataset):
    from mujoco_grasp_sim.trial import TrialRunner

    with pytest.raises(InputError) as exc:
        TrialRunner(dataset, "nonsense")
    assert str(exc.value).startswith("unknown gripper 'nonsense'; known grippers: ")
    assert "parallel" in str(exc.value) and "underactuated" in str(exc.value)


def test_config_object_without_reference_grasp(dataset):
    from mujoco_grasp_sim.grasp_source import GraspSource, GraspSourceSettings
    from mujoco_grasp_sim.trial import TrialRunner

    runner = TrialRunner(dataset, "parallel")
    # planning missing grasps (the default): an object without a model is named as such
    with pytest.raises(InputError, match=r"^object 1 is not an object of dataset 'ycbv'"):
        GraspSource(runner).get(1)
    with pytest.raises(InputError) as exc:
        GraspSource(runner, GraspSourceSettings(plan_missing=False)).get(1)
    msg = str(exc.value)
    assert msg.startswith("object 1 has no reference grasp for the parallel gripper in dataset")
    assert "objects with one: 2, 3, 4, 5, 8, 9, 12" in msg


# Typed configuration (sim.yaml, gripper YAMLs; keys of object and grasp entries): every
# key required, no unknown key, errors naming the file (or the override) and the key.


def test_config_misspelt_sim_override_key(dataset):
    from mujoco_grasp_sim.trial import TrialRunner, TrialSettings

    with pytest.raises(InputError) as exc:
        TrialRunner(dataset, "parallel", TrialSettings(sim={"trial": {"hold_ss": 1.0}}))
    assert str(exc.value) == ("TrialSettings.sim (override of sim.yaml): "
                              "unknown key trial.hold_ss (did you mean hold_s?)")


def test_config_sim_override_with_wrong_type():
    from mujoco_grasp_sim import config

    with pytest.raises(InputError) as exc:
        config.sim_config({"physics": {"timestep": "fast"}})
    assert str(exc.value) == ("override (override of sim.yaml): physics.timestep: "
                              "expected float, got 'fast'")


def test_config_missing_key_in_sim_yaml(tmp_path, monkeypatch):
    from mujoco_grasp_sim import config

    text = (config.PACKAGE_DIR / "sim.yaml").read_text()
    assert "\n  hold_s: 15.0" in text
    (tmp_path / "sim.yaml").write_text(text.replace("\n  hold_s: 15.0", "\n"))
    monkeypatch.setattr(config, "PACKAGE_DIR", tmp_path)
    with pytest.raises(InputError) as exc:
        config.sim_config({"trial": {"hold_settled_window_s": 0.0}})
    assert str(exc.value) == f"{tmp_path / 'sim.yaml'}: trial.hold_s: missing"


def test_config_unknown_key_in_gripper_override(dataset):
    from mujoco_grasp_sim.trial import TrialRunner, TrialSettings

    with pytest.raises(InputError) as exc:
        TrialRunner(dataset, "parallel", TrialSettings(gripper={"actuator": {"force_limt_n": 25.0}}))
    assert str(exc.value) == ("TrialSettings.gripper (override of franka_hand.yaml): "
                              "unknown key actuator.force_limt_n (did you mean force_limit_n?)")
    # a key of the other gripper is unknown too
    with pytest.raises(InputError, match=r"override of underactuated_hand.yaml\): unknown key "
                                         r"actuator.force_limit_n"):
        TrialRunner(dataset, "underactuated",
                    TrialSettings(gripper={"actuator": {"force_limit_n": 25.0}}))


def test_config_gripper_override_that_is_valid_still_works():
    from mujoco_grasp_sim import config

    p = config.gripper_params("parallel", {"actuator": {"force_limit_n": 25.0}})
    assert p.actuator.force_limit_n == 25.0 and p.actuator.kp == 10000.0


def test_config_unknown_key_in_object_entry(tmp_path, monkeypatch):
    from mujoco_grasp_sim import config
    from mujoco_grasp_sim.objects import object_params

    path = tmp_path / "toy.yaml"
    monkeypatch.setattr(config, "dataset_file", lambda kind, dataset: path)
    path.write_text("defaults: {friction: [0.6, 0.005, 0.0001]}\n"
                    "objects:\n  5: {name: box, mass_kgg: 0.2}\n")
    with pytest.raises(InputError) as exc:
        object_params("toy", 5)
    assert str(exc.value) == f"{path}: object 5: unknown key mass_kgg (did you mean mass_kg?)"


def test_config_unknown_key_in_object_override(dataset):
    from mujoco_grasp_sim.trial import TrialRunner, TrialSettings

    runner = TrialRunner(dataset, "parallel", TrialSettings(objects={2: {"frction": [1, 0, 0]}}))
    with pytest.raises(InputError) as exc:
        runner.object_model(2)
    assert str(exc.value) == ("TrialSettings.objects: object 2: unknown key frction "
                              "(did you mean friction?)")


@pytest.mark.parametrize("entry, problem", [
    ("tcp_mm: [0, 0, 10], approach: [0, 0, -1], closing: [1, 0, 0], standoff_mm: 60, "
     "lift_mm: 100, lift_m: 0.1", "unknown key lift_m (did you mean lift_mm?)"),
    ("tcp_mm: [0, 0, 10], approach: [0, 0, -1], closing: [1, 0, 0], lift_mm: 100",
     "missing key standoff_mm"),
])
def test_config_unknown_or_missing_key_in_grasp_entry(tmp_path, monkeypatch, entry, problem):
    from mujoco_grasp_sim import config, plan

    path = tmp_path / "toy.yaml"
    monkeypatch.setattr(config, "dataset_file", lambda kind, dataset: path)
    path.write_text(f"grasps:\n  10:\n    parallel: {{{entry}}}\n")
    with pytest.raises(InputError) as exc:
        plan.load_reference_grasps("toy", {"parallel": 0.1})
    assert str(exc.value) == f"{path}: object 10, gripper parallel: {problem}"
