"""Optional: our simulator against the authors' published YCB-V grasp outcomes.

Needs ../shared/data/joyce2025 (skips otherwise). A small fixed-seed subsample keeps it to
about a minute; the full calibration is ``python -m mujoco_grasp_sim.calibration``.
"""
from __future__ import annotations

import numpy as np
import pytest

from mujoco_grasp_sim import calibration
from mujoco_grasp_sim.grasp_source import GraspSource
from mujoco_grasp_sim.trial import TrialRunner, TrialSettings
from grasp_eval_core.bop import BopDataset
from grasp_eval_core.demo_dataset import make_demo_dataset


@pytest.mark.shared_data
def test_agreement_with_published_outcomes(shared_data, tmp_path) -> None:
    trials = calibration.published_trials(shared_data / "joyce2025")
    assert len({(t.estimator, t.obj_id, t.gripper) for t in trials}) == 28
    sample = calibration.subsample(trials, per_cell=3, seed=1)
    dataset = BopDataset(make_demo_dataset(tmp_path / "demo", seed=0))
    grasps = {g: GraspSource(TrialRunner(dataset, g, TrialSettings(cache_dir=tmp_path / "cache")))
              for g in ("parallel", "underactuated")}
    ours = np.array([grasps[t.gripper].runner.run(grasps[t.gripper].get(t.obj_id), t.T_gt, t.T_est).success
                     for t in sample])
    theirs = np.array([bool(t.success) for t in sample])
    agreement = float(np.mean(ours == theirs))
    # measured on larger subsamples: ~0.85; a broken simulator sits near the base rate
    assert agreement >= 0.75, agreement
    # the underactuated hand tolerates error better, in their data and in ours
    under = np.array([t.gripper == "underactuated" for t in sample])
    assert ours[under].mean() > ours[~under].mean()
