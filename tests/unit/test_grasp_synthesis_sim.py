"""Synthesised reference grasps pick up free-form objects at zero error (simulated), and
plan-grasps / trial / simulate / validate-grasps use them.

The shapes (shapes.py: a non-convex blob, a thin plate, a mug with a handle, a long
cylinder) have no hand-made grasp and no physical parameters: they get object_defaults.yaml
and their most stable resting pose. To keep this to well under a minute per gripper, CoACD
runs with light settings and the planner simulates at most 4 candidates and probes only the
first success.
"""
from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

import numpy as np
import pytest

from grasp_eval_core.bop import BopDataset, ModelWarning
from grasp_eval_core.study import GRIPPERS
from mujoco_grasp_sim.commands import plan_grasps, simulate, trial, validate_grasps
from mujoco_grasp_sim.config import gripper_params
from grasp_eval_core.errors import notice
from mujoco_grasp_sim.grasp_source import GraspSource, GraspSourceSettings
from mujoco_grasp_sim.grasp_synthesis import PROBE, QUICK_SETTINGS
from mujoco_grasp_sim.plan import load_reference_grasps
from mujoco_grasp_sim.shapes import freeform_shapes, write_bop_models
from mujoco_grasp_sim.trial import TrialRunner, TrialSettings

# lighter than the defaults (resolution 1000, preprocess 40: ~60 s for the mug here). The
# shapes are watertight, so CoACD's remeshing is skipped; the mug's handle still comes out as
# parts of its own (6 s, against 36 s remeshed at 30 and threshold 0.05).
LIGHT_COACD = {"threshold": 0.08, "max_convex_hull": 12, "preprocess_mode": "off",
               "resolution": 500, "seed": 0, "decimate": True, "max_ch_vertex": 32}
SHAPES = freeform_shapes()


@pytest.fixture(scope="module")
def freeform(tmp_path_factory) -> Path:
    return write_bop_models(tmp_path_factory.mktemp("data") / "freeform",
                            {k: m for k, (_, m) in SHAPES.items()})


