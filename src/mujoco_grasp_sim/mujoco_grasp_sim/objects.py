"""Object models for the simulator: collision hulls, mass, inertia, friction, resting pose.

A BOP mesh (mm) becomes a MuJoCo-ready object (m): MuJoCo collides meshes through their
convex hulls, so a non-convex mesh is split into convex parts with CoACD. That is slow
(tens of seconds), so the parts are cached on disk, keyed by the mesh content and the CoACD
settings, and never recomputed. A mesh that is convex up to scan noise is its own single
part: its volume within 1% of its hull's, or its hull nowhere farther than
``convex_hull_within_mm`` (objects YAML) from its surface. Why: a scanned box is dented by
a millimetre or two, and CoACD then cuts it into a few parts whose decimated hulls need not
reach the faces it stands and is gripped on (the real YCB-V sugar and gelatin boxes stood
on half their base and toppled before the hand arrived). Mass and inertia come from the watertight mesh at a uniform
density (the paper's assumption), the density following from the object's published mass.
"""
from __future__ import annotations

import hashlib
import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

from grasp_eval_core.errors import InputError
from grasp_eval_core.se3 import make_T

from . import config

CONVEX_TOLERANCE = 0.01  # volume within 1% of the hull volume: treat as convex
HULL_SAMPLES = 2000  # points on the hull surface measured against the mesh (fixed seed)


@dataclass
class ObjectModel:
    """One rigid object, in metres, in its BOP model frame."""

    obj_id: int
    name: str
    hulls: list[tuple[np.ndarray, np.ndarray]]  # convex parts: (vertices (n,3) m, faces (k,3))
    mass: float  # kg
    com: np.ndarray  # centroid (uniform density) in the model frame, m
    inertia: np.ndarray  # (3,3) about the centroid, model axes, kg m^2
    friction: tuple[float, float, float]
    canonical_pose: np.ndarray  # C: sim-world-from-model at rest on the table
    priority: int = 1
    condim: int = 4
    visual_vertices: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    visual_faces: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), dtype=np.int64))

    @property
    def rest_height(self) -> float:
        """Height (m) of the centroid above the table at the canonical pose."""
        return float((self.canonical_pose @ np.append(self.com, 1.0))[2])


def object_params(dataset: str, obj_id: int) -> dict[str, Any]:
    """Merged parameters of one object from objects/<dataset>.yaml (defaults filled in)."""
    path = config.dataset_file("objects", dataset)
    data = config.load_yaml(path)
    objects = data.get("objects") or {}
    entry = objects.get(obj_id, objects.get(str(obj_id)))
    if entry is None:
        raise InputError(f"object {obj_id} has no physical parameters (known objects: "
                         f"{', '.join(str(k) for k in objects)})", source=path)
    config.check_keys(data.get("defaults") or {}, config.OBJECT_KEYS, "defaults", path)
    config.check_keys(entry, config.OBJECT_KEYS, f"object {obj_id}", path)
    params = config.deep_update(data.get("defaults") or {}, entry)
    params["coacd"] = dict(data.get("coacd") or {})
    params.setdefault("name", f"obj_{obj_id:06d}")
    return params


def mesh_key(vertices: np.ndarray, faces: np.ndarray, coacd_params: dict[str, Any]) -> str:
    """Cache key: sha256 of the mesh bytes and the decomposition settings."""
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(faces, dtype=np.int64).tobytes())
    h.update(json.dumps(coacd_params, sort_keys=True).encode())
    return h.hexdigest()


def is_convex(mesh: trimesh.Trimesh) -> bool:
    """True when the mesh volume is within 1% of its convex hull's volume."""
    hull_volume = mesh.convex_hull.volume
    return hull_volume > 0 and abs(hull_volume - abs(mesh.volume)) <= CONVEX_TOLERANCE * hull_volume


def hull_stays_within(mesh: trimesh.Trimesh, within: float) -> bool:
    """True when no point of the mesh's convex hull (sampled) is farther than ``within``
    (mesh units) from the mesh's surface: the mesh is convex up to dents that small."""
    points, _ = trimesh.sample.sample_surface_even(mesh.convex_hull, HULL_SAMPLES, seed=0)
    _, distance, _ = trimesh.proximity.closest_point(mesh, points)
    return bool(np.max(distance) <= within)


def run_coacd(mesh: trimesh.Trimesh, coacd_params: dict[str, Any]) -> list[tuple[np.ndarray, np.ndarray]]:
    """Convex decomposition with CoACD (imported here: heavy, and only needed on a cache miss)."""
    import coacd

    coacd.set_log_level("error")
    parts = coacd.run_coacd(coacd.Mesh(np.asarray(mesh.vertices), np.asarray(mesh.faces)),
                            **coacd_params)
    return [(np.asarray(v, dtype=float), np.asarray(f, dtype=np.int64)) for v, f in parts]


def _save_hulls(path: Path, hulls: list[tuple[np.ndarray, np.ndarray]]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, vertices=np.concatenate([v for v, _ in hulls]),
             faces=np.concatenate([f for _, f in hulls]),
             n_vertices=np.array([len(v) for v, _ in hulls]),
             n_faces=np.array([len(f) for _, f in hulls]))
    tmp.replace(path)  # atomic: parallel workers never read a half-written file


