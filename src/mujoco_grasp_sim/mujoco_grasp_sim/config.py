"""Parameter files of the simulator (YAML in the package) and their loading.

Every physical number the simulator uses lives in a YAML file next to this module:
``sim.yaml`` (physics options, table, trial timing and success thresholds),
``objects/<dataset>.yaml`` (mass, friction, canonical resting pose per object),
``grippers/<name>.yaml`` (geometry, masses, actuation) and
``reference_grasps/<dataset>.yaml`` (one reference grasp per object and gripper).
"""
from __future__ import annotations

import copy
import dataclasses
import difflib
import functools
import inspect
import os
import types
import typing
from pathlib import Path
from typing import Any

import yaml

from grasp_eval_core.errors import InputError
from grasp_eval_core import study

PACKAGE_DIR = Path(__file__).resolve().parent

GRIPPERS: tuple[str, ...] = study.GRIPPERS
GRIPPER_FILES: dict[str, str] = {"parallel": "franka_hand.yaml",
                                 "underactuated": "underactuated_hand.yaml"}


# libyaml's safe loader where PyYAML has it (the same data, ~10x faster: every node parses
# these files at start), else PyYAML's own.
SAFE_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def load_yaml(path: Path) -> dict[str, Any]:
    """Read a YAML mapping (safe loading); bad files raise InputError naming the file."""
    try:
        with open(path, encoding="utf-8") as fh:
            data = yaml.load(fh, Loader=SAFE_LOADER)
    except FileNotFoundError:
        raise InputError("file not found", source=path) from None
    except yaml.YAMLError as exc:
        line = getattr(getattr(exc, "problem_mark", None), "line", None)
        raise InputError(f"invalid YAML: {exc}", source=path,
                         line=None if line is None else line + 1) from None
    if not isinstance(data, dict):
        raise InputError("expected a mapping at the top level", source=path)
    return data


def deep_update(base: dict[str, Any], override: dict[str, Any] | None) -> dict[str, Any]:
    """Copy of ``base`` with the nested mapping ``override`` merged in."""
    out = copy.deepcopy(base)
    for key, value in (override or {}).items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_update(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def check_gripper(gripper: str) -> str:
    """The gripper name, or InputError listing the known ones."""
    if gripper not in GRIPPERS:
        raise InputError(f"unknown gripper {gripper!r}; known grippers: {', '.join(GRIPPERS)}")
    return gripper


def dataset_file(kind: str, dataset: str) -> Path:
    """``objects/<dataset>.yaml`` or ``reference_grasps/<dataset>.yaml``; InputError if none."""
    path = PACKAGE_DIR / kind / f"{dataset}.yaml"
    if not path.is_file():
        known = sorted(p.stem for p in (PACKAGE_DIR / kind).glob("*.yaml"))
        raise InputError(f"no {kind} parameters for dataset {dataset!r} "
                         f"(known: {', '.join(known) or 'none'})", source=path)
    return path


def find_repo_root(start: Path | None = None) -> Path | None:
    """The checkout's root (the folder holding ``grasp-eval`` and ``src/``), if any."""
    here = (start or PACKAGE_DIR).resolve()
    for folder in (here, *here.parents):
        if (folder / "src").is_dir() and ((folder / "grasp-eval").exists()
                                          or (folder / ".git").exists()):
            return folder
    return None


def cache_dir(explicit: Path | str | None = None) -> Path:
    """Cache folder: argument, else $GRASP_EVAL_CACHE, else <repo root>/.cache."""
    if explicit is not None:
        return Path(explicit)
    env = os.environ.get("GRASP_EVAL_CACHE")
    if env:
        return Path(env)
    root = find_repo_root()
    if root is not None:
        return root / ".cache"
    return Path.home() / ".cache" / "grasp_eval"


# --- typed configuration ----------------------------------------------------------------
# Every key of sim.yaml and of the gripper YAMLs is a required field of a frozen dataclass
# below: the YAML is the one source of every value (no defaults in code). An unknown or a
# missing key, in the file or in an override merged into it, is an InputError naming the
# file (or the override) and the dotted key.

def _did_you_mean(key: Any, known: Any) -> str:
    close = difflib.get_close_matches(str(key), list(known), n=1)
    return f" (did you mean {close[0]}?)" if close else ""


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _convert(tp: Any, value: Any, key: str, where: Any) -> Any:
    """``value`` checked against the field type ``tp`` (lists become tuples)."""
    if dataclasses.is_dataclass(tp):
        return value  # handled by the caller (nested section)
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):  # ``X | None``: null means "not given"
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        return None if value is None else _convert(args[0], value, key, where)
    if tp is dict or origin is dict:  # a free-form mapping (e.g. CoACD's keyword arguments)
        if not isinstance(value, dict):
            raise InputError(f"{key}: expected a mapping, got {type(value).__name__}", source=where)
        return copy.deepcopy(value)
    if origin is tuple:
        (item, _) = typing.get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise InputError(f"{key}: expected a list, got {type(value).__name__}", source=where)
        return tuple(_convert(item, v, f"{key}[{k}]", where) for k, v in enumerate(value))
    ok = {float: _is_number, int: lambda v: isinstance(v, int) and not isinstance(v, bool),
          bool: lambda v: isinstance(v, bool), str: lambda v: isinstance(v, str)}[tp](value)
    if not ok:
        raise InputError(f"{key}: expected {tp.__name__}, got {value!r}", source=where)
    return value


