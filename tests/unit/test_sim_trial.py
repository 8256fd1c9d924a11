"""Grasp trials on the demo dataset's YCB-V proxies: reference grasps, errors, determinism."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mujoco_grasp_sim.grasp_source import GraspSource, GraspSourceSettings
from mujoco_grasp_sim.trial import GRIPPERS, TrialRunner, TrialSettings
from grasp_eval_core.bop import BopDataset
from grasp_eval_core.demo_dataset import make_demo_dataset
from grasp_eval_core.errors import InputError
from grasp_eval_core.se3 import make_T

STUDY = (2, 3, 4, 5, 8, 9, 12)
# A camera-from-object GT pose as a dataset would have it (metres).
T_GT = make_T(Rotation.from_euler("xyz", [-120, 10, 35], degrees=True).as_matrix(), [0.04, -0.03, 0.85])


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> BopDataset:
    root = make_demo_dataset(tmp_path_factory.mktemp("demo"), seed=0)
    return BopDataset(Path(root))


@pytest.fixture(scope="module")
def runners(dataset, tmp_path_factory) -> dict[str, GraspSource]:
    """Per gripper, the hand-made grasps and (``.runner``) the runner they run on."""
    cache = tmp_path_factory.mktemp("cache")
    return {g: GraspSource(TrialRunner(dataset, g, TrialSettings(cache_dir=cache))) for g in GRIPPERS}


def run(grasps: GraspSource, obj_id: int, T_gt: np.ndarray, T_est: np.ndarray, **kw):
    """One trial of the object's reference grasp."""
    return grasps.runner.run(grasps.get(obj_id), T_gt, T_est, **kw)


@pytest.mark.parametrize("gripper", GRIPPERS)
def test_zero_error_trials_succeed(runners, gripper) -> None:
    for obj_id in STUDY:
        out = run(runners[gripper], obj_id, T_GT, T_GT)
        assert out.success, (gripper, obj_id, out.fail_stage, out.final_dev_m)
        assert out.fail_stage is None
        assert out.final_dev_m <= 0.05
        assert out.object_height_m > 0.05
        assert out.finger_contact and not out.approach_collision
        # Every stage ran (4.8 s); the hold ended once the object rested in the hand.
        assert out.stage_times["stage3"] == pytest.approx(4.8, abs=0.05)
        assert 4.8 + 1.0 <= out.sim_time_s <= 19.8 + 0.05


def test_gross_sideways_error_grasps_nothing(runners) -> None:
    # 10 cm off along the soup can's y axis, perpendicular to the closing axis: the fingers
    # close beside the can.
    T_est = T_GT @ make_T(np.eye(3), [0.0, 0.10, 0.0])
    for gripper in GRIPPERS:
        out = run(runners[gripper], 4, T_GT, T_est)
        assert not out.success
        assert out.fail_stage == "nothing_grasped", (gripper, out.fail_stage)
        assert not out.finger_contact
        # the plan moved 10 cm sideways in the sim world
        ref = run(runners[gripper], 4, T_GT, T_GT)
        assert np.linalg.norm(out.T_plan[:3, 3] - ref.T_plan[:3, 3]) == pytest.approx(0.10)


def test_landing_on_top_is_an_approach_collision(runners) -> None:
    # 4 cm off along the closing axis: one Franka finger lands on the can's lid.
    T_est = T_GT @ make_T(np.eye(3), [0.04, 0.0, 0.0])
    out = run(runners["parallel"], 4, T_GT, T_est)
    assert not out.success
    assert out.fail_stage == "approach_collision"


def test_the_underactuated_hand_runs_on_through_an_approach_collision(runners, dataset, tmp_path) -> None:
    # 4 cm off along the can's x axis: a sprung-open finger of the tendon hand lands on the
    # can. Its rule is a label only (grippers/underactuated_hand.yaml): the trial runs on
    # and the closure decides. With the Franka Hand's rule (is_failure) it stops at Stage I.
    T_est = T_GT @ make_T(np.eye(3), [0.04, 0.0, 0.0])
    out = run(runners["underactuated"], 4, T_GT, T_est)
    assert out.approach_collision
    assert out.success and out.fail_stage is None and "stage3" in out.stage_times
    strict = GraspSource(TrialRunner(dataset, "underactuated", TrialSettings(
        cache_dir=tmp_path, gripper={"approach_collision": {"is_failure": True}})))
    out = run(strict, 4, T_GT, T_est)
    assert out.approach_collision and not out.success
    assert out.fail_stage == "approach_collision" and "stage2" not in out.stage_times


def test_same_input_same_outcome(runners) -> None:
    T_est = T_GT @ make_T(Rotation.from_euler("xyz", [4, -3, 6], degrees=True).as_matrix(),
                          [0.006, -0.004, 0.008])
    a = run(runners["underactuated"], 5, T_GT, T_est)
    b = run(runners["underactuated"], 5, T_GT, T_est)
    old = runners["underactuated"].runner
    fresh = TrialRunner(old.dataset, "underactuated", old.settings).run(
        runners["underactuated"].get(5), T_GT, T_est)
    for other in (b, fresh):
        assert other.success == a.success and other.fail_stage == a.fail_stage
        assert other.final_dev_m == a.final_dev_m
        np.testing.assert_array_equal(other.final_object_pose, a.final_object_pose)


