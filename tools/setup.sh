#!/usr/bin/env bash
# Set up a grasp_eval checkout: .venv with pinned dependencies, the interface packages built
# with colcon in ros2_ws/, the project packages installed in editable mode.
# Idempotent: when nothing changed since the last run it only checks stamps (well under 10 s).
# Writes nothing outside the checkout except pip's download cache.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"

die() { echo "setup: $*" >&2; exit 1; }

# --- prerequisites: one line each, never a CMake traceback -------------------------------
PY="${GRASP_EVAL_PYTHON:-python3.11}"
command -v "$PY" >/dev/null 2>&1 || die "needs Python 3.11 ('$PY' not found; install python3.11 or set GRASP_EVAL_PYTHON)"
"$PY" -c 'import sys; assert sys.version_info[:2] == (3, 11)' 2>/dev/null \
  || die "needs Python 3.11 (the ROS 2 Jazzy wheels are cp311); '$PY' is $("$PY" -V 2>&1)"
"$PY" -c 'import venv, ensurepip' 2>/dev/null || die "Python 3.11 lacks venv/ensurepip (Debian: apt-get install python3.11-venv)"
command -v cmake >/dev/null 2>&1 || die "needs cmake >= 3.21 (not found; Debian: apt-get install cmake)"
cmake_ver="$(cmake --version | head -n1 | awk '{print $3}')"
"$PY" - "$cmake_ver" <<'PYEOF' || die "needs cmake >= 3.21, found $cmake_ver"
import sys
v = tuple(int(x) for x in sys.argv[1].split(".")[:2])
sys.exit(0 if v >= (3, 21) else 1)
PYEOF
command -v "${CC:-cc}" >/dev/null 2>&1 || die "needs a C compiler ('${CC:-cc}' not found; Debian: apt-get install build-essential)"
command -v "${CXX:-c++}" >/dev/null 2>&1 || die "needs a C++ compiler ('${CXX:-c++}' not found; Debian: apt-get install g++)"
command -v make >/dev/null 2>&1 || die "needs make"

STAMPS="$ROOT/.venv/.grasp_eval"
hash_of() { cat "$@" 2>/dev/null | sha256sum | cut -d' ' -f1; }

# --- 1. virtual environment with pinned dependencies --------------------------------------
dep_hash="$(hash_of requirements.in constraints.txt tools/setup.sh src/*/pyproject.toml)"
if [[ ! -x .venv/bin/python || "$(cat "$STAMPS/deps" 2>/dev/null)" != "$dep_hash" ]]; then
  echo "setup: installing Python dependencies into .venv (pinned by constraints.txt)"
  [[ -x .venv/bin/python ]] || "$PY" -m venv .venv
  .venv/bin/python -m pip install -q --upgrade pip==23.2.1 >/dev/null 2>&1 || true
  .venv/bin/python -m pip install -q -c constraints.txt -r requirements.in
  .venv/bin/python -m pip install -q --no-deps --no-build-isolation \
    -e src/grasp_eval_core -e src/grasp_eval_ros -e src/pose_estimate_bridge -e src/metrics_node -e src/mujoco_grasp_sim -e src/grasp_eval
  mkdir -p "$STAMPS" && echo "$dep_hash" > "$STAMPS/deps"
  rm -f "$STAMPS/msgs"   # a new venv needs the messages rebuilt against it
fi

# --- 2. interface packages (colcon, merged install space in ros2_ws/install) ---------------
msg_hash="$(hash_of src/grasp_eval_msgs/CMakeLists.txt src/grasp_eval_msgs/package.xml src/grasp_eval_msgs/msg/* \
                    src/tf2_msgs/CMakeLists.txt src/tf2_msgs/package.xml src/tf2_msgs/msg/* tools/cmake/*)"
if [[ ! -d ros2_ws/install || "$(cat "$STAMPS/msgs" 2>/dev/null)" != "$msg_hash" ]]; then
  echo "setup: building grasp_eval_msgs and tf2_msgs with colcon in ros2_ws/"
  # shellcheck source=env.sh
  source "$ROOT/tools/env.sh"
  mkdir -p ros2_ws/log
  (
    cd ros2_ws
    colcon --log-base log build --merge-install \
      --base-paths ../src/grasp_eval_msgs ../src/tf2_msgs \
      --build-base build --install-base install \
      --event-handlers console_direct- console_cohesion- summary- status- \
      --cmake-args -DCMAKE_PROJECT_INCLUDE="$ROOT/tools/cmake/fix_wheel_includes.cmake" \
        -DPython3_EXECUTABLE="$ROOT/.venv/bin/python" -DBUILD_TESTING=OFF \
        -Wno-dev --no-warn-unused-cli \
      > log/last_build.txt 2>&1 || { tail -n 40 log/last_build.txt >&2; die "colcon build failed (full log: ros2_ws/log/last_build.txt)"; }
  )
  echo "$msg_hash" > "$STAMPS/msgs"
fi
# --- 3. the metric kernels, compiled once (numba, cached in .cache/numba) -------------------
# The stamp lives in the numba cache itself: removing .cache removes it too.
# shellcheck source=env.sh
source "$ROOT/tools/env.sh"
kernel_hash="$(hash_of src/metrics_node/metrics_node/kernels.py src/metrics_node/metrics_node/pose_error.py)$(cat "$STAMPS/deps")"
if [[ "$(cat "$NUMBA_CACHE_DIR/.grasp_eval_kernels" 2>/dev/null)" != "$kernel_hash" ]]; then
  echo "setup: compiling the metric kernels (numba), once"
  .venv/bin/python -m metrics_node.warmup || die "compiling the metric kernels failed"
  mkdir -p "$NUMBA_CACHE_DIR" && echo "$kernel_hash" > "$NUMBA_CACHE_DIR/.grasp_eval_kernels"
fi
echo "setup: ready ($(cd "$ROOT" && ./grasp-eval --version 2>/dev/null || echo grasp-eval))"