def _in_override(override: Any, path: tuple[str, ...]) -> bool:
    for part in path:
        if not isinstance(override, dict) or part not in override:
            return False
        override = override[part]
    return True


def build_typed(cls: type, data: Any, source: Path | str, override: dict[str, Any] | None = None,
                override_source: str = "override", _path: tuple[str, ...] = ()) -> Any:
    """Frozen dataclass ``cls`` from the merged mapping ``data`` (every key required, no
    unknown key); errors name ``source``, or ``override_source`` for a key of the override."""
    name = Path(source).name
    dotted = ".".join(_path)

    def where(path: tuple[str, ...]) -> str:
        return (f"{override_source} (override of {name})"
                if override is not None and _in_override(override, path) else str(source))

    if not isinstance(data, dict):
        raise InputError(f"{dotted or 'top level'}: expected a mapping, got "
                         f"{type(data).__name__}", source=where(_path))
    hints = typing.get_type_hints(cls)
    fields = [f.name for f in dataclasses.fields(cls)]
    for key in data:
        if key not in fields:
            raise InputError(f"unknown key {'.'.join((*_path, str(key)))}{_did_you_mean(key, fields)}",
                             source=where((*_path, str(key))))
    values = {}
    for key in fields:
        full = ".".join((*_path, key))
        if key not in data:
            raise InputError(f"{full}: missing", source=str(source))
        tp = hints[key]
        if dataclasses.is_dataclass(tp):
            values[key] = build_typed(tp, data[key], source, override, override_source,
                                      (*_path, key))
        else:
            values[key] = _convert(tp, data[key], full, where((*_path, key)))
    return cls(**values)


Vec = tuple[float, ...]


@dataclasses.dataclass(frozen=True)
class Physics:
    timestep: float
    integrator: str
    cone: str
    impratio: float
    noslip_iterations: int
    iterations: int
    ls_iterations: int
    gravity: Vec


@dataclasses.dataclass(frozen=True)
class Table:
    friction: Vec


@dataclasses.dataclass(frozen=True)
class HandBase:
    weld_solref: Vec


@dataclasses.dataclass(frozen=True)
class TrialSettings:
    stage0_clearance_m: float
    stage0_settle_s: float
    stage1_to_pregrasp_s: float
    stage1_to_grasp_s: float
    stage2_close_s: float
    stage3_lift_s: float
    hold_s: float
    hold_settled_window_s: float
    hold_settled_motion_m: float
    hold_settled_turn_deg: float
    success_tolerance_m: float


@dataclasses.dataclass(frozen=True)
class SimConfig:
    """sim.yaml."""
    physics: Physics
    table: Table
    hand_base: HandBase
    trial: TrialSettings


def sim_config(override: dict[str, Any] | None = None,
               override_source: str = "override") -> SimConfig:
    """Physics and trial settings (sim.yaml), optionally overridden (e.g. a timestep)."""
    path = PACKAGE_DIR / "sim.yaml"
    return build_typed(SimConfig, deep_update(load_yaml(path), override), path, override,
                       override_source)


@dataclasses.dataclass(frozen=True)
class ApproachCollision:
    """A hand's approach-collision rule (grippers/*.yaml, approach_collision): the
    thresholds that label a trial's Stage I a collision, and whether that ends the trial."""
    object_shift_m: float
    object_turn_deg: float
    push_force_n: float
    is_failure: bool


@dataclasses.dataclass(frozen=True)
class Box:
    half_size: Vec
    pos: Vec


@dataclasses.dataclass(frozen=True)
class Pad:
    half_size: Vec
    pos: Vec
    friction: Vec


@dataclasses.dataclass(frozen=True)
class FrankaHandBody:
    mass_kg: float
    housing: Box
    rgba: Vec


@dataclasses.dataclass(frozen=True)
class FrankaFinger:
    mass_kg: float
    joint_z: float
    travel_m: float
    block: Box
    pad: Pad
    damping: float
    armature: float
    rgba: Vec


@dataclasses.dataclass(frozen=True)
class FrankaActuator:
    kp: float
    kv: float
    force_limit_n: float
    open_command: float


@dataclasses.dataclass(frozen=True)
class FrankaHand:
    """grippers/franka_hand.yaml (the parallel gripper)."""
    name: str
    hand: FrankaHandBody
    finger: FrankaFinger
    actuator: FrankaActuator
    tcp_offset_m: float
    approach_collision: ApproachCollision