def _load_hulls(path: Path) -> list[tuple[np.ndarray, np.ndarray]]:
    with np.load(path, allow_pickle=False) as data:
        v_split = np.cumsum(data["n_vertices"])[:-1]
        f_split = np.cumsum(data["n_faces"])[:-1]
        return list(zip(np.split(data["vertices"], v_split), np.split(data["faces"], f_split)))


def convex_parts(mesh: trimesh.Trimesh, coacd_params: dict[str, Any],
                 cache: Path | str | None = None,
                 hull_within: float = 0.0) -> list[tuple[np.ndarray, np.ndarray]]:
    """Convex parts of a mesh (same units as the mesh), from the cache when possible.

    ``hull_within`` (mesh units, 0: off): a mesh whose hull stays that close to it is one
    part, its hull (the decision is cached with the parts).
    """
    hull = mesh.convex_hull
    single = [(np.asarray(hull.vertices, dtype=float), np.asarray(hull.faces, dtype=np.int64))]
    if is_convex(mesh):
        return single
    settings = dict(coacd_params, convex_hull_within=hull_within) if hull_within > 0 else coacd_params
    path = config.cache_dir(cache) / "coacd" / f"{mesh_key(mesh.vertices, mesh.faces, settings)}.npz"
    if path.is_file():
        return _load_hulls(path)
    hulls = single if hull_within > 0 and hull_stays_within(mesh, hull_within) else run_coacd(mesh, coacd_params)
    _save_hulls(path, hulls)
    return hulls


def canonical_pose(vertices_m: np.ndarray, com_m: np.ndarray, rpy_deg: Any) -> np.ndarray:
    """C: rotate the model by rpy, put its lowest point on z = 0 and its centroid over x=y=0."""
    R = Rotation.from_euler("xyz", np.asarray(rpy_deg, dtype=float), degrees=True).as_matrix()
    z_min = float((vertices_m @ R.T)[:, 2].min())
    c = R @ com_m
    return make_T(R, [-c[0], -c[1], -z_min])


def build_object_model(mesh_mm: trimesh.Trimesh, obj_id: int, params: dict[str, Any],
                       cache: Path | str | None = None) -> ObjectModel:
    """ObjectModel from a BOP mesh in millimetres and the object's YAML parameters."""
    verts_m, faces = np.asarray(mesh_mm.vertices, dtype=float) / 1000.0, np.asarray(mesh_mm.faces)
    # Mass properties need a closed surface. Merging near-duplicate vertices (trimesh's
    # processing) can open one: the LM-O hole punch's file is watertight as stored, merged it
    # is not, and its centroid would come from the convex hull, 7 mm off.
    mesh = trimesh.Trimesh(verts_m, faces, process=False)
    if not mesh.is_watertight:
        mesh = trimesh.Trimesh(verts_m, faces, process=True)
    if len(mesh.faces) == 0:
        raise InputError(f"object {obj_id}: the mesh has no faces")
    solid = mesh if mesh.is_watertight else mesh.convex_hull
    if solid is not mesh:
        warnings.warn(f"object {obj_id}: mesh is not watertight; mass properties from its "
                      "convex hull", stacklevel=2)
    volume = abs(float(solid.volume))
    if volume <= 0:
        raise InputError(f"object {obj_id}: mesh encloses no volume")
    if "mass_kg" in params:
        mass = float(params["mass_kg"])
    else:
        mass = float(params["density_kg_m3"]) * volume
    if not mass > 0:
        raise InputError(f"object {obj_id}: mass must be positive (got {mass})")
    com = np.asarray(solid.center_mass, dtype=float)
    # trimesh's moment_inertia is about the centroid for density 1: scale by the density.
    inertia = np.asarray(solid.moment_inertia, dtype=float) * (mass / volume) / solid.density
    # CoACD runs on the mesh in model units (mm), as the cache key says; scale afterwards.
    mesh_in_mm = trimesh.Trimesh(np.asarray(mesh_mm.vertices, dtype=float),
                                 np.asarray(mesh_mm.faces), process=True)
    hulls = [(v / 1000.0, f) for v, f in convex_parts(
        mesh_in_mm, params.get("coacd", {}), cache, float(params.get("convex_hull_within_mm", 0.0)))]
    friction = tuple(float(x) for x in np.broadcast_to(
        np.asarray(params.get("friction", [0.6, 0.005, 0.0001]), dtype=float), (3,)))
    return ObjectModel(
        obj_id=obj_id, name=str(params.get("name", obj_id)), hulls=hulls, mass=mass, com=com,
        inertia=inertia, friction=friction,  # type: ignore[arg-type]
        canonical_pose=canonical_pose(np.asarray(mesh.vertices), com,
                                      params.get("canonical_rpy_deg", [0, 0, 0])),
        priority=int(params.get("priority", 1)), condim=int(params.get("condim", 4)),
        visual_vertices=np.asarray(mesh.vertices), visual_faces=np.asarray(mesh.faces))
