"""Parameter files of the simulator (YAML in the package) and their loading.

Every physical number the simulator uses lives in a YAML file next to this module:
``sim.yaml`` (physics options, table, trial timing and success thresholds),
``objects/<dataset>.yaml`` (mass, friction, canonical resting pose per object),
``grippers/<name>.yaml`` (geometry, masses, actuation) and
``reference_grasps/<dataset>.yaml`` (one reference grasp per object and gripper).
"""
from __future__ import annotations

import copy
import os
from pathlib import Path
from typing import Any

import yaml

from pose_estimate_bridge.errors import InputError

PACKAGE_DIR = Path(__file__).resolve().parent

GRIPPERS: tuple[str, ...] = ("parallel", "underactuated")
GRIPPER_FILES: dict[str, str] = {"parallel": "franka_hand.yaml",
                                 "underactuated": "underactuated_hand.yaml"}


def load_yaml(path: Path) -> dict[str, Any]:
    """Read a YAML mapping (safe_load); bad files raise InputError naming the file."""
    try:
        with open(path, encoding="utf-8") as fh:
            data = yaml.safe_load(fh)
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


def sim_config(override: dict[str, Any] | None = None) -> dict[str, Any]:
    """Physics and trial settings (sim.yaml), optionally overridden (e.g. a timestep)."""
    return deep_update(load_yaml(PACKAGE_DIR / "sim.yaml"), override)


def check_gripper(gripper: str) -> str:
    """The gripper name, or InputError listing the known ones."""
    if gripper not in GRIPPERS:
        raise InputError(f"unknown gripper {gripper!r}; known grippers: {', '.join(GRIPPERS)}")
    return gripper


def gripper_params(gripper: str, override: dict[str, Any] | None = None) -> dict[str, Any]:
    """Parameters of one gripper (grippers/<file>.yaml)."""
    check_gripper(gripper)
    return deep_update(load_yaml(PACKAGE_DIR / "grippers" / GRIPPER_FILES[gripper]), override)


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
