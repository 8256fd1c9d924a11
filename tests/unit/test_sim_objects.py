"""Object models: convex decomposition cache, convex shortcut, mass properties, resting pose."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import trimesh

from mujoco_grasp_sim import objects
from mujoco_grasp_sim.objects import build_object_model, object_params
from grasp_eval_core.errors import InputError


def l_shape_mm() -> trimesh.Trimesh:
    """A non-convex solid: an L-shaped prism (100 x 60 mm outline, 40 mm thick)."""
    outline = np.array([[0, 0], [100, 0], [100, 20], [20, 20], [20, 60], [0, 60]], float)
    n = len(outline)
    verts = np.vstack([np.column_stack([outline, np.zeros(n)]),
                       np.column_stack([outline, np.full(n, 40.0)])])
    faces = [[0, k + 1, k] for k in range(1, n - 1)]  # bottom fan (vertex 0 sees all)
    faces += [[n, n + k, n + k + 1] for k in range(1, n - 1)]  # top fan
    for k in range(n):  # side quads
        j = (k + 1) % n
        faces += [[k, j, n + j], [k, n + j, n + k]]
    mesh = trimesh.Trimesh(verts, np.array(faces), process=True)
    mesh.fix_normals()
    assert mesh.is_watertight and mesh.volume > 0
    return mesh


def test_decomposition_is_cached_and_not_recomputed(tmp_path, monkeypatch) -> None:
    calls = []
    real = objects.run_coacd

    def counting(mesh, params):
        calls.append(1)
        return real(mesh, params)

    monkeypatch.setattr(objects, "run_coacd", counting)
    params = {"mass_kg": 0.2, "coacd": {"threshold": 0.1, "max_convex_hull": 4,
                                         "preprocess_resolution": 20, "resolution": 500, "seed": 0}}
    first = build_object_model(l_shape_mm(), 1, params, cache=tmp_path)
    assert calls == [1]
    assert len(first.hulls) >= 2
    assert list((tmp_path / "coacd").glob("*.npz"))
    second = build_object_model(l_shape_mm(), 1, params, cache=tmp_path)
    assert calls == [1], "second build must use the cache"
    for (v1, f1), (v2, f2) in zip(first.hulls, second.hulls):
        np.testing.assert_array_equal(v1, v2)
        np.testing.assert_array_equal(f1, f2)
    # other settings: another key, a new decomposition
    params["coacd"]["threshold"] = 0.2
    build_object_model(l_shape_mm(), 1, params, cache=tmp_path)
    assert calls == [1, 1]


def test_convex_mesh_skips_decomposition(tmp_path, monkeypatch) -> None:
    monkeypatch.setattr(objects, "run_coacd", lambda *a: pytest.fail("coacd called for a box"))
    model = build_object_model(trimesh.creation.box([50, 80, 120]), 3, {"mass_kg": 0.5}, cache=tmp_path)
    assert len(model.hulls) == 1
    assert not list(tmp_path.rglob("*.npz"))


def test_mass_properties_of_a_box() -> None:
    model = build_object_model(trimesh.creation.box([100, 60, 200]), 3, {"mass_kg": 0.6})
    assert model.mass == pytest.approx(0.6)
    a, b, c = 0.1, 0.06, 0.2  # metres
    expected = 0.6 / 12 * np.array([b * b + c * c, a * a + c * c, a * a + b * b])
    np.testing.assert_allclose(np.diag(model.inertia), expected, rtol=1e-6)
    # density path: 500 kg/m^3 * 1.2e-3 m^3
    dense = build_object_model(trimesh.creation.box([100, 60, 200]), 3, {"density_kg_m3": 500.0})
    assert dense.mass == pytest.approx(0.6)


def test_canonical_pose_rests_on_table() -> None:
    box = trimesh.creation.box([89, 101, 30])
    model = build_object_model(box, 8, {"mass_kg": 0.1, "canonical_rpy_deg": [90, 0, 0]})
    C = model.canonical_pose
    verts = model.visual_vertices @ C[:3, :3].T + C[:3, 3]
    assert verts[:, 2].min() == pytest.approx(0.0, abs=1e-9)
    assert model.rest_height == pytest.approx(0.101 / 2)
    np.testing.assert_allclose(C[:3, :3] @ [0, 1, 0], [0, 0, 1], atol=1e-12)  # model y up


def test_ycbv_parameters() -> None:
    p = object_params("ycbv", 2)
    assert p.mass_kg == pytest.approx(0.411)
    assert p.priority >= 1
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.mass_kg = 1.0  # type: ignore[misc]


def test_objects_without_parameters_get_the_documented_defaults() -> None:
    """object_defaults.yaml is the one source of each default: an object missing from its
    dataset's file, or of a dataset without one, gets exactly those values (mass from the
    density, the mesh's most stable resting pose), the dataset file's defaults over them."""
    from mujoco_grasp_sim import config

    d = config.object_defaults()
    for p in (object_params("nope", 2), object_params("ycbv", 99)):
        assert p.mass_kg is None and p.canonical_rpy_deg is None
        assert p.density_kg_m3 == d["density_kg_m3"] and list(p.friction) == d["friction"]
    assert object_params("nope", 2).convex_hull_within_mm == d["convex_hull_within_mm"]
    assert object_params("ycbv", 99).convex_hull_within_mm == 3.0  # ycbv.yaml's defaults
    assert object_params("ycbv", 99).name == "obj_000099"
    assert object_params("ycbv", 99, {"density_kg_m3": 900.0}).density_kg_m3 == 900.0


def test_unknown_or_mistyped_object_keys_name_the_file_and_key() -> None:
    with pytest.raises(InputError, match=r"^my override: object 3: unknown key densty_kg_m3 \(did you mean "
                                         r"density_kg_m3\?\)"):
        object_params("nope", 3, {"densty_kg_m3": 1.0}, "my override")
    with pytest.raises(InputError, match=r"^my override \(override of object_defaults.yaml\): object 3: friction: "
                                         r"expected a list"):
        object_params("nope", 3, {"friction": "high"}, "my override")
    # CoACD's settings are checked against the installed CoACD's own keyword arguments.
    with pytest.raises(InputError, match=r"^my override: coacd: unknown key treshold \(did you mean "
                                         r"threshold\?\)"):
        object_params("nope", 3, {"coacd": {"treshold": 0.05}}, "my override")


def test_an_object_entry_may_replace_the_coacd_settings(tmp_path, monkeypatch) -> None:
    """An object's own ``coacd`` section replaces the dataset's settings as a whole (they are
    the parts' cache key); other objects keep the dataset's; a wrong key in it names the file,
    the object and the key."""
    cracker, sugar = object_params("ycbv", 2), object_params("ycbv", 3)
    assert cracker.coacd["threshold"] == 0.08 and sugar.coacd["threshold"] == 0.05
    assert set(cracker.coacd) == set(sugar.coacd)
    bad = tmp_path / "mine.yaml"
    bad.write_text("dataset: mine\nobjects:\n  7:\n    coacd: {treshold: 0.1}\n")
    monkeypatch.setattr(objects, "dataset_params_file", lambda dataset: bad)
    with pytest.raises(InputError, match=r"mine.yaml: object 7: coacd: unknown key treshold"):
        object_params("mine", 7)
    from mujoco_grasp_sim import config

    assert object_params("mine", 8).coacd == config.object_defaults()["coacd"]


def test_most_stable_resting_pose_from_the_mesh() -> None:
    """No canonical pose: a long cylinder lies on its side, a plate flat, a box on its
    largest face; a model already resting that way keeps its orientation."""
    cyl = build_object_model(trimesh.creation.cylinder(radius=18, height=220, sections=40), 4, {})
    C = cyl.canonical_pose
    assert abs(C[2, :3] @ [0, 0, 1]) < 1e-6  # the axis lies horizontal
    assert cyl.rest_height == pytest.approx(0.018, abs=1e-3)
    plate = build_object_model(trimesh.creation.box([140, 64, 14]), 2, {})
    np.testing.assert_allclose(plate.canonical_pose[:3, :3], np.eye(3), atol=1e-9)
    box = build_object_model(trimesh.creation.box([50, 80, 120]), 3, {})
    assert box.rest_height == pytest.approx(0.025, abs=1e-6)  # on its 80 x 120 face
    given = build_object_model(trimesh.creation.box([50, 80, 120]), 3, {"canonical_rpy_deg": [0, 0, 0]})
    assert given.rest_height == pytest.approx(0.060)


def dented_box_mm(depth: float) -> trimesh.Trimesh:
    """A 50 x 90 x 170 mm box whose +x face is pushed in by ``depth`` mm at its centre (a
    scanned box's dent): non-convex, its hull farther than ``depth`` - a little from it."""
    box = trimesh.creation.box([50, 90, 170])
    box = box.subdivide().subdivide().subdivide()
    v = np.array(box.vertices)
    on_face = np.isclose(v[:, 0], 25.0)
    r = np.hypot(v[:, 1] / 45.0, v[:, 2] / 85.0)
    v[on_face, 0] -= depth * np.clip(1.0 - r[on_face], 0.0, None)
    mesh = trimesh.Trimesh(v, box.faces, process=True)
    assert mesh.is_watertight and not objects.is_convex(mesh)
    return mesh


def test_a_box_dented_less_than_the_tolerance_is_its_hull(tmp_path, monkeypatch) -> None:
    monkeypatch.setattr(objects, "run_coacd", lambda *a: pytest.fail("coacd called for a dented box"))
    model = build_object_model(dented_box_mm(2.0), 3, {"mass_kg": 0.5, "convex_hull_within_mm": 3.0},
                               cache=tmp_path)
    assert len(model.hulls) == 1
    np.testing.assert_allclose(np.ptp(model.hulls[0][0], axis=0), [0.05, 0.09, 0.17], atol=1e-9)


def test_deeper_dents_and_true_concavities_are_still_decomposed(tmp_path, monkeypatch) -> None:
    calls = []
    monkeypatch.setattr(objects, "run_coacd", lambda mesh, params: calls.append(1) or [
        (np.asarray(mesh.convex_hull.vertices), np.asarray(mesh.convex_hull.faces))] * 2)
    params = {"mass_kg": 0.5, "convex_hull_within_mm": 3.0}
    assert len(build_object_model(dented_box_mm(8.0), 3, params, cache=tmp_path).hulls) == 2
    assert len(build_object_model(l_shape_mm(), 1, params, cache=tmp_path).hulls) == 2
    assert calls == [1, 1]
    # without the tolerance even a slight dent is decomposed (the old rule, volume only)
    build_object_model(dented_box_mm(2.0), 3, {"mass_kg": 0.5}, cache=tmp_path)
    assert calls == [1, 1, 1]


def test_a_flat_mesh_is_a_clear_error(tmp_path) -> None:
    sheet = trimesh.Trimesh(np.array([[0, 0, 0], [60, 0, 0], [60, 60, 0], [0, 60, 0.0]]),
                            np.array([[0, 1, 2], [0, 2, 3]]), process=False)
    with pytest.raises(InputError, match=r"^object 4: the mesh is flat \(its vertices lie in one "
                                         r"plane or line\): no solid to simulate$"):
        build_object_model(sheet, 4, {"mass_kg": 0.1}, cache=tmp_path)
