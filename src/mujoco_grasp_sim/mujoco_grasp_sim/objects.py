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
import dataclasses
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
    params: config.ObjectParams | None = None  # what it was built from

    @property
    def rest_height(self) -> float:
        """Height (m) of the centroid above the table at the canonical pose."""
        return float((self.canonical_pose @ np.append(self.com, 1.0))[2])


DEFAULT_PARAM_SET = "default"  # the parameter set of a dataset without objects/<name>.yaml


def dataset_params_file(dataset: str) -> Path | None:
    """objects/<dataset>.yaml, or None for a dataset without one (defaults only)."""
    try:
        return config.dataset_file("objects", dataset)
    except InputError:
        return None


def _replace_coacd(params: dict[str, Any], section: Any, what: str, source: Path | str) -> None:
    """A ``coacd`` section (of a dataset file, an object entry or an override) replaces the
    CoACD settings as a whole, not key by key: the settings are the parts' cache key."""
    if section is not None:
        config.check_keys(section, config.coacd_keys(), what, source)
        params["coacd"] = dict(section)


def has_object_entry(dataset: str, obj_id: int) -> bool:
    """Does objects/<dataset>.yaml give this object's parameters (else: the defaults)?"""
    path = dataset_params_file(dataset)
    if path is None:
        return False
    objects = config.load_yaml(path).get("objects") or {}
    return obj_id in objects or str(obj_id) in objects


def object_params(dataset: str, obj_id: int, override: dict[str, Any] | None = None,
                  override_source: str = "override") -> config.ObjectParams:
    """Typed parameters of one object: object_defaults.yaml, then objects/<dataset>.yaml's
    ``defaults`` and the object's entry (when the file and the entry exist), then
    ``override``. An unknown key anywhere is an InputError naming its file and the key."""
    params = config.object_defaults()
    path = dataset_params_file(dataset)
    source: Path | str = config.OBJECT_DEFAULTS_FILE
    if path is not None:
        data = config.load_yaml(path)
        objects = data.get("objects") or {}
        if not isinstance(objects, dict):
            raise InputError("objects: expected a mapping of object ids", source=path)
        entry = objects.get(obj_id, objects.get(str(obj_id)))
        config.check_keys(data.get("defaults") or {}, config.OBJECT_KEYS, "defaults", path)
        params = config.deep_update(params, data.get("defaults"))
        _replace_coacd(params, data.get("coacd"), "coacd", path)
        if entry is not None:
            config.check_keys(entry, (*config.OBJECT_KEYS, "coacd"), f"object {obj_id}", path)
            params = config.deep_update(params, {k: v for k, v in entry.items() if k != "coacd"})
            _replace_coacd(params, entry.get("coacd"), f"object {obj_id}: coacd", path)
        source = path
    if override:
        config.check_keys(override, (*config.OBJECT_KEYS, "coacd"), f"object {obj_id}",
                          override_source)
        params = config.deep_update(params, {k: v for k, v in override.items() if k != "coacd"})
        _replace_coacd(params, override.get("coacd"), "coacd", override_source)
        source = f"{override_source} (override of {Path(source).name})"
    typed = config.object_params_typed(params, source, f"object {obj_id}")
    if typed.name is None:
        typed = dataclasses.replace(typed, name=f"obj_{obj_id:06d}")
    return typed


def mesh_key(vertices: np.ndarray, faces: np.ndarray, coacd_params: dict[str, Any]) -> str:
    """Cache key: sha256 of the mesh bytes and the decomposition settings."""
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(faces, dtype=np.int64).tobytes())
    h.update(json.dumps(coacd_params, sort_keys=True).encode())
    return h.hexdigest()


def check_not_flat(vertices: np.ndarray, what: str = "the mesh") -> None:
    """InputError for vertices in one plane or line: no solid, and no hull (trimesh would
    fail deep inside taking one). ``what`` names the mesh in the message."""
    centred = np.asarray(vertices, dtype=float) - np.mean(vertices, axis=0)
    spread = np.linalg.svd(centred, compute_uv=False) if len(centred) >= 3 else np.zeros(3)
    if len(spread) < 3 or spread[2] <= 1e-9 * max(float(spread[0]), 1e-300):
        raise InputError(f"{what} is flat (its vertices lie in one plane or line): no solid to simulate")


