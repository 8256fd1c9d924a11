"""Read a BOP-format dataset: object models, per-image ground truth and cameras.

BOP files use millimetres; this module keeps them in mm (the field names say so) and
leaves the conversion to SI to the caller at the point of use. Layout read here::

    ROOT/models_info.json is looked up in models_eval/ first, then models/
    ROOT/models/obj_NNNNNN.ply           (mesh for the simulator)
    ROOT/models_eval/obj_NNNNNN.ply      (optional, resampled mesh for the metrics)
    ROOT/<split>/<scene_id:06d>/scene_gt.json, scene_camera.json,
                               scene_gt_info.json (optional), rgb/ (optional)
    ROOT/test_targets_bop19.json         (optional)

Scenes are read lazily, one scene on first access, and cached.
"""
from __future__ import annotations

import json
import math
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .errors import InputError
from .se3 import GT_ORTHO_TOL, make_T, rotation_problem

_SCENE_DIR = re.compile(r"^\d{6}$")
_IMAGE_EXTS = (".png", ".jpg", ".jpeg", ".tif")
# Ground-truth rotations: LM-O's deviate from orthonormal by up to ~1e-2 (old annotations).
# They are kept exactly as written (the BOP toolkit and the published errors use them so);
# only matrices further than se3.GT_ORTHO_TOL from a rotation are rejected. Code that needs
# an exact rigid transform projects with se3.orthonormalize.


class ModelWarning(UserWarning):
    """A model file that loads but looks wrong (not watertight, wrong units)."""


@dataclass(frozen=True, eq=False)
class ModelInfo:
    """One entry of ``models_info.json`` (mm, as in the file)."""

    obj_id: int
    diameter_mm: float
    min_mm: np.ndarray
    size_mm: np.ndarray
    # (K, 4, 4) transforms, translation in mm exactly as in models_info.json.
    symmetries_discrete: np.ndarray = field(default_factory=lambda: np.zeros((0, 4, 4)))
    # ((axis (3,), offset_mm (3,)), ...)
    symmetries_continuous: tuple[tuple[np.ndarray, np.ndarray], ...] = ()

    @property
    def is_symmetric(self) -> bool:
        """True when the model has any discrete or continuous symmetry."""
        return len(self.symmetries_discrete) > 0 or len(self.symmetries_continuous) > 0


@dataclass(frozen=True, eq=False)
class GtInstance:
    """One ground-truth object instance in one image (camera-from-model, mm)."""

    scene_id: int
    im_id: int
    gt_id: int  # index in this image's list in scene_gt.json
    obj_id: int
    R: np.ndarray
    t_mm: np.ndarray
    visib_fract: float | None = None

    @property
    def T_mm(self) -> np.ndarray:
        """4x4 camera-from-model transform, translation in mm."""
        return make_T(self.R, self.t_mm)


@dataclass(frozen=True, eq=False)
class CameraFrame:
    """Intrinsics of one image (pixels) and the depth scale (mm per depth unit)."""

    scene_id: int
    im_id: int
    K: np.ndarray
    depth_scale: float | None = None


# ---------------------------------------------------------------------------- JSON helpers


def load_json(path: Path, what: str) -> Any:
    """Parse a JSON file; a missing or malformed file raises InputError naming it."""
    if not path.is_file():
        raise InputError(f"{what} not found", source=path)
    try:
        with open(path, "r", encoding="utf-8-sig") as f:  # tolerate a BOM, as for results files
            return json.load(f)
    except RecursionError:
        raise InputError(f"malformed JSON in {what}: nested too deeply", source=path) from None
    except json.JSONDecodeError as exc:
        raise InputError(f"malformed JSON in {what}: {exc.msg} (column {exc.colno})",
                         source=path, line=exc.lineno) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read {what}: {exc}", source=path) from None