def test_outcome_json_and_motion(runners) -> None:
    out = run(runners["parallel"], 8, T_GT, T_GT, record_motion_hz=10.0)
    d = json.loads(json.dumps(out.to_dict()))
    assert d["success"] is True and len(d["T_plan"]) == 4
    assert len(out.motion) >= int(out.sim_time_s * 10) - 1 >= 50  # every 0.1 s of the trial
    names = set(out.motion[0][1])
    assert {"object", "hand", "finger_left", "finger_right"} <= names
    # the hand really lifted the object: last recorded object pose ~10 cm above the first
    z0 = out.motion[0][1]["object"][2, 3]
    assert out.motion[-1][1]["object"][2, 3] - z0 == pytest.approx(0.10, abs=0.02)


def test_bad_input_raises_input_error(dataset, runners) -> None:
    with pytest.raises(InputError, match="unknown gripper 'suction'"):
        TrialRunner(dataset, "suction")
    with pytest.raises(InputError, match="object 1 is not an object of dataset"):
        run(runners["parallel"], 1, T_GT, T_GT)
    with pytest.raises(InputError, match="T_est"):
        run(runners["parallel"], 2, T_GT, np.ones((4, 4)))
    with pytest.raises(InputError, match="object 2: a reference grasp for the underactuated "
                                         "gripper given to the parallel gripper's runner"):
        runners["parallel"].runner.run(runners["underactuated"].get(2), T_GT, T_GT)


@pytest.mark.parametrize("gripper", GRIPPERS)
def test_settled_hold_stop_keeps_the_outcome_of_the_full_hold(dataset, runners, gripper, tmp_path) -> None:
    """The early end of the hold (object at rest in the still hand) against the full 15 s:
    the same outcome and final deviation within 0.5 mm, on a held and on a perturbed trial."""
    full = TrialRunner(dataset, gripper, TrialSettings(
        cache_dir=tmp_path, sim={"trial": {"hold_settled_window_s": 0.0}}))
    err = make_T(Rotation.from_rotvec([0.0, 0.08, 0.03]).as_matrix(), [0.006, -0.004, 0.008])
    for obj_id, T_est in ((5, T_GT), (3, T_GT @ err)):
        grasp = runners[gripper].get(obj_id)
        a, b = runners[gripper].runner.run(grasp, T_GT, T_est), full.run(grasp, T_GT, T_est)
        assert b.sim_time_s == pytest.approx(19.8, abs=0.05) or b.fail_stage is not None
        assert (a.success, a.fail_stage) == (b.success, b.fail_stage), (obj_id, a, b)
        assert abs(a.final_dev_m - b.final_dev_m) < 5e-4, (obj_id, a.final_dev_m, b.final_dev_m)
        assert a.sim_time_s <= b.sim_time_s


def test_an_infeasible_grasp_fails_without_simulating(dataset, tmp_path) -> None:
    from dataclasses import replace

    runner = TrialRunner(dataset, "parallel", TrialSettings(cache_dir=tmp_path))
    ref = replace(GraspSource(runner).get(3), infeasible="wider than the stroke")
    grasps = GraspSource(runner, GraspSourceSettings(given={(3, "parallel"): ref}))
    assert grasps.get(3) is ref
    out = runner.run(grasps.get(3), T_GT, T_GT)
    assert (out.success, out.fail_stage, out.sim_time_s) == (False, "infeasible_grasp", 0.0)
    assert not runner._scenes, "no model is built for an infeasible cell"
    from grasp_eval_core.trials import final_dev_mm_from_m
    assert final_dev_mm_from_m(out.final_dev_m) is None


def test_a_models_only_folder_is_enough_to_simulate(dataset, tmp_path) -> None:
    import shutil

    root = tmp_path / "ycbv"
    shutil.copytree(Path(dataset.root) / "models", root / "models")
    with pytest.raises(InputError, match="no split directory"):
        BopDataset(root)
    models = BopDataset(root, models_only=True)
    assert models.name == "ycbv" and models.split is None and models.scene_ids() == []
    with pytest.raises(InputError, match="scene 48: this folder has models only"):
        models.gt(48, 1)
    grasps = GraspSource(TrialRunner(models, "parallel", TrialSettings(cache_dir=tmp_path / "cache")))
    assert run(grasps, 3, T_GT, T_GT).success


def test_hand_made_grasps_can_be_left_out_so_every_grasp_is_synthesised() -> None:
    runner = TrialRunner(None, "parallel", TrialSettings(param_set="ycbv"))
    with_them = GraspSource(runner)
    without = GraspSource(runner, GraspSourceSettings(hand_made=False))
    assert with_them.kind(2) == "hand-made" and (2, "parallel") in with_them.reference_grasps
    assert without.kind(2) == "synthesised" and without.reference_grasps == {}

