"""MuJoCo grasp trials: object models, the Franka Hand and an underactuated hand, reference grasps, the four-stage open-loop policy and the simulator node."""

import os as _os

# MuJoCo picks its OpenGL backend when it is first imported. On a machine without a display
# (servers, CI, containers) the only working one is EGL, so make it the default there before
# any of our modules imports mujoco. An explicit MUJOCO_GL always wins.
if "MUJOCO_GL" not in _os.environ and not _os.environ.get("DISPLAY"):
    _os.environ["MUJOCO_GL"] = "egl"
