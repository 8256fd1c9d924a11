"""A fingerprint of everything a trial's outcome depends on in this package.

Shipped results that were simulated (the leaderboard's reference file) and cached results
(grasp margins) record it; when it no longer matches, they are stale. It covers the
simulator's parameters (sim.yaml, object parameters), the hands, the hand-made reference
grasps and the trial code. It is insensitive to what cannot change an outcome: YAML is
hashed as parsed data (comments and layout do not count) and Python as its syntax tree
without docstrings (comments, blank lines and docstrings do not count).
"""
from __future__ import annotations

import ast
import hashlib
import json
from pathlib import Path

import yaml

from .config import SAFE_LOADER

PACKAGE_DIR = Path(__file__).resolve().parent
# The modules that build a trial's model and run its stages.
TRIAL_CODE = ("trial.py", "scene.py", "grippers.py", "objects.py", "plan.py", "config.py")
# Parameter files: the simulator, object defaults and parameters, hands, reference grasps.
PARAMETERS = ("sim.yaml", "object_defaults.yaml", "objects/*.yaml", "grippers/*.yaml",
              "reference_grasps/*.yaml")


def _code(path: Path) -> str:
    tree = ast.parse(path.read_text(), filename=str(path))
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if (isinstance(node, (ast.Module, ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef))
                and body and isinstance(body[0], ast.Expr)
                and isinstance(body[0].value, ast.Constant) and isinstance(body[0].value.value, str)):
            node.body = body[1:] or [ast.Pass()]
    return ast.dump(tree, include_attributes=False)


def _data(path: Path) -> str:
    return json.dumps(yaml.load(path.read_text(), Loader=SAFE_LOADER), sort_keys=True, default=str)


def fingerprint_parts(root: Path = PACKAGE_DIR) -> dict[str, str]:
    """Relative path -> sha256 of its normalised content, for every file the fingerprint covers."""
    parts: dict[str, str] = {}
    for name in TRIAL_CODE:
        parts[name] = hashlib.sha256(_code(root / name).encode()).hexdigest()
    for pattern in PARAMETERS:
        for path in sorted(root.glob(pattern)):
            parts[str(path.relative_to(root))] = hashlib.sha256(_data(path).encode()).hexdigest()
    return parts


def simulation_fingerprint(root: Path = PACKAGE_DIR) -> str:
    """One sha256 (hex, 16 characters) over :func:`fingerprint_parts`."""
    text = json.dumps(fingerprint_parts(root), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]
