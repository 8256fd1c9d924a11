"""Free-form test objects for grasp synthesis, written as a small BOP ``models/`` folder.

Shapes no hand-made grasp exists for, each a different difficulty: a non-convex blob
(lumpy, several convex parts), a thin plate (lies flat: only its edges can be pinched), a
mug with a handle (non-convex, handle beside the body) and a long cylinder (lies on its
side); and for the planner's harder cases (``generated_shapes``): a ring (the tube can be
pinched through the hole), an L-bracket, a bent tube lying flat, a bowl (only its rim fits
a hand), a jug wider than the Franka Hand's stroke with a handle, a marker-thin rod and a
flat bar. All watertight, in millimetres, about the size of household objects.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import trimesh


def blob(seed: int = 0, radius: float = 35.0) -> trimesh.Trimesh:
    """A lumpy, non-convex blob: an icosphere whose radius varies with a few bumps."""
    rng = np.random.default_rng(seed)
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    v = np.asarray(sphere.vertices)
    bumps = rng.normal(size=(5, 3))
    bumps /= np.linalg.norm(bumps, axis=1, keepdims=True)
    r = 1.0 + sum(0.25 * np.exp(-8.0 * (1.0 - v @ b)) for b in bumps) - 0.1 * (v[:, 2] ** 2)
    return trimesh.Trimesh(v * (radius * r)[:, None] * [1.0, 0.8, 1.1], sphere.faces)


def plate(size: tuple[float, float, float] = (140.0, 64.0, 14.0)) -> trimesh.Trimesh:
    return trimesh.creation.box(size)


def mug(radius: float = 40.0, height: float = 95.0, wall: float = 5.0) -> trimesh.Trimesh:
    """A mug: a cup (open top, closed bottom, revolved from its wall profile) with a ring
    handle on its side. The handle is a separate closed surface dipping 3 mm into the wall
    (no boolean backend needed; the overlap adds < 1% to the volume)."""
    r_in = radius - wall
    profile = np.array([[0.0, 0.0], [radius, 0.0], [radius, height], [r_in, height],
                        [r_in, wall], [0.0, wall]])
    cup = trimesh.creation.revolve(profile, sections=48)
    handle = trimesh.creation.torus(major_radius=25.0, minor_radius=6.0, major_sections=32,
                                    minor_sections=12)
    handle.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    handle.apply_translation([radius + 25.0 - 9.0, 0, 0.5 * height])
    out = trimesh.util.concatenate([cup, handle])
    out.apply_translation([0, 0, -0.5 * height])  # model origin near the centre, as BOP's
    return out


def long_cylinder(radius: float = 18.0, length: float = 220.0) -> trimesh.Trimesh:
    return trimesh.creation.cylinder(radius=radius, height=length, sections=40)


def ring(major: float = 42.0, minor: float = 9.0) -> trimesh.Trimesh:
    return trimesh.creation.torus(major_radius=major, minor_radius=minor, major_sections=40,
                                  minor_sections=16)


def prism(outline: np.ndarray, triangles: np.ndarray, depth: float) -> trimesh.Trimesh:
    """A polygon (x, y outline, counter-clockwise, triangulated by ``triangles``) extruded
    by ``depth`` along z, centred on z = 0."""
    n = len(outline)
    bottom = np.column_stack([outline, np.full(n, -depth / 2)])
    top = np.column_stack([outline, np.full(n, depth / 2)])
    faces = [t[::-1] for t in triangles] + [t + n for t in triangles]
    for i in range(n):
        j = (i + 1) % n
        faces += [[i, j, j + n], [i, j + n, i + n]]
    return trimesh.Trimesh(np.vstack([bottom, top]), np.array(faces), process=True)


def l_bracket(leg_a: float = 90.0, leg_b: float = 60.0, thick: float = 10.0,
              depth: float = 40.0) -> trimesh.Trimesh:
    """An angle bracket: two plates at a right angle (its L section extruded)."""
    outline = np.array([[0, 0], [leg_a, 0], [leg_a, thick], [thick, thick], [thick, leg_b],
                        [0, leg_b]], float)
    tris = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 5]])
    m = prism(outline, tris, depth)
    m.apply_translation(-m.bounds.mean(axis=0))
    return m


def tube(path: np.ndarray, radius: float, sections: int = 16) -> trimesh.Trimesh:
    """A closed tube of circular section along a polyline (end caps flat)."""
    path = np.asarray(path, float)
    tangents = np.gradient(path, axis=0)
    tangents /= np.linalg.norm(tangents, axis=1, keepdims=True)
    normal = np.cross(tangents[0], [0.0, 0.0, 1.0] if abs(tangents[0][2]) < 0.9 else [1.0, 0.0, 0.0])
    normal /= np.linalg.norm(normal)
    a = 2 * np.pi * np.arange(sections) / sections
    rings = []
    for t in tangents:  # parallel transport of the section's frame along the path
        normal = normal - t * (normal @ t)
        normal /= np.linalg.norm(normal)
        binormal = np.cross(t, normal)
        rings.append(np.cos(a)[:, None] * normal + np.sin(a)[:, None] * binormal)
    verts = np.vstack([p + radius * r for p, r in zip(path, rings)] + [path[:1], path[-1:]])
    faces = []
    m = len(path)
    for i in range(m - 1):
        for k in range(sections):
            a0, a1 = i * sections + k, i * sections + (k + 1) % sections
            b0, b1 = a0 + sections, a1 + sections
            faces += [[a0, a1, b1], [a0, b1, b0]]
    c0, c1 = m * sections, m * sections + 1
    for k in range(sections):
        faces.append([c0, (k + 1) % sections, k])
        faces.append([c1, (m - 1) * sections + k, (m - 1) * sections + (k + 1) % sections])
    mesh = trimesh.Trimesh(verts, np.array(faces), process=True)
    if mesh.volume < 0:
        mesh.invert()
    return mesh


def bent_tube(arm: float = 70.0, bend: float = 30.0, radius: float = 10.0) -> trimesh.Trimesh:
    """A tube bent through 90 deg in its own plane: two straight arms and a quarter circle."""
    straight_a = np.column_stack([np.linspace(-arm, 0, 8), np.full(8, -bend), np.zeros(8)])[:-1]
    phi = np.linspace(-np.pi / 2, 0, 10)
    arc = np.column_stack([bend * np.cos(phi), bend * np.sin(phi), np.zeros_like(phi)])
    straight_b = np.column_stack([np.full(8, bend), np.linspace(0, arm, 8), np.zeros(8)])[1:]
    m = tube(np.vstack([straight_a, arc, straight_b]), radius)
    m.apply_translation(-m.bounds.mean(axis=0))
    return m


def bowl(radius: float = 75.0, height: float = 50.0, wall: float = 4.0) -> trimesh.Trimesh:
    """A bowl wider than either hand: revolved from its wall profile (a flat foot, a
    flaring wall, a rim)."""
    profile = np.array([[0.0, 0.0], [0.55 * radius, 0.0], [radius, height], [radius - wall, height],
                        [0.55 * radius - wall, wall], [0.0, wall]])
    m = trimesh.creation.revolve(profile, sections=48)
    m.apply_translation([0, 0, -0.5 * height])
    return m


def jug(radius: float = 55.0, height: float = 150.0) -> trimesh.Trimesh:
    """A jug wider than the Franka Hand's stroke, with a handle: only the handle fits it."""
    return mug(radius=radius, height=height, wall=5.0)


