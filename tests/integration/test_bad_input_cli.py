"""Bad input through the real command line: one clear line, exit 2, never a traceback.

``metrics`` and ``trial`` run as plain processes; ``run`` starts the real node graph (ROS 2
processes, ~30-60 s), whose bridge must stop at the bad row with its one-line error.
"""
from __future__ import annotations

import subprocess

import pytest

from conftest import REPO_ROOT
from grasp_eval_core.bop import BopDataset
from grasp_eval_core.demo_dataset import make_demo_dataset
from grasp_eval_core.results import HEADER

pytestmark = pytest.mark.ros
GRASP_EVAL = str(REPO_ROOT / "grasp-eval")
HEAD = ",".join(HEADER)


def _ge(*args: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([GRASP_EVAL, *args], capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def case(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """Demo dataset, a results file whose line 3 has a NaN in t, and the GT pose as text."""
    root = tmp_path_factory.mktemp("badcli")
    ds_dir = make_demo_dataset(root / "data", seed=0, n_scenes=1, images_per_scene=1)
    gt = BopDataset(ds_dir).gt(48, 1)[0]
    R = " ".join(repr(float(v)) for v in gt.R.ravel())
    t = " ".join(repr(float(v)) for v in gt.t_mm)
    good = f"48,1,{gt.obj_id},0.9,{R},{t},0.1"
    bad = root / "bad_ycbv-test.csv"
    bad.write_text(f"{HEAD}\n{good}\n48,1,{gt.obj_id},0.8,{R},1 nan 3,0.1\n")
    return {"root": root, "dataset": ds_dir, "bad": bad, "obj": gt.obj_id,
            "pose": f"{R} {t}"}


def _one_error_line(stderr: str) -> str:
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    assert "Traceback" not in stderr, stderr
    assert len(lines) == 1, stderr
    return lines[0]


def test_metrics_bad_row_exits_2_with_file_and_line(case):
    out = case["root"] / "m.csv"
    p = _ge("metrics", "--dataset", str(case["dataset"]), "--results", str(case["bad"]),
            "--out", str(out))
    assert p.returncode == 2, p.stderr
    line = _one_error_line(p.stderr)
    assert line == f"grasp-eval metrics: error: {case['bad']}:3: t contains NaN or infinity (nan)"
    assert not out.exists()  # no half-written output


def test_metrics_skip_reports_the_skipped_row(case):
    out = case["root"] / "m_skip.csv"
    p = _ge("metrics", "--dataset", str(case["dataset"]), "--results", str(case["bad"]),
            "--out", str(out), "--on-bad-row", "skip")
    assert p.returncode == 0, p.stderr
    assert "Traceback" not in p.stderr
    assert "metrics: 1 rows read, 1 skipped" in p.stderr
    assert f"skipped {case['bad']}:3: t contains NaN or infinity" in p.stderr
    assert len(out.read_text().splitlines()) == 2  # header + the one good match


def test_metrics_missing_dataset_file(case, tmp_path):
    p = _ge("metrics", "--dataset", str(tmp_path / "nope"), "--results", str(case["bad"]),
            "--out", str(tmp_path / "x.csv"))
    assert p.returncode == 2
    line = _one_error_line(p.stderr)
    assert line == f"grasp-eval metrics: error: {tmp_path / 'nope'}: BOP dataset directory not found"


def test_trial_unknown_gripper(case):
    p = _ge("trial", "--dataset", str(case["dataset"]), "--obj-id", str(case["obj"]),
            "--gripper", "nonsense", "--gt", case["pose"], "--est", case["pose"])
    assert p.returncode == 2
    assert "Traceback" not in p.stderr
    assert "--gripper: invalid choice: 'nonsense'" in p.stderr
    assert "parallel" in p.stderr and "underactuated" in p.stderr


def test_trial_unknown_obj_id(case):
    p = _ge("trial", "--dataset", str(case["dataset"]), "--obj-id", "99",
            "--gripper", "parallel", "--gt", case["pose"], "--est", case["pose"])
    assert p.returncode == 2, p.stderr
    line = _one_error_line(p.stderr)
    assert line == ("grasp-eval trial: error: object 99 is not an object of dataset 'ycbv' "
                    "(no model in models_info.json)")
    assert p.stdout == ""


def test_trial_bad_pose(case):
    p = _ge("trial", "--dataset", str(case["dataset"]), "--obj-id", str(case["obj"]),
            "--gripper", "parallel", "--gt", case["pose"], "--est", "1 0 0 0 1 0 0 0 1 0 0")
    assert p.returncode == 2
    line = _one_error_line(p.stderr)
    assert line == ("grasp-eval trial: error: --est: expected 12 numbers (9 rotation, "
                    "3 translation in mm), got 11")


def test_run_bad_results_stops_with_the_bridge_error(case, tmp_path):
    p = _ge("run", "--dataset", str(case["dataset"]), "--results", str(case["bad"]),
            "--bag", "b", "--bags-dir", str(tmp_path), "--quiet", "--workers", "1",
            "--gripper", "parallel", "--no-margins", "--no-plots", timeout=120)
    assert p.returncode == 1, p.stderr
    assert "Traceback" not in p.stderr, p.stderr
    lines = p.stderr.splitlines()
    i = lines.index("grasp-eval: the bridge failed (exit 2):")
    assert lines[i + 1] == (f"grasp_eval_bridge: error: {case['bad']}:3: "
                            "t contains NaN or infinity (nan)")
    assert f"run directory: {tmp_path / 'b'}" in p.stderr


def test_run_that_cannot_simulate_says_so_before_starting(case, tmp_path):
    # Object 1 of YCB-V (master chef can) is not in the demo dataset: no model to simulate.
    # (Objects with a model but without parameters or a hand-made grasp are simulated with
    # defaults and a synthesised grasp: tests/unit/test_readiness.py.)
    R = " ".join(["1", "0", "0", "0", "1", "0", "0", "0", "1"])
    results = tmp_path / "can_ycbv-test.csv"
    results.write_text(f"{HEAD}\n48,1,{case['obj']},0.9,{R},0 0 800,0.1\n48,1,1,0.9,{R},0 0 800,0.1\n")
    p = _ge("run", "--dataset", str(case["dataset"]), "--results", str(results),
            "--bag", "nosim", "--bags-dir", str(tmp_path), "--quiet", "--gripper", "parallel")
    assert p.returncode == 2, p.stderr
    line = _one_error_line(p.stderr)
    assert line == (f"grasp-eval run: error: {case['dataset']}: cannot simulate dataset 'ycbv': "
                    "object 1 has no model in its models/ (models_info.json); leave those "
                    "objects out of the inputs")
    assert not (tmp_path / "nosim").exists()  # nothing was started


def test_leaderboard_build_bad_arguments_one_line_each(case):
    p = _ge("leaderboard", "--build")
    assert p.returncode == 2
    assert _one_error_line(p.stderr) == ("grasp-eval leaderboard: error: --build needs "
                                         "--published DIR and/or --results NAME=FILE")
    p = _ge("leaderboard", "--build", "--results", str(case["bad"]), "--dataset",
            str(case["dataset"]), "--work", str(case["root"] / "lbwork"))
    assert p.returncode == 2
    assert _one_error_line(p.stderr).endswith(f"--results {str(case['bad'])!r}: expected NAME=FILE")
    other = case["root"] / "mine_lmo-test.csv"
    other.write_text(HEAD + "\n")
    p = _ge("leaderboard", "--build", "--results", f"mine={other}", "--dataset",
            str(case["dataset"]), "--work", str(case["root"] / "lbwork"))
    assert p.returncode == 2
    assert _one_error_line(p.stderr) == (f"grasp-eval leaderboard: error: {other}: names none of "
                                         "the datasets given (ycbv) as METHOD_DATASET-SPLIT.csv")
    broken = case["root"] / "reference.json"
    broken.write_text("{}")
    p = _ge("leaderboard", "--out", str(broken))
    assert p.returncode == 2
    assert _one_error_line(p.stderr).startswith(
        f"grasp-eval leaderboard: error: {broken}: not a leaderboard reference file (KeyError")


def test_report_with_a_bad_margins_file_names_it(case, tmp_path):
    from grasp_eval_core.trials import TrialsWriter, TrialRow
    import numpy as np

    trials = tmp_path / "trials.csv"
    with TrialsWriter(trials) as w:
        w.write(TrialRow(estimator="e", dataset="ycbv", scene_id=48, im_id=1, obj_id=case["obj"],
                         gt_id=0, gripper="parallel", score=1.0, visib_fract=1.0, gt_R=np.eye(3),
                         gt_t=np.array([0, 0, 700.0]), est_R=np.eye(3),
                         est_t=np.array([0, 0, 700.0]), success=True))
    margins = tmp_path / "margins.json"
    margins.write_text('{"ycbv 5": {}}')
    p = _ge("report", str(trials), "--out", str(tmp_path / "rep"), "--margins", str(margins))
    assert p.returncode == 2
    assert _one_error_line(p.stderr) == (f"grasp-eval report: error: {margins}: not a margins file: "
                                         "key 'ycbv 5' is not 'DATASET OBJ_ID GRIPPER'")


@pytest.mark.parametrize("name", ["lab,v2_ycbv-test.csv", 'say"hi"_ycbv-test.csv'])
def test_run_refuses_an_estimator_name_the_table_cannot_hold_before_any_node(case, name):
    """One rule for names: a results file whose estimator name (from its file name) has a
    ',' or a quote is refused up front, exit 2 and one line; no graph is started."""
    results = case["root"] / name
    results.write_text(HEAD + "\n")
    bags = case["root"] / "bags_names"
    p = _ge("run", "--dataset", str(case["dataset"]), "--results", str(results),
            "--bags-dir", str(bags), "--quiet")
    assert p.returncode == 2, p.stderr
    line = _one_error_line(p.stderr)
    assert line.startswith(f"grasp-eval run: error: {results}: estimator ")
    assert "must not contain" in line and "rename the file" in line
    assert not bags.exists()  # nothing started, nothing written


def test_run_refuses_a_bad_estimator_or_dataset_name_up_front(case):
    p = _ge("run", "--dataset", str(case["dataset"]), "--live", "--estimator", "a/b")
    assert p.returncode == 2
    assert _one_error_line(p.stderr) == ("grasp-eval run: error: --estimator: estimator 'a/b' "
                                         "must not contain '/'")
    import shutil

    folder = case["root"] / "my,data"  # the dataset's name is its folder's
    if not folder.exists():
        shutil.copytree(case["dataset"], folder)
    p = _ge("run", "--dataset", str(folder), "--live", "--estimate-topic", "/x=1")
    assert p.returncode == 2
    assert _one_error_line(p.stderr) == (f"grasp-eval run: error: {folder}: dataset 'my,data' "
                                         "must not contain ',' (the name is the folder's)")
