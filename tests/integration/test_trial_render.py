"""`./grasp-eval trial --render DIR`: PNG frames of the stages where OpenGL (EGL) works, and
a clear one-line notice where it does not."""
from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

from conftest import REPO_ROOT
from grasp_eval_core.demo_dataset import make_demo_dataset

POSE = "1 0 0 0 1 0 0 0 1 0 0 800"


def _trial(tmp_path: Path, **env: str) -> subprocess.CompletedProcess:
    ds = make_demo_dataset(tmp_path / "data", seed=0, n_scenes=1, images_per_scene=1)
    return subprocess.run([str(REPO_ROOT / "grasp-eval"), "trial", "--dataset", str(ds), "--obj-id", "3",
                           "--gripper", "parallel", "--gt", POSE, "--est", POSE,
                           "--render", str(tmp_path / "frames")],
                          capture_output=True, text=True, timeout=300, env={**os.environ, **env})


def test_render_writes_a_frame_per_stage(tmp_path: Path) -> None:
    out = _trial(tmp_path)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["success"] is True
    frames = sorted(p.name for p in (tmp_path / "frames").glob("*.png"))
    assert [f.split("_", 1)[1] for f in frames] == ["stage0.png", "pregrasp.png", "stage1.png",
                                                     "stage2.png", "stage3.png", "hold.png"]
    assert all((tmp_path / "frames" / f).stat().st_size > 10_000 for f in frames)  # real images


def test_without_gl_the_trial_still_runs_and_says_why(tmp_path: Path) -> None:
    out = _trial(tmp_path, MUJOCO_GL="osmesa", PYOPENGL_PLATFORM="osmesa")  # not installed here
    assert json.loads(out.stdout)["success"] is True
    assert "Traceback" not in out.stderr
    if not list((tmp_path / "frames").glob("*.png")):
        assert "render" in out.stderr.lower() and len(out.stderr.strip().splitlines()) <= 3
