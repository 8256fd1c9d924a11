"""CLI subcommands of the simulator: trial (JSON out), simulate (resumable), validate-grasps."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

from mujoco_grasp_sim.commands import simulate, trial, validate_grasps
from grasp_eval_core.demo_dataset import make_demo_dataset
from grasp_eval_core.errors import InputError
from grasp_eval_core.trials import TrialRow, read_trials, write_trials


@pytest.fixture(scope="module")
def dataset_dir(tmp_path_factory) -> Path:
    return Path(make_demo_dataset(tmp_path_factory.mktemp("demo"), seed=0))


def parse(module, argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    module.add_arguments(p)
    return p.parse_args(argv)


def test_parse_pose_forms() -> None:
    a = trial.parse_pose(["1 0 0 0 1 0 0 0 1 10 20 800"], "gt")
    b = trial.parse_pose("1 0 0 0 1 0 0 0 1 10 20 800".split(), "gt")
    np.testing.assert_array_equal(a, b)
    np.testing.assert_allclose(a[:3, 3], [0.01, 0.02, 0.8])
    with pytest.raises(InputError, match="12 numbers"):
        trial.parse_pose(["1 0 0"], "gt")
    with pytest.raises(InputError, match="not a list of numbers"):
        trial.parse_pose(["1 0 x 0 1 0 0 0 1 10 20 800"], "est")


def test_trial_command_json(dataset_dir, capsys) -> None:
    pose = "1 0 0 0 1 0 0 0 1 10 20 800"
    args = parse(trial, ["--dataset", str(dataset_dir), "--obj-id", "3", "--gripper", "parallel",
                         "--gt", pose, "--est", pose])
    assert trial.run(args) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["success"] is True and result["fail_stage"] is None


def _row(im_id: int, gripper: str, dx_mm: float = 0.0) -> TrialRow:
    R = np.eye(3)
    return TrialRow(estimator="est", dataset="ycbv", scene_id=48, im_id=im_id, obj_id=8, gt_id=0,
                    gripper=gripper, score=1.0, visib_fract=1.0, gt_R=R, gt_t=[0, 0, 800],
                    est_R=R, est_t=[dx_mm, 0, 800])


def test_simulate_selects_grippers_and_resumes(dataset_dir, tmp_path) -> None:
    table = tmp_path / "in.csv"
    write_trials(table, [_row(1, "parallel"), _row(1, "underactuated"), _row(2, "any")])
    out = tmp_path / "out.csv"
    args = parse(simulate, [str(table), "--dataset", str(dataset_dir), "--out", str(out),
                            "--gripper", "parallel"])
    assert simulate.run(args) == 0
    rows = read_trials(out)
    assert sorted((r.im_id, r.gripper) for r in rows) == [(1, "parallel"), (2, "parallel")]
    assert all(r.success for r in rows)
    # resume: a second run with both grippers adds only the missing trials, no duplicates
    args = parse(simulate, [str(table), "--dataset", str(dataset_dir), "--out", str(out)])
    assert simulate.run(args) == 0
    rows = read_trials(out)
    assert sorted((r.im_id, r.gripper) for r in rows) == [
        (1, "parallel"), (1, "underactuated"), (2, "parallel"), (2, "underactuated")]
    with pytest.raises(InputError, match="unknown gripper"):
        simulate.parse_grippers("parallel,suction")


def test_validate_grasps_zero_error(dataset_dir, capsys) -> None:
    args = parse(validate_grasps, ["--dataset", str(dataset_dir), "--no-margins",
                                   "--gripper", "parallel"])
    assert validate_grasps.run(args) == 0
    captured = capsys.readouterr()
    assert captured.out.count(" ok ") == 7
    # Each line as it is done, with the count so far (a long run with margins shows progress).
    assert [line.split("(")[-1].split(",")[0] for line in captured.out.splitlines()] == \
        [f"{k}/7" for k in range(1, 8)]
    assert "validate-grasps: 7 reference grasps, 1 job(s)" in captured.err
