# Environment of a grasp_eval checkout: sourced by ./grasp-eval, the Makefile and tools/setup.sh.
# Users never source it by hand. Sets paths relative to this checkout only.
GRASP_EVAL_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export GRASP_EVAL_ROOT
_ge_venv="$GRASP_EVAL_ROOT/.venv"
_ge_install="$GRASP_EVAL_ROOT/ros2_ws/install"
_ge_pyver="python3.11"

export VIRTUAL_ENV="$_ge_venv"
export PATH="$_ge_venv/bin:$PATH"
# The interface packages built by colcon (merged install space) and the venv that holds the
# ROS 2 wheels: rclpy finds message packages through AMENT_PREFIX_PATH, their C type support
# through LD_LIBRARY_PATH and their Python modules through PYTHONPATH.
export AMENT_PREFIX_PATH="$_ge_install:$_ge_venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export CMAKE_PREFIX_PATH="$_ge_install:$_ge_venv${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
export PYTHONPATH="$_ge_install/lib/$_ge_pyver/site-packages${PYTHONPATH:+:$PYTHONPATH}"
# The wheels' own libraries: ros_wheels_bootstrapper would otherwise re-exec every Python
# process to add them; setting them here once is explicit and saves that re-exec.
_ge_libs="$_ge_install/lib:$_ge_venv/lib"
for _ge_d in "$_ge_venv/lib/$_ge_pyver/site-packages"/ros_*.libs; do
  [[ -d "$_ge_d" ]] && _ge_libs="$_ge_libs:$_ge_d"
done
export LD_LIBRARY_PATH="$_ge_libs${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
export _ROS_WHEELS_BOOTSTRAP_COMPLETE=1
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
# ROS traffic stays on this machine unless the user explicitly asks for more.
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
# Software EGL for MuJoCo's offscreen renderer (no GPU needed).
export MUJOCO_GL="${MUJOCO_GL:-egl}"
export PYOPENGL_PLATFORM="${PYOPENGL_PLATFORM:-egl}"
# Caches (coacd decompositions, demo data) stay inside the checkout.
export GRASP_EVAL_CACHE="${GRASP_EVAL_CACHE:-$GRASP_EVAL_ROOT/.cache}"
export ROS_LOG_DIR="${ROS_LOG_DIR:-$GRASP_EVAL_CACHE/ros_log}"
# numba (metrics kernels) compiles once and keeps the machine code here.
export NUMBA_CACHE_DIR="${NUMBA_CACHE_DIR:-$GRASP_EVAL_CACHE/numba}"
export MPLCONFIGDIR="${MPLCONFIGDIR:-$GRASP_EVAL_CACHE/matplotlib}"
# Mesa (software EGL for MuJoCo rendering) caches compiled shaders; keep them in the checkout too.
export MESA_SHADER_CACHE_DIR="${MESA_SHADER_CACHE_DIR:-$GRASP_EVAL_CACHE/mesa_shader_cache}"
unset _ge_venv _ge_install _ge_pyver _ge_libs _ge_d
