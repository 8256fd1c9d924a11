"""MuJoCo grasp trials: object models, the Franka Hand and an underactuated hand, reference grasps, the four-stage open-loop policy and the simulator node."""

import ctypes.util as _ctypes_util
import os as _os

# MuJoCo picks its OpenGL backend when it is first imported. On a machine without a display
# (servers, CI, containers) the only working one is EGL, so make it the default there before
# any of our modules imports mujoco. An explicit MUJOCO_GL always wins -- unless its library
# is missing: then `import mujoco` itself would fail deep inside PyOpenGL, so rendering is
# switched off instead (simulation needs no GL) and render.py says why.
_gl = _os.environ.get("MUJOCO_GL", "").lower().strip()
if not _gl and not _os.environ.get("DISPLAY"):
    _gl = "egl"
_lib = {"egl": "EGL", "osmesa": "OSMesa"}.get(_gl)
if _lib and _ctypes_util.find_library(_lib) is None:
    _os.environ["GRASP_EVAL_GL_MISSING"] = f"MUJOCO_GL={_gl} but lib{_lib} is not installed"
    _gl = "disable"
if _gl:
    _os.environ["MUJOCO_GL"] = _gl
