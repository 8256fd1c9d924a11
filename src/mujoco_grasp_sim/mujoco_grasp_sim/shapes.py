"""Free-form test objects for grasp synthesis, written as a small BOP ``models/`` folder.

Shapes no hand-made grasp exists for, each a different difficulty: a non-convex blob
(lumpy, several convex parts), a thin plate (lies flat: only its edges can be pinched), a
mug with a handle (non-convex, handle beside the body) and a long cylinder (lies on its
side). All watertight, in millimetres, about the size of household objects.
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
