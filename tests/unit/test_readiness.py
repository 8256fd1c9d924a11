"""The up-front check of a run: can the simulator run these objects of this dataset?"""
from __future__ import annotations

from pathlib import Path

import pytest

from mujoco_grasp_sim.readiness import check_can_simulate
from grasp_eval_core.errors import InputError
from grasp_eval_core.results import results_obj_ids


def test_the_study_objects_of_ycbv_can_be_simulated_with_both_grippers() -> None:
    assert check_can_simulate("ycbv", [2, 3, 4, 5, 8, 9, 12], ["parallel", "underactuated"]) == "ycbv"
    assert check_can_simulate("ycbv_demo", [2], ["parallel"]) == "ycbv"  # a copy's name


def test_the_study_objects_of_lmo_can_be_simulated_and_the_egg_box_parallel_cell_says_why_not() -> None:
    from mujoco_grasp_sim.config import gripper_params
    from mujoco_grasp_sim.objects import object_params
    from mujoco_grasp_sim.plan import load_reference_grasps

    lmo = [1, 5, 6, 8, 9, 10, 11, 12]
    assert check_can_simulate("lmo", lmo, ["parallel", "underactuated"]) == "lmo"
    assert all(object_params("lmo", o).mass_kg > 0 for o in lmo)
    refs = load_reference_grasps("lmo", {g: float(gripper_params(g).tcp_offset_m)
                                         for g in ("parallel", "underactuated")})
    infeasible = {k for k, r in refs.items() if r.infeasible}
    assert infeasible == {(10, "parallel")} and "stroke" in refs[(10, "parallel")].infeasible
    assert {k for k in refs} == {(o, g) for o in lmo for g in ("parallel", "underactuated")}


def test_a_dataset_without_parameter_files_uses_defaults_and_synthesised_grasps() -> None:
    notices: list[str] = []
    assert check_can_simulate("tless", [1, 3], ["parallel"], notice=notices.append) == "default"
    assert notices[0].startswith("objects 1, 3 have no physical parameters in objects/ (no file "
                                 "for dataset 'tless'): using object_defaults.yaml (density 400.0")
    assert notices[1] == ("objects 1, 3 have no hand-made reference grasp for the parallel "
                          "gripper in reference_grasps/ (no file for dataset 'tless'): using "
                          "grasps synthesised from the mesh")


def test_objects_without_parameters_or_grasps_get_one_notice_each_kind() -> None:
    from mujoco_grasp_sim.readiness import grasp_kinds

    notices: list[str] = []
    assert check_can_simulate("ycbv", [1, 2, 21], ["underactuated"], notice=notices.append) == "ycbv"
    assert notices == [
        "objects 1, 21 have no physical parameters in objects/ycbv.yaml: using "
        "object_defaults.yaml (density 400.0 kg/m^3, friction 0.6, the mesh's most stable "
        "resting pose)",
        "objects 1, 21 have no hand-made reference grasp for the underactuated gripper in "
        "reference_grasps/ycbv.yaml: using grasps synthesised from the mesh"]
    assert grasp_kinds("ycbv", [1, 2], ["parallel"]) == {(1, "parallel"): "synthesised",
                                                         (2, "parallel"): "hand-made"}


def test_an_object_the_dataset_has_no_model_of_is_refused(tmp_path: Path) -> None:
    from mujoco_grasp_sim.shapes import plate, write_bop_models

    root = write_bop_models(tmp_path / "toys", {2: plate()})
    with pytest.raises(InputError, match=r"cannot simulate dataset 'toys': object 7 has no model "
                                         r"in its models/ \(models_info.json\)"):
        check_can_simulate("toys", [2, 7], ["parallel"], dataset_dir=root, notice=lambda m: None)


def test_an_unknown_gripper_is_refused_first() -> None:
    with pytest.raises(InputError, match="gripper"):
        check_can_simulate("ycbv", [2], ["suction"])


def test_results_obj_ids_reads_the_third_column(tmp_path: Path) -> None:
    p = tmp_path / "r.csv"
    p.write_text("scene_id,im_id,obj_id,score,R,t,time\n48,1,5,0.9,x,y,1\n48,2,12,0.1,x,y,1\n"
                 "garbage\n48,3,5,0.2,x,y,1\n")
    assert results_obj_ids(p) == {5, 12}
    with pytest.raises(InputError, match="cannot open results file"):
        results_obj_ids(tmp_path / "missing.csv")


def test_uncached_collision_parts_are_computed_once_up_front(tmp_path: Path) -> None:
    """An L-shaped prism needs CoACD, a box does not: only the prism is decomposed, in a
    pool process, and a second check finds it cached and says nothing."""
    import trimesh

    from grasp_eval_core.bop import BopDataset
    from mujoco_grasp_sim.readiness import prepare_collision_parts
    from mujoco_grasp_sim.shapes import write_bop_models
    from test_sim_objects import l_shape_mm

    root = write_bop_models(tmp_path / "toys", {1: l_shape_mm(), 2: trimesh.creation.box([50, 80, 120])})
    cache, notices = tmp_path / "cache", []
    assert prepare_collision_parts(BopDataset(root, models_only=True), "default", [1, 2], jobs=2,
                                   notice=notices.append, cache=cache) == [1]
    assert len(list((cache / "coacd").glob("*.npz"))) == 1
    assert notices[0].startswith("object 1 has no cached collision model: decomposing them into "
                                 "convex parts with CoACD, once (1 process; cached in ")
    assert notices[1].startswith("object 1: ") and "convex parts in" in notices[1]
    notices.clear()
    assert prepare_collision_parts(BopDataset(root, models_only=True), "default", [1, 2], jobs=2,
                                   notice=notices.append, cache=cache) == []
    assert notices == []


def test_a_flat_model_is_named_with_its_file_before_anything_runs(tmp_path: Path) -> None:
    import numpy as np
    import trimesh

    from grasp_eval_core.bop import BopDataset
    from mujoco_grasp_sim.readiness import prepare_collision_parts
    from mujoco_grasp_sim.shapes import write_bop_models

    sheet = trimesh.Trimesh(np.array([[0, 0, 0], [60, 0, 0], [60, 60, 0], [0, 60, 0.0]]),
                            np.array([[0, 1, 2], [0, 2, 3]]), process=False)
    root = write_bop_models(tmp_path / "toys", {4: sheet})
    with pytest.warns(Warning), pytest.raises(InputError) as err:  # the loader's: not watertight
        prepare_collision_parts(BopDataset(root, models_only=True), "default", [4],
                                notice=lambda m: None, cache=tmp_path / "cache")
    assert str(err.value) == (f"{root / 'models' / 'obj_000004.ply'}: object 4: the mesh is flat "
                              "(its vertices lie in one plane or line): no solid to simulate")
