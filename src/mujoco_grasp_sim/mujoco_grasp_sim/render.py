"""PNG frames of a trial's stages with MuJoCo's offscreen Renderer (MUJOCO_GL=egl).

Without a GPU, Mesa's software EGL renders ~40 ms per 640x480 frame. When no GL context
can be made, ``GLUnavailable`` says so in one line.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np


class GLUnavailable(RuntimeError):
    """No OpenGL context for offscreen rendering."""


def make_renderer(model: Any, width: int = 640, height: int = 480) -> Any:
    """An offscreen mujoco.Renderer; GLUnavailable if EGL (or the chosen MUJOCO_GL) fails."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    if os.environ.get("GRASP_EVAL_GL_MISSING"):
        raise GLUnavailable(f"offscreen rendering unavailable: {os.environ['GRASP_EVAL_GL_MISSING']}")
    try:
        import mujoco

        return mujoco.Renderer(model, height=height, width=width)
    except Exception as exc:  # GL errors come as several exception types
        raise GLUnavailable(f"offscreen rendering unavailable (MUJOCO_GL="
                            f"{os.environ.get('MUJOCO_GL')}): {exc}") from None


def write_png(path: Path, rgb: np.ndarray) -> None:
    """Write an RGB uint8 image (matplotlib's PNG writer: no extra dependency)."""
    import matplotlib.image

    matplotlib.image.imsave(path, rgb)


class StageRenderer:
    """A TrialRunner stage hook that writes one PNG per stage into ``out_dir``."""

    def __init__(self, out_dir: Path, width: int = 640, height: int = 480,
                 distance: float = 0.75, azimuth: float = 135.0, elevation: float = -25.0) -> None:
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.size = (width, height)
        self.view = (distance, azimuth, elevation)
        self.renderer: Any = None
        self.files: list[Path] = []

    def __call__(self, stage: str, model: Any, data: Any) -> None:
        import mujoco

        if self.renderer is None:
            self.renderer = make_renderer(model, *self.size)
        cam = mujoco.MjvCamera()
        cam.distance, cam.azimuth, cam.elevation = self.view
        cam.lookat[:] = data.xipos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "object")]
        self.renderer.update_scene(data, camera=cam)
        path = self.out_dir / f"{len(self.files):02d}_{stage}.png"
        write_png(path, self.renderer.render())
        self.files.append(path)

    def close(self) -> None:
        if self.renderer is not None:
            self.renderer.close()