@pytest.fixture(scope="module")
def cache(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("cache")


def light(cache: Path) -> TrialSettings:
    return TrialSettings(objects={o: {"coacd": LIGHT_COACD} for o in SHAPES}, cache_dir=cache)


@pytest.mark.parametrize("gripper", GRIPPERS)
def test_synthesised_grasps_pick_up_free_form_shapes_at_zero_error(freeform, cache, gripper,
                                                                   tmp_path, capsys) -> None:
    dataset = BopDataset(freeform, models_only=True)
    runner = TrialRunner(dataset, gripper, light(cache))
    planner = GraspSource(runner, GraspSourceSettings(synthesis=QUICK_SETTINGS))
    results = []
    for obj, (name, _) in SHAPES.items():
        res = planner.synthesise(obj)
        assert res.entry is not None, f"{name} ({gripper}): {res.infeasible}; {res.simulated}"
        assert res.chosen["success"] and 0.0 <= res.chosen["robustness"] <= 1.0
        assert res.chosen["probe_trials"] == len(PROBE)  # the first success: probed in full
        assert res.plan_s > 0.0  # timed, but speed is the benchmark's (plan-grasps --bench)
        results.append((res, False))
    # written in the reference_grasps format and read back by the ordinary loader ...
    out = tmp_path / "planned.yaml"
    plan_grasps.write_grasps_yaml(out, dataset.name, results)
    refs = load_reference_grasps(dataset.name, {gripper: float(gripper_params(gripper).tcp_offset_m)}, out)
    assert set(refs) == {(o, gripper) for o in SHAPES}
    # ... each succeeds at zero error in a fresh runner, from a source that knows only that file
    fresh = TrialRunner(dataset, gripper, light(cache))
    written = GraspSource(fresh, GraspSourceSettings(given=refs, plan_missing=False))
    pose = np.eye(4)
    pose[:3, 3] = [0.05, -0.02, 0.7]
    for obj, (name, _) in SHAPES.items():
        outcome = fresh.run(written.get(obj), pose, pose)
        assert outcome.success, f"{name} ({gripper}): {outcome.fail_stage}"
    # the default path: no hand-made grasp, so the source takes the cached synthesised one
    # and says so once per object
    capsys.readouterr()
    auto = GraspSource(runner, GraspSourceSettings(synthesis=QUICK_SETTINGS), notify=notice)
    assert runner.run(auto.get(3), pose, pose).success and auto.kind(3) == "synthesised"
    runner.run(auto.get(3), pose, pose)
    assert list(auto.notices) == [3]
    err = capsys.readouterr().err.splitlines()
    assert err == [f"grasp-eval: object 3 (default) has no hand-made reference grasp for the "
                   f"{gripper} gripper: " + err[0].split(f"{gripper} gripper: ", 1)[1]]
    assert "using a synthesised one" in err[0] and "[from the cache]" in err[0]


def test_objects_without_a_canonical_pose_rest_in_their_most_stable_one(freeform, cache) -> None:
    runner = TrialRunner(BopDataset(freeform, models_only=True), "parallel", light(cache))
    heights = {name: runner.object_model(obj).rest_height for obj, (name, _) in SHAPES.items()}
    assert heights["plate"] == pytest.approx(0.007, abs=1e-4)  # flat
    assert heights["long_cylinder"] == pytest.approx(0.018, abs=1e-3)  # on its side


def parse(module, argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    module.add_arguments(p)
    return p.parse_args(argv)


def test_plan_grasps_command_writes_yaml_caches_and_the_other_commands_use_it(
        tmp_path, monkeypatch, capsys) -> None:
    """The plate alone (convex: no CoACD), default settings, through the commands."""
    from grasp_eval_core.trials import TrialRow, read_trials, write_trials

    monkeypatch.setenv("GRASP_EVAL_CACHE", str(tmp_path / "cache"))
    root = write_bop_models(tmp_path / "plates", {2: SHAPES[2][1]})
    out = tmp_path / "grasps.yaml"
    argv = ["--dataset", str(root), "--gripper", "parallel", "--out", str(out)]
    assert plan_grasps.run(parse(plan_grasps, argv)) == 0
    err = capsys.readouterr().err
    assert "plan-grasps: 1 (object, gripper) pairs of plates" in err
    assert "  object 2 parallel: candidate 1" in err and "1/1 grasps found" in err
    text = out.read_text()
    assert "dataset: plates\ngrasps:\n  2:\n    # " in text and "    parallel: {tcp_mm: [" in text
    assert plan_grasps.run(parse(plan_grasps, argv)) == 0  # again: from the cache
    assert "(cached;" in capsys.readouterr().err
    # validate-grasps checks the file's grasps, and its --probe measures what the comment says
    check = tmp_path / "check.json"
    assert validate_grasps.run(parse(validate_grasps, ["--dataset", str(root), "--gripper", "parallel",
                                                       "--no-margins", "--grasps", str(out), "--probe",
                                                       "--json", str(check)])) == 0
    [row] = json.loads(check.read_text())
    written = int(re.search(r"; probe (\d+)%", text).group(1))
    assert row["success"] and round(100 * row["probe"]) == written
    assert len(row["probe_fails"]) == round((1 - row["probe"]) * len(PROBE))
    capsys.readouterr()
    # trial says which kind of grasp it used
    pose = "1 0 0 0 1 0 0 0 1 0 0 700"
    assert trial.run(parse(trial, ["--dataset", str(root), "--obj-id", "2", "--gripper", "parallel",
                                   "--gt", pose, "--est", pose])) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["success"] is True and result["reference_grasp"] == "synthesised"
    # simulate: an object without a hand-made grasp is simulated, with a notice
    R = np.eye(3)
    rows = [TrialRow(estimator="e", dataset="plates", scene_id=1, im_id=1, obj_id=2, gt_id=0,
                     gripper="parallel", score=1.0, visib_fract=1.0, gt_R=R, gt_t=[0, 0, 700],
                     est_R=R, est_t=[0, 0, 700])]
    table = tmp_path / "t.csv"
    write_trials(table, rows)
    assert simulate.run(parse(simulate, [str(table), "--dataset", str(root), "--out",
                                         str(tmp_path / "o.csv"), "--gripper", "parallel"])) == 0
    assert "object 2 has no hand-made reference grasp for the parallel gripper" in capsys.readouterr().err
    assert [r.success for r in read_trials(tmp_path / "o.csv")] == [True]


def test_plan_grasps_names_each_bad_mesh_and_still_plans_the_others(tmp_path, monkeypatch, capsys) -> None:
    """An empty PLY, a flat mesh, a mesh far from its origin and a models_info entry without
    a PLY: one line each naming the object and its file; the box is planned and written;
    exit 2."""
    import trimesh

    monkeypatch.setenv("GRASP_EVAL_CACHE", str(tmp_path / "cache"))
    far = trimesh.creation.box([40, 40, 40])
    far.apply_translation([900.0, 0.0, 0.0])
    flat = trimesh.Trimesh([[0, 0, 0], [50, 0, 0], [0, 50, 0], [50, 50, 0]], [[0, 1, 2], [1, 3, 2]],
                           process=False)
    root = write_bop_models(tmp_path / "mixed", {1: trimesh.creation.box([40, 50, 60]), 2: far, 3: flat,
                                                 4: trimesh.creation.box([30, 30, 30])})
    models = root / "models"
    (models / "obj_000004.ply").unlink()  # listed in models_info, no file
    info = json.loads((models / "models_info.json").read_text())
    info["5"] = dict(info["1"])
    (models / "models_info.json").write_text(json.dumps(info))
    (models / "obj_000005.ply").write_text("ply\nformat ascii 1.0\nelement vertex 0\nelement face 0\n"
                                           "property list uchar int vertex_indices\nend_header\n")
    out = tmp_path / "grasps.yaml"
    argv = ["--dataset", str(root), "--gripper", "parallel", "--out", str(out), "--jobs", "1"]
    with pytest.warns(ModelWarning, match="obj_000003.ply: mesh is not watertight"):  # the flat one
        assert plan_grasps.run(parse(plan_grasps, argv)) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.startswith("plan-grasps: ")]
    named = {o: [line for line in err if f"object {o}:" in line] for o in (2, 3, 4, 5)}
    assert all(len(lines) == 1 for lines in named.values()), err
    assert "obj_000002.ply" in named[2][0] and "far from its origin" in named[2][0]
    assert "obj_000003.ply" in named[3][0] and "flat" in named[3][0]
    assert "obj_000004.ply" in named[4][0] and "not found" in named[4][0]
    assert "obj_000005.ply" in named[5][0] and "empty" in named[5][0]
    assert err[-1] == "plan-grasps: 4 object(s) not planned (bad mesh): 2, 3, 4, 5"
    text = out.read_text()
    assert "\n  1:\n" in text and "    parallel: {tcp_mm: [" in text
    assert all(f"# object {o} not planned: " in text for o in (2, 3, 4, 5))