FAR_FROM_ORIGIN = 1.0  # the bounding box's centre this many sizes from the model origin


def check_near_origin(vertices: np.ndarray, what: str = "the mesh") -> None:
    """InputError when the mesh lies far from its model origin (its bounding box's centre
    farther than its own largest extent): BOP models are centred on their origin, and such a
    file is usually exported in scene coordinates, so poses of it would not mean what they
    say."""
    v = np.asarray(vertices, dtype=float)
    lo, hi = v.min(axis=0), v.max(axis=0)
    size = float(np.max(hi - lo))
    centre = float(np.linalg.norm(0.5 * (lo + hi)))
    if centre > FAR_FROM_ORIGIN * size:
        raise InputError(f"{what} lies far from its origin (its centre is {centre:.4g} units "
                         f"from it, {centre / max(size, 1e-12):.1f}x its size {size:.4g}): BOP "
                         "models are centred on their origin")


def is_convex(mesh: trimesh.Trimesh) -> bool:
    """True when the mesh volume is within 1% of its convex hull's volume (InputError for a
    flat mesh)."""
    check_not_flat(mesh.vertices)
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


def _parts_path(mesh: trimesh.Trimesh, coacd_params: dict[str, Any], cache: Path | str | None,
                hull_within: float) -> Path | None:
    """Where the mesh's convex parts are cached; None for a convex mesh (its hull, no file)."""
    if is_convex(mesh):
        return None
    settings = dict(coacd_params, convex_hull_within=hull_within) if hull_within > 0 else coacd_params
    return config.cache_dir(cache) / "coacd" / f"{mesh_key(mesh.vertices, mesh.faces, settings)}.npz"


def convex_parts(mesh: trimesh.Trimesh, coacd_params: dict[str, Any],
                 cache: Path | str | None = None,
                 hull_within: float = 0.0) -> list[tuple[np.ndarray, np.ndarray]]:
    """Convex parts of a mesh (same units as the mesh), from the cache when possible.

    ``hull_within`` (mesh units, 0: off): a mesh whose hull stays that close to it is one
    part, its hull (the decision is cached with the parts).
    """
    hull = mesh.convex_hull
    single = [(np.asarray(hull.vertices, dtype=float), np.asarray(hull.faces, dtype=np.int64))]
    path = _parts_path(mesh, coacd_params, cache, hull_within)
    if path is None:
        return single
    if path.is_file():
        return _load_hulls(path)
    hulls = single if hull_within > 0 and hull_stays_within(mesh, hull_within) else run_coacd(mesh, coacd_params)
    _save_hulls(path, hulls)
    return hulls


def canonical_pose(vertices_m: np.ndarray, com_m: np.ndarray, rpy_deg: Any = None,
                   R: np.ndarray | None = None) -> np.ndarray:
    """C: rotate the model by rpy (or R), put its lowest point on z = 0 and its centroid
    over x=y=0."""
    if R is None:
        R = Rotation.from_euler("xyz", np.asarray(rpy_deg, dtype=float), degrees=True).as_matrix()
    z_min = float((vertices_m @ R.T)[:, 2].min())
    c = R @ com_m
    return make_T(R, [-c[0], -c[1], -z_min])


STABLE_POSE_DIRECTIONS = 3000  # drop directions sampled on the sphere (Fibonacci: fixed)


def stable_rest_rotation(vertices: np.ndarray, com: np.ndarray) -> np.ndarray:
    """Rotation (sim-from-model) of the mesh's most stable resting pose
    (the first of ``stable_rest_rotations``)."""
    return stable_rest_rotations(vertices, com)[0][0]