def _numbers(value: Any, n: int, what: str, path: Path) -> np.ndarray:
    """A list of exactly ``n`` finite numbers, as float64."""
    if not isinstance(value, (list, tuple)) or len(value) != n:
        got = len(value) if isinstance(value, (list, tuple)) else type(value).__name__
        raise InputError(f"{what}: expected {n} numbers, got {got}", source=path)
    try:
        arr = np.array([float(v) for v in value], dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{what}: not all numbers: {value!r}", source=path) from None
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{what}: contains NaN or infinity", source=path)
    return arr


def _number(value: Any, what: str, path: Path) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise InputError(f"{what}: expected a finite number, got {value!r}", source=path)
    return float(value)


def _int_key(key: str, what: str, path: Path) -> int:
    try:
        return int(key)
    except (TypeError, ValueError):
        raise InputError(f"{what}: key {key!r} is not an integer id", source=path) from None


def _obj_id(value: Any, what: str, path: Path) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise InputError(f"{what}: obj_id must be an integer, got {value!r}", source=path)
    return value


def _parse_model_info(key: str, entry: Any, path: Path) -> ModelInfo:
    obj_id = _int_key(key, "models_info.json", path)
    where = f"object {obj_id}"
    if not isinstance(entry, dict):
        raise InputError(f"{where}: expected an object, got {type(entry).__name__}", source=path)
    for k in ("diameter", "min_x", "min_y", "min_z", "size_x", "size_y", "size_z"):
        if k not in entry:
            raise InputError(f"{where}: missing key {k!r}", source=path)
    diameter = _number(entry["diameter"], f"{where} diameter", path)
    if diameter <= 0:
        raise InputError(f"{where}: diameter must be positive, got {diameter}", source=path)
    mins = np.array([_number(entry[f"min_{a}"], f"{where} min_{a}", path) for a in "xyz"])
    size = np.array([_number(entry[f"size_{a}"], f"{where} size_{a}", path) for a in "xyz"])
    for k in ("symmetries_discrete", "symmetries_continuous"):
        if not isinstance(entry.get(k, []) or [], list):
            raise InputError(f"{where} {k}: expected a list, got {type(entry[k]).__name__}", source=path)
    sym_d = []
    for i, flat in enumerate(entry.get("symmetries_discrete", []) or []):
        S = _numbers(flat, 16, f"{where} symmetries_discrete[{i}]", path).reshape(4, 4)
        if rotation_problem(S[:3, :3], GT_ORTHO_TOL):
            raise InputError(f"{where} symmetries_discrete[{i}]: not a rotation", source=path)
        sym_d.append(S)
    sym_c = []
    for i, sym in enumerate(entry.get("symmetries_continuous", []) or []):
        if not isinstance(sym, dict) or "axis" not in sym:
            raise InputError(f"{where} symmetries_continuous[{i}]: needs 'axis'", source=path)
        axis = _numbers(sym["axis"], 3, f"{where} symmetries_continuous[{i}].axis", path)
        norm = np.linalg.norm(axis)
        if norm < 1e-9:
            raise InputError(f"{where} symmetries_continuous[{i}]: zero axis", source=path)
        offset = _numbers(sym.get("offset", [0, 0, 0]), 3,
                          f"{where} symmetries_continuous[{i}].offset", path)
        sym_c.append((axis / norm, offset))
    return ModelInfo(obj_id=obj_id, diameter_mm=diameter, min_mm=mins, size_mm=size,
                     symmetries_discrete=np.array(sym_d, dtype=float).reshape(-1, 4, 4),
                     symmetries_continuous=tuple(sym_c))


def load_models_info(path: Path | str) -> dict[int, ModelInfo]:
    """Parse a ``models_info.json`` file into ModelInfo records keyed by obj_id.

    Keys starting with an underscore (comments such as ``_provenance``) are ignored.
    """
    path = Path(path)
    data = load_json(path, "models_info.json")
    if isinstance(data, dict):
        data = {k: v for k, v in data.items() if not str(k).startswith("_")}
    if not isinstance(data, dict) or not data:
        raise InputError("models_info.json must be a non-empty object keyed by obj_id",
                         source=path)
    infos = (_parse_model_info(k, v, path) for k, v in data.items())
    return {info.obj_id: info for info in infos}


# ---------------------------------------------------------------------------- the dataset


@dataclass
class _Scene:
    gt: dict[int, list[GtInstance]]
    cameras: dict[int, CameraFrame]
    image_ids: list[int]


class BopDataset:
    """A BOP dataset directory (one split), read lazily.

    ``models_only``: the folder may hold just ``models/`` (what the simulator needs: meshes
    and models_info); then there are no scenes.
    """

    def __init__(self, root: Path | str, split: str | None = None, *,
                 models_only: bool = False) -> None:
        self.root = Path(root)
        if not self.root.is_dir():
            raise InputError("BOP dataset directory not found", source=self.root)
        self.name = self.root.resolve().name
        self.split = self._choose_split(split, models_only)
        self.split_dir = self.root / (self.split or "test")
        models_eval = self.root / "models_eval"
        info_dir = models_eval if (models_eval / "models_info.json").is_file() else self.root / "models"
        self.models_info: dict[int, ModelInfo] = load_models_info(info_dir / "models_info.json")
        self._scene_ids = [] if self.split is None else sorted(
            int(p.name) for p in self.split_dir.iterdir() if p.is_dir() and _SCENE_DIR.match(p.name))
        self._scenes: dict[int, _Scene] = {}
        self._meshes: dict[tuple[int, bool], Any] = {}
        self._points: dict[int, np.ndarray] = {}
        self._targets: list[tuple[int, int, int, int]] | None | bool = False  # False: unread

    def __repr__(self) -> str:
        return f"BopDataset({str(self.root)!r}, split={self.split!r})"

    def _choose_split(self, split: str | None, models_only: bool = False) -> str | None:
        def has_scenes(d: Path) -> bool:
            return d.is_dir() and any(p.is_dir() and _SCENE_DIR.match(p.name) for p in d.iterdir())

        if split is not None:
            if not has_scenes(self.root / split):
                raise InputError(f"split {split!r} has no scene directories (NNNNNN/)",
                                 source=self.root / split)
            return split
        if has_scenes(self.root / "test"):
            return "test"
        candidates = sorted(p.name for p in self.root.iterdir()
                            if not p.name.startswith("models") and has_scenes(p))
        if len(candidates) == 1:
            return candidates[0]
        if not candidates:
            if models_only:
                return None
            raise InputError("no split directory with scene directories (e.g. test/000048/) "
                             "found", source=self.root)
        raise InputError(f"several splits found, choose one with --split: {', '.join(candidates)}",
                         source=self.root)

    # ------------------------------------------------------------------ objects

    def obj_ids(self) -> list[int]:
        """Object ids listed in models_info.json, ascending."""
        return sorted(self.models_info)

    def _check_obj(self, obj_id: int) -> None:
        if obj_id not in self.models_info:
            raise InputError(f"object {obj_id} is not in models_info.json (known: "
                             f"{', '.join(map(str, self.obj_ids()))})", source=self.root)

    def model_path(self, obj_id: int, eval_model: bool = False) -> Path:
        """PLY of an object: ``models/`` (full mesh; the simulator's), or ``models_eval/``
        when ``eval_model`` and it exists (the resampled mesh BOP uses for the metrics).
        Falls back to the other directory when the preferred one lacks the file."""
        self._check_obj(obj_id)
        name = f"obj_{obj_id:06d}.ply"
        dirs = ["models_eval", "models"] if eval_model else ["models", "models_eval"]
        for d in dirs:
            p = self.root / d / name
            if p.is_file():
                return p
        raise InputError(f"model of object {obj_id} not found ({name} in models/ or "
                         f"models_eval/)", source=self.root)

    def model_mesh(self, obj_id: int, eval_model: bool = False):
        """The object's mesh (trimesh.Trimesh, mm), checked and cached."""
        key = (obj_id, eval_model)
        if key not in self._meshes:
            self._meshes[key] = load_model_mesh(self.model_path(obj_id, eval_model),
                                                self.models_info[obj_id])
        return self._meshes[key]

    def model_points(self, obj_id: int) -> np.ndarray:
        """(N, 3) model vertices in mm for the metrics (models_eval/ when present).

        Every vertex as the PLY stores it, like the BOP toolkit's metrics: duplicates (seams)
        and unreferenced vertices count, since ADD and ADI average over them.
        """
        if obj_id not in self._points:
            pts = load_model_vertices(self.model_path(obj_id, eval_model=True))
            pts.setflags(write=False)
            self._points[obj_id] = pts
        return self._points[obj_id]

    # ------------------------------------------------------------------ scenes

    def scene_ids(self) -> list[int]:
        """Scene ids of the split, ascending."""
        return list(self._scene_ids)

    def _scene(self, scene_id: int) -> _Scene:
        scene = self._scenes.get(scene_id)
        if scene is None:
            if self.split is None:
                raise InputError(f"scene {scene_id}: this folder has models only (no split "
                                 "with scenes)", source=self.root)
            if scene_id not in self._scene_ids:
                raise InputError(f"scene {scene_id} is not in split {self.split!r}",
                                 source=self.split_dir)
            scene = self._load_scene(scene_id)
            self._scenes[scene_id] = scene
        return scene

    def _load_scene(self, scene_id: int) -> _Scene:
        d = self.split_dir / f"{scene_id:06d}"
        gt_path, info_path, cam_path = d / "scene_gt.json", d / "scene_gt_info.json", d / "scene_camera.json"
        gt_json = load_json(gt_path, "scene_gt.json")
        cam_json = load_json(cam_path, "scene_camera.json")
        info_json = load_json(info_path, "scene_gt_info.json") if info_path.is_file() else None
        for data, p in ((gt_json, gt_path), (cam_json, cam_path), (info_json, info_path)):
            if data is not None and not isinstance(data, dict):
                raise InputError("expected an object keyed by im_id", source=p)

        cameras: dict[int, CameraFrame] = {}
        for key, entry in cam_json.items():
            im_id = _int_key(key, "scene_camera.json", cam_path)
            if not isinstance(entry, dict) or "cam_K" not in entry:
                raise InputError(f"image {im_id}: missing cam_K", source=cam_path)
            K = _numbers(entry["cam_K"], 9, f"image {im_id} cam_K", cam_path).reshape(3, 3)
            ds = entry.get("depth_scale")
            depth_scale = None if ds is None else _number(ds, f"image {im_id} depth_scale", cam_path)
            cameras[im_id] = CameraFrame(scene_id, im_id, K, depth_scale)

        gt: dict[int, list[GtInstance]] = {}
        for key, insts in gt_json.items():
            im_id = _int_key(key, "scene_gt.json", gt_path)
            if not isinstance(insts, list):
                raise InputError(f"image {im_id}: expected a list of instances", source=gt_path)
            infos = None
            if info_json is not None:
                infos = info_json.get(key)
                if not isinstance(infos, list) or len(infos) != len(insts):
                    raise InputError(f"image {im_id}: scene_gt_info.json has "
                                     f"{len(infos) if isinstance(infos, list) else 'no'} entries,"
                                     f" scene_gt.json {len(insts)}", source=info_path)
            out = []
            for gt_id, inst in enumerate(insts):
                where = f"image {im_id} instance {gt_id}"
                if not isinstance(inst, dict):
                    raise InputError(f"{where}: expected an object", source=gt_path)
                for k in ("cam_R_m2c", "cam_t_m2c", "obj_id"):
                    if k not in inst:
                        raise InputError(f"{where}: missing key {k!r}", source=gt_path)
                R = _numbers(inst["cam_R_m2c"], 9, f"{where} cam_R_m2c", gt_path).reshape(3, 3)
                problem = rotation_problem(R, GT_ORTHO_TOL)
                if problem:
                    raise InputError(f"{where}: cam_R_m2c is not a rotation matrix ({problem})",
                                     source=gt_path)
                t = _numbers(inst["cam_t_m2c"], 3, f"{where} cam_t_m2c", gt_path)
                visib = None
                if infos is not None:
                    info = infos[gt_id]
                    if not isinstance(info, dict) or "visib_fract" not in info:
                        raise InputError(f"{where}: missing visib_fract", source=info_path)
                    visib = _number(info["visib_fract"], f"{where} visib_fract", info_path)
                    if not 0.0 <= visib <= 1.0:  # it decides which instances --min-visib keeps
                        raise InputError(f"{where}: visib_fract must be in [0, 1], got {visib}",
                                         source=info_path)
                out.append(GtInstance(scene_id, im_id, gt_id,
                                      _obj_id(inst["obj_id"], where, gt_path), R, t, visib))
            gt[im_id] = out
        image_ids = sorted(set(cameras) | set(gt))
        return _Scene(gt=gt, cameras=cameras, image_ids=image_ids)

    def image_ids(self, scene_id: int) -> list[int]:
        """Image ids of a scene (those with a camera or a GT entry), ascending."""
        return list(self._scene(scene_id).image_ids)

    def has_image(self, scene_id: int, im_id: int) -> bool:
        """True when the split has this scene and image."""
        if scene_id not in self._scene_ids:
            return False
        scene = self._scene(scene_id)
        return im_id in scene.cameras or im_id in scene.gt

    def _check_image(self, scene_id: int, im_id: int) -> _Scene:
        scene = self._scene(scene_id)
        if im_id not in scene.cameras and im_id not in scene.gt:
            raise InputError(f"image {im_id} is not in scene {scene_id}",
                             source=self.split_dir / f"{scene_id:06d}")
        return scene

    def gt(self, scene_id: int, im_id: int) -> list[GtInstance]:
        """Ground-truth instances of an image, in scene_gt.json order (index = gt_id)."""
        return list(self._check_image(scene_id, im_id).gt.get(im_id, []))

    def camera(self, scene_id: int, im_id: int) -> CameraFrame:
        """Intrinsics of an image."""
        scene = self._check_image(scene_id, im_id)
        if im_id not in scene.cameras:
            raise InputError(f"image {im_id} has no entry in scene_camera.json",
                             source=self.split_dir / f"{scene_id:06d}" / "scene_camera.json")
        return scene.cameras[im_id]

    def image_path(self, scene_id: int, im_id: int) -> Path | None:
        """The RGB image file, or None when the dataset has no rgb/ images."""
        self._check_image(scene_id, im_id)
        rgb = self.split_dir / f"{scene_id:06d}" / "rgb"
        for ext in _IMAGE_EXTS:
            p = rgb / f"{im_id:06d}{ext}"
            if p.is_file():
                return p
        return None

    def targets(self) -> list[tuple[int, int, int, int]] | None:
        """``(scene_id, im_id, obj_id, inst_count)`` from test_targets_bop19.json, or None."""
        if self._targets is False:
            path = self.root / "test_targets_bop19.json"
            if not path.is_file():
                self._targets = None
            else:
                data = load_json(path, "test_targets_bop19.json")
                if not isinstance(data, list):
                    raise InputError("expected a list of targets", source=path)
                out = []
                for i, e in enumerate(data):
                    try:
                        vals = tuple(int(e[k]) for k in ("scene_id", "im_id", "obj_id", "inst_count"))
                    except (TypeError, KeyError, ValueError):
                        raise InputError(f"target {i}: needs integer scene_id, im_id, obj_id, "
                                         f"inst_count, got {e!r}", source=path) from None
                    out.append(vals)
                self._targets = out
        return None if self._targets is None else list(self._targets)


# ---------------------------------------------------------------------------- PLY models


def load_model_vertices(path: Path) -> np.ndarray:
    """The vertices of a BOP model PLY exactly as stored (mm, (N, 3)), nothing merged."""
    import trimesh

    try:
        raw = trimesh.load(str(path), file_type="ply", force="mesh", process=False)
    except Exception as exc:  # trimesh raises many types for a corrupt file
        raise InputError(f"cannot read PLY model: {exc}", source=path) from None
    pts = np.array(getattr(raw, "vertices", ()), dtype=float).reshape(-1, 3)
    if len(pts) == 0 or not np.all(np.isfinite(pts)):
        raise InputError("PLY model has no vertices or non-finite ones", source=path)
    return pts


def load_model_mesh(path: Path, info: ModelInfo | None = None):
    """Load a BOP model PLY (mm) and check it.

    Raises InputError for an unreadable or empty mesh. Warns (ModelWarning) when it is not
    watertight (the simulator needs a closed solid) or when its size does not fit a BOP
    model in mm: a largest extent under 5 mm, or much smaller than models_info says,
    usually means the file is in metres.
    """
    import trimesh  # heavy import, only when a model is needed

    try:
        mesh = trimesh.load(str(path), file_type="ply", force="mesh", process=True)
    except Exception as exc:  # trimesh raises many types for a corrupt file
        raise InputError(f"cannot read PLY model: {exc}", source=path) from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.vertices) == 0 or len(mesh.faces) == 0:
        raise InputError("PLY model is empty (no vertices or no faces)", source=path)
    if not np.all(np.isfinite(mesh.vertices)):
        raise InputError("PLY model has NaN or infinite vertex coordinates", source=path)
    extent = float(np.max(mesh.extents))
    if extent < 5.0 or (info is not None and extent < 0.1 * float(np.max(info.size_mm))):
        expected = "" if info is None else f" (models_info says {float(np.max(info.size_mm)):.1f} mm)"
        warnings.warn(f"{path}: largest extent is {extent:.4g}{expected}; looks like metres, "
                      f"BOP models are mm", ModelWarning, stacklevel=2)
    elif info is not None and abs(extent - float(np.max(info.size_mm))) > 0.1 * float(np.max(info.size_mm)):
        warnings.warn(f"{path}: largest extent {extent:.1f} mm differs from models_info "
                      f"({float(np.max(info.size_mm)):.1f} mm) by more than 10%",
                      ModelWarning, stacklevel=2)
    if not mesh.is_watertight:
        warnings.warn(f"{path}: mesh is not watertight (the simulator needs a closed solid)",
                      ModelWarning, stacklevel=2)
    return mesh