def rod(radius: float = 9.0, length: float = 130.0) -> trimesh.Trimesh:
    """A marker-thin rod: lies on its side, lower than the tendon hand's fingertips."""
    return trimesh.creation.cylinder(radius=radius, height=length, sections=24)


def flat_bar(size: tuple[float, float, float] = (150.0, 25.0, 8.0)) -> trimesh.Trimesh:
    """A flat bar (a ruler, a wrench's handle): lies flat, 8 mm high."""
    return trimesh.creation.box(size)


def generated_shapes() -> dict[int, tuple[str, trimesh.Trimesh]]:
    """The planner's harder cases, obj_id -> (name, mesh in mm)."""
    return {1: ("ring", ring()), 2: ("l_bracket", l_bracket()), 3: ("bent_tube", bent_tube()),
            4: ("bowl", bowl()), 5: ("jug", jug()), 6: ("rod", rod()), 7: ("flat_bar", flat_bar())}


def freeform_shapes() -> dict[int, tuple[str, trimesh.Trimesh]]:
    """obj_id -> (name, mesh in mm)."""
    return {1: ("blob", blob()), 2: ("plate", plate()), 3: ("mug", mug()),
            4: ("long_cylinder", long_cylinder())}


def write_bop_models(root: Path, meshes: dict[int, trimesh.Trimesh]) -> Path:
    """``root/models/obj_NNNNNN.ply`` and ``models_info.json`` (BOP layout); returns root."""
    models = Path(root) / "models"
    models.mkdir(parents=True, exist_ok=True)
    info = {}
    for obj_id, mesh in meshes.items():
        mesh.export(models / f"obj_{obj_id:06d}.ply")
        lo, hi = mesh.bounds
        d = float(np.max(np.linalg.norm(mesh.vertices[:, None] - mesh.vertices[None], axis=2))
                  if len(mesh.vertices) < 3000 else np.linalg.norm(hi - lo))
        info[str(obj_id)] = {"diameter": d, "min_x": float(lo[0]), "min_y": float(lo[1]),
                             "min_z": float(lo[2]), "size_x": float(hi[0] - lo[0]),
                             "size_y": float(hi[1] - lo[1]), "size_z": float(hi[2] - lo[2])}
    (models / "models_info.json").write_text(json.dumps(info, indent=1))
    return Path(root)