def stable_rest_rotations(vertices: np.ndarray, com: np.ndarray) -> list[tuple[np.ndarray, float]]:
    """The mesh's stable resting poses, most probable first: (rotation sim-from-model, share
    of drop directions that end in it).

    The pose it most probably comes to rest in when dropped, quasi-statically, the idea of
    trimesh's ``compute_stable_poses`` (which needs networkx, not a dependency here): the
    centroid's height over the table when the model's direction u points down is the hull's
    support h(u) = max (v - c).u; from every one of a fixed set of drop directions the
    object topples downhill on h until a local minimum, a resting face. Minima at the same
    height (within 2% of the size: the facets of a cylinder's side, rolling between them)
    form one pose; the share of directions in its basin is its probability; it rests on the
    hull facet nearest to its lowest direction. The rotation is the smallest one that turns
    that facet down onto the table, so a model already standing on it keeps its orientation.
    """
    from scipy.spatial import ConvexHull, QhullError, cKDTree

    v = np.asarray(vertices, dtype=float)
    try:
        hull = ConvexHull(v)
    except (QhullError, ValueError):
        raise InputError("the mesh has no stable resting pose (flat or degenerate hull)") from None
    hv = v[hull.vertices] - com
    k = np.arange(STABLE_POSE_DIRECTIONS) + 0.5
    z = 1.0 - 2.0 * k / STABLE_POSE_DIRECTIONS
    phi = np.pi * (1.0 + 5 ** 0.5) * k
    u = np.column_stack([np.sqrt(1 - z ** 2) * np.cos(phi), np.sqrt(1 - z ** 2) * np.sin(phi), z])
    h = (u @ hv.T).max(axis=1)
    _, nbr = cKDTree(u).query(u, k=9)
    down = nbr[np.arange(len(u)), np.argmin(h[nbr], axis=1)]  # steepest neighbour (or itself)
    for _ in range(64):  # pointer jumping to the basin's minimum
        nxt = down[down]
        if np.array_equal(nxt, down):
            break
        down = nxt
    minima, count = np.unique(down, return_counts=True)
    tol = 0.02 * float(np.ptp(v, axis=0).max())
    order = np.argsort(h[minima])
    groups: list[list[int]] = []  # minima of (nearly) the same height: one pose
    for i in order:
        if groups and h[minima[i]] - h[minima[groups[-1][0]]] <= tol:
            groups[-1].append(i)
        else:
            groups.append([i])
    groups.sort(key=lambda g: (-int(count[g].sum()), h[minima[g[0]]]))
    out = []
    for g in groups:
        u_rest = u[minima[min(g, key=lambda i: h[minima[i]])]]
        facet = hull.equations[np.argmax(hull.equations[:, :3] @ u_rest), :3]
        R, _ = Rotation.align_vectors([[0.0, 0.0, -1.0]], [facet])
        out.append((R.as_matrix(), float(count[g].sum()) / STABLE_POSE_DIRECTIONS))
    return out


SETTLE_S = 2.0  # s on the table, hand absent, to settle a computed resting pose


def settled_rotation(hulls: list[tuple[np.ndarray, np.ndarray]], mass: float, com: np.ndarray,
                     inertia: np.ndarray, friction: Any, C: np.ndarray) -> np.ndarray:
    """The object's rotation after SETTLE_S on the table from pose C (sim.yaml's physics)."""
    import mujoco

    from .scene import add_object, set_physics

    obj = ObjectModel(obj_id=0, name="settle", hulls=hulls, mass=mass, com=com, inertia=inertia,
                      friction=tuple(friction), canonical_pose=C)  # type: ignore[arg-type]
    sim = config.sim_config()
    spec = mujoco.MjSpec()
    spec.compiler.degree = False
    set_physics(spec, sim.physics)
    spec.worldbody.add_geom(name="table", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[1.0, 1.0, 0.01],
                            friction=list(sim.table.friction))
    add_object(spec, obj)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_step(model, data, nstep=int(round(SETTLE_S / model.opt.timestep)))
    return np.asarray(data.xmat[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "object")],
                      dtype=float).reshape(3, 3)


def rest_rpy_deg(C: np.ndarray) -> list[float]:
    """C's rotation as objects YAML's canonical_rpy_deg (x, y, z extrinsic, degrees)."""
    with warnings.catch_warnings():  # gimbal lock: any one of the equivalent triples will do
        warnings.simplefilter("ignore", UserWarning)
        rpy = Rotation.from_matrix(np.asarray(C)[:3, :3]).as_euler("xyz", degrees=True)
    return [float(a) for a in rpy]


def _decomposed_mesh(mesh_mm: trimesh.Trimesh) -> trimesh.Trimesh:
    """The mesh CoACD runs on: model units (mm), as the cache key says; scaled afterwards."""
    return trimesh.Trimesh(np.asarray(mesh_mm.vertices, dtype=float), np.asarray(mesh_mm.faces),
                           process=True)


