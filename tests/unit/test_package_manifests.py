"""Each package.xml declares exactly what its Python code imports, both ways.

A remote simulator worker installs mujoco_grasp_sim and what its manifest names; a missing
entry breaks it there, an extra one installs a package it never uses (the bridge, once).
Third-party modules map to the keys below (the PyPI packages pinned in constraints.txt).
"""
from __future__ import annotations

import ast
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[2] / "src"

# import name -> manifest key, for everything that is neither stdlib nor a package in src/
THIRD_PARTY_KEYS = {
    "numpy": "python3-numpy", "scipy": "python3-scipy", "trimesh": "python3-trimesh",
    "numba": "python3-numba", "yaml": "python3-yaml", "matplotlib": "python3-matplotlib",
    "PIL": "python3-pil", "mujoco": "python3-mujoco", "coacd": "python3-coacd",
    "mcap": "python3-mcap", "rosbags": "python3-rosbags", "foxglove": "python3-foxglove-sdk",
    "rclpy": "rclpy", "rcl_interfaces": "rcl_interfaces", "ament_index_python": "ament_index_python",
    "builtin_interfaces": "builtin_interfaces", "geometry_msgs": "geometry_msgs",
    "std_msgs": "std_msgs", "sensor_msgs": "sensor_msgs",
    "visualization_msgs": "visualization_msgs", "tf2_msgs": "tf2_msgs",
}
DEPEND_TAGS = ("depend", "exec_depend", "build_export_depend")


def _python_packages() -> list[Path]:
    return sorted(p for p in SRC.iterdir()
                  if (p / "package.xml").is_file() and (p / p.name / "__init__.py").is_file())


def _project_packages() -> set[str]:
    return {p.name for p in SRC.iterdir() if (p / "package.xml").is_file()}


def imported_keys(pkg: Path) -> dict[str, str]:
    """Manifest key -> one file that needs it, over every import in the package's code."""
    project = _project_packages()
    out: dict[str, str] = {}
    for f in sorted((pkg / pkg.name).rglob("*.py")):
        for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"), filename=str(f))):
            if isinstance(node, ast.Import):
                tops = [a.name.split(".")[0] for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                tops = [node.module.split(".")[0]]
            else:
                continue
            for top in tops:
                if top in sys.stdlib_module_names or top in ("__future__", pkg.name):
                    continue
                if top in project:
                    key = top
                elif top in THIRD_PARTY_KEYS:
                    key = THIRD_PARTY_KEYS[top]
                else:
                    raise AssertionError(f"{f.relative_to(pkg.parent)}:{node.lineno}: import of "
                                         f"{top!r}, which has no manifest key here (add it to "
                                         "THIRD_PARTY_KEYS)")
                out.setdefault(key, str(f.relative_to(pkg.parent)))
    return out


def declared_keys(pkg: Path) -> set[str]:
    root = ET.parse(pkg / "package.xml").getroot()
    return {e.text.strip() for tag in DEPEND_TAGS for e in root.iter(tag) if e.text}


@pytest.mark.parametrize("pkg", _python_packages(), ids=lambda p: p.name)
def test_manifest_declares_exactly_the_imports(pkg: Path) -> None:
    imported, declared = imported_keys(pkg), declared_keys(pkg)
    missing = {k: f for k, f in imported.items() if k not in declared}
    unused = declared - set(imported)
    assert not missing, f"{pkg.name}/package.xml lacks (imported by): {missing}"
    assert not unused, f"{pkg.name}/package.xml declares what its code never imports: {sorted(unused)}"


def test_simulator_and_metrics_do_not_import_the_bridge() -> None:
    for name in ("mujoco_grasp_sim", "metrics_node"):
        assert "pose_estimate_bridge" not in imported_keys(SRC / name), name


def test_an_unlisted_import_is_named(tmp_path: Path) -> None:
    pkg = tmp_path / "demo_pkg"
    (pkg / "demo_pkg").mkdir(parents=True)
    (pkg / "demo_pkg" / "__init__.py").write_text("import numpy\nimport not_a_known_module\n")
    with pytest.raises(AssertionError, match="not_a_known_module"):
        imported_keys(pkg)
