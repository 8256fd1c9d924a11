"""The installation as a user meets it: ./grasp-eval from any directory, doctor, setup."""
from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

from conftest import REPO_ROOT

pytestmark = pytest.mark.ros


def _clean_env() -> dict[str, str]:
    """The user's shell: none of the variables tools/env.sh sets, but this session's domain."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "LD_LIBRARY_PATH", "AMENT_PREFIX_PATH", "CMAKE_PREFIX_PATH",
                        "VIRTUAL_ENV", "ROS_AUTOMATIC_DISCOVERY_RANGE",
                        "_ROS_WHEELS_BOOTSTRAP_COMPLETE")}
    env["PATH"] = "/usr/local/bin:/usr/bin:/bin"
    return env


def test_help_lists_subcommands_from_another_directory(tmp_path: Path) -> None:
    out = subprocess.run([str(REPO_ROOT / "grasp-eval"), "--help"], cwd=tmp_path, env=_clean_env(),
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    for command in ("doctor", "run", "demo", "replay", "metrics", "report", "trial", "simulate"):
        assert f"    {command}" in out.stdout


def test_doctor_round_trip_without_sourcing_anything(tmp_path: Path) -> None:
    out = subprocess.run([str(REPO_ROOT / "grasp-eval"), "doctor"], cwd=tmp_path, env=_clean_env(),
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "rmw_fastrtps_cpp" in out.stdout
    assert "discovery range: LOCALHOST" in out.stdout  # set by ./grasp-eval, not by the caller
    assert "round trip: ok" in out.stdout


def test_unknown_command_is_a_clear_error(tmp_path: Path) -> None:
    out = subprocess.run([str(REPO_ROOT / "grasp-eval"), "frobnicate"], cwd=tmp_path,
                         env=_clean_env(), capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert "unknown command 'frobnicate'" in out.stderr


def test_second_setup_is_a_no_op() -> None:
    out = subprocess.run([str(REPO_ROOT / "tools" / "setup.sh")], env=_clean_env(),
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "installing" not in out.stdout and "building" not in out.stdout, out.stdout
    assert "setup: ready" in out.stdout