def convex_parts_cached(mesh_mm: trimesh.Trimesh, params: config.ObjectParams,
                        cache: Path | str | None = None) -> bool:
    """True when build_object_model will not run CoACD for this mesh: it is convex, or its
    parts are in the cache."""
    check_near_origin(mesh_mm.vertices)
    path = _parts_path(_decomposed_mesh(mesh_mm), dict(params.coacd), cache,
                       float(params.convex_hull_within_mm))
    return path is None or path.is_file()


def build_object_model(mesh_mm: trimesh.Trimesh, obj_id: int,
                       params: config.ObjectParams | dict[str, Any] | None = None,
                       cache: Path | str | None = None, source: Path | str | None = None) -> ObjectModel:
    """ObjectModel from a BOP mesh in millimetres and the object's parameters (an
    ObjectParams, or a mapping of keys over object_defaults.yaml); ``source``, the mesh's
    file, is named in warnings."""
    if not isinstance(params, config.ObjectParams):
        params = object_params(DEFAULT_PARAM_SET, obj_id, params or None, "object parameters")
    verts_m, faces = np.asarray(mesh_mm.vertices, dtype=float) / 1000.0, np.asarray(mesh_mm.faces)
    # Mass properties need a closed surface. Merging near-duplicate vertices (trimesh's
    # processing) can open one: the LM-O hole punch's file is watertight as stored, merged it
    # is not, and its centroid would come from the convex hull, 7 mm off.
    mesh = trimesh.Trimesh(verts_m, faces, process=False)
    if not mesh.is_watertight:
        mesh = trimesh.Trimesh(verts_m, faces, process=True)
    if len(mesh.faces) == 0:
        raise InputError(f"object {obj_id}: the mesh has no faces")
    check_not_flat(mesh.vertices, f"object {obj_id}: the mesh")
    check_near_origin(mesh.vertices, f"object {obj_id}: the mesh")
    solid = mesh if mesh.is_watertight else mesh.convex_hull
    if solid is not mesh:
        where = f"{source}: " if source else ""
        warnings.warn(f"{where}object {obj_id}: mesh is not watertight; mass properties from its "
                      "convex hull", stacklevel=2)
    volume = abs(float(solid.volume))
    if volume <= 0:
        raise InputError(f"object {obj_id}: mesh encloses no volume")
    mass = float(params.mass_kg) if params.mass_kg is not None else float(params.density_kg_m3) * volume
    if not mass > 0:
        raise InputError(f"object {obj_id}: mass must be positive (got {mass})")
    com = np.asarray(solid.center_mass, dtype=float)
    # trimesh's moment_inertia is about the centroid for density 1: scale by the density.
    inertia = np.asarray(solid.moment_inertia, dtype=float) * (mass / volume) / solid.density
    hulls = [(v / 1000.0, f) for v, f in convex_parts(
        _decomposed_mesh(mesh_mm), dict(params.coacd), cache, float(params.convex_hull_within_mm))]
    friction = tuple(float(x) for x in np.broadcast_to(np.asarray(params.friction, dtype=float), (3,)))
    if params.canonical_rpy_deg is None:  # no canonical pose given: the most stable one
        # of the collision parts (what touches the table in the sim; their hull differs from
        # the mesh's by the decimation, and a pose stable for the mesh rocked the LM-O duck),
        # lowered onto the table by them too
        parts = np.vstack([v for v, _ in hulls])
        try:
            C = canonical_pose(parts, com, R=stable_rest_rotation(parts, com))
        except InputError as exc:
            raise InputError(f"object {obj_id}: {exc.problem}") from None
        # then let it settle there in the simulator, as the LM-O canonical poses were
        # measured: contact softness and the parts' shapes tilt it by a few degrees, and
        # starting at the settled pose it stays still when the trial begins
        C = canonical_pose(parts, com, R=settled_rotation(hulls, mass, com, inertia, friction, C))
    else:
        C = canonical_pose(np.asarray(mesh.vertices), com, params.canonical_rpy_deg)
    return ObjectModel(
        obj_id=obj_id, name=str(params.name or f"obj_{obj_id:06d}"), hulls=hulls, mass=mass,
        com=com, inertia=inertia, friction=friction,  # type: ignore[arg-type]
        canonical_pose=C, priority=int(params.priority), condim=int(params.condim),
        visual_vertices=np.asarray(mesh.vertices), visual_faces=np.asarray(mesh.faces),
        params=params)