@dataclasses.dataclass(frozen=True)
class Palm:
    mass_kg: float
    half_size: Vec
    pos: Vec
    rgba: Vec


@dataclasses.dataclass(frozen=True)
class Phalanx:
    length_m: float
    mass_kg: float
    range_deg: Vec
    pulley_radius_m: float
    stiffness_nm_rad: float
    springref_deg: float


@dataclasses.dataclass(frozen=True)
class Fingers:
    base_z: float
    base_y: float
    thumb_pulley_scale: float
    pair_x: float
    link_half_width: float
    link_half_thickness: float
    proximal: Phalanx
    distal: Phalanx
    damping: float
    armature: float
    pad_friction: Vec
    rgba: Vec


@dataclasses.dataclass(frozen=True)
class TendonActuator:
    max_tendon_force_n: float


@dataclasses.dataclass(frozen=True)
class UnderactuatedHand:
    """grippers/underactuated_hand.yaml."""
    name: str
    palm: Palm
    fingers: Fingers
    actuator: TendonActuator
    tcp_offset_m: float
    approach_collision: ApproachCollision


GRIPPER_TYPES: dict[str, type] = {"parallel": FrankaHand, "underactuated": UnderactuatedHand}


def gripper_params(gripper: str, override: dict[str, Any] | None = None,
                   override_source: str = "gripper override") -> FrankaHand | UnderactuatedHand:
    """Parameters of one gripper (grippers/<file>.yaml), optionally overridden."""
    check_gripper(gripper)
    path = PACKAGE_DIR / "grippers" / GRIPPER_FILES[gripper]
    return build_typed(GRIPPER_TYPES[gripper], deep_update(load_yaml(path), override), path,
                       override, override_source)


@dataclasses.dataclass(frozen=True)
class ObjectParams:
    """Physical parameters of one object: object_defaults.yaml (the one source of every
    default), then the dataset's objects/<dataset>.yaml ``defaults`` and the object's entry,
    then any override. ``None`` means "from the mesh": mass from the density, name
    obj_NNNNNN, canonical pose the mesh's most stable resting pose."""
    name: str | None
    mass_kg: float | None
    density_kg_m3: float
    friction: Vec
    canonical_rpy_deg: Vec | None
    priority: int
    condim: int
    convex_hull_within_mm: float
    coacd: dict[str, Any]  # CoACD settings (part of the convex-parts cache key)


OBJECT_DEFAULTS_FILE = PACKAGE_DIR / "object_defaults.yaml"
# Keys an object entry (or ``defaults``) of objects/<dataset>.yaml may have; ``coacd`` is a
# dataset-level section there (it replaces the default settings as a whole).
OBJECT_KEYS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(ObjectParams)
                                     if f.name != "coacd")


def object_defaults() -> dict[str, Any]:
    """object_defaults.yaml: every key of ObjectParams, each with its default."""
    data = load_yaml(OBJECT_DEFAULTS_FILE)
    build_typed(ObjectParams, data, OBJECT_DEFAULTS_FILE)  # complete and well-typed itself
    check_keys(data["coacd"], coacd_keys(), "coacd", OBJECT_DEFAULTS_FILE)
    return data


def object_params_typed(merged: dict[str, Any], source: Path | str, what: str) -> ObjectParams:
    """ObjectParams from a merged mapping; errors name ``source`` and ``what``."""
    try:
        return build_typed(ObjectParams, merged, source)
    except InputError as exc:
        raise InputError(f"{what}: {exc.problem}", source=exc.source or source) from None


@functools.lru_cache(maxsize=1)
def coacd_keys() -> tuple[str, ...]:
    """The settings a ``coacd`` section may have: coacd.run_coacd's keyword arguments (asked
    of the installed CoACD, so a misspelt setting is caught before any decomposition)."""
    import coacd

    return tuple(p for p in inspect.signature(coacd.run_coacd).parameters if p != "mesh")


# Keys a reference grasp of reference_grasps/<dataset>.yaml may have (checked for keys).
GRASP_KEYS: tuple[str, ...] = ("tcp_mm", "approach", "closing", "standoff_mm", "lift_mm",
                               "close", "tcp_offset_m", "calibrated_offset_mm")
GRASP_REQUIRED_KEYS: tuple[str, ...] = GRASP_KEYS[:5]  # the others: the gripper's, or none


def check_keys(entry: Any, allowed: tuple[str, ...], what: str, source: Path | str) -> None:
    """InputError naming ``source``, ``what`` (e.g. "object 5") and the first unknown key."""
    if not isinstance(entry, dict):
        raise InputError(f"{what}: expected a mapping, got {type(entry).__name__}", source=source)
    for key in entry:
        if key not in allowed:
            raise InputError(f"{what}: unknown key {key}{_did_you_mean(key, allowed)}", source=source)
