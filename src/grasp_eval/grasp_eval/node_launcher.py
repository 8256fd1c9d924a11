"""A fork server for the graph's nodes: the heavy imports once per run, not once per node.

Each node of a run is a Python process whose imports (numpy, scipy, rclpy, MuJoCo, trimesh,
numba, the messages) cost 1.1-1.7 CPU-s, most of a tiny run's start-up on two cores. The
launcher imports the nodes' modules once, before any ROS context or thread exists, then
forks a child per node on request; the child sets itself up as `subprocess.Popen` would
have (own session, stdin from /dev/null, stdout and stderr to its log, the given
environment and directory, SIGTERM when its parent dies) and calls the module's `main()`
with the node's arguments in `sys.argv`. Everything a node does after that (rclpy.init, DDS,
its threads) happens in the child only.

The client side (`NodeLauncher`, used by `graph.Graph`) hands out `LaunchedProcess`
objects with the part of the `Popen` interface the graph uses; the launcher reports each
child's exit status, in Popen's convention (negative: killed by that signal). If the
launcher is gone, `spawn` raises `LauncherGone` and the graph starts the node with
`subprocess.Popen` instead.

Protocol: one JSON object per line. Requests on the launcher's stdin
(``{"module", "args", "env", "cwd", "log"}``); on its stdout the reply to each request
(``{"pid": N}`` or ``{"error": "..."}``) and, whenever a child ends, ``{"exit": pid,
"code": C}``. The launcher ends at the end of its stdin; its children then get SIGTERM.
"""
from __future__ import annotations

import ctypes
import importlib
import json
import os
import select
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable

# The graph's own node modules (run_graph.py); a module not listed is imported in its child.
PRELOAD = ("mujoco_grasp_sim.node", "metrics_node.node", "pose_estimate_bridge.node",
           "grasp_eval.recorder",
           # what they import when they start (measured: the modules a child added)
           "rclpy.executors", "rclpy.signals", "grasp_eval_ros.readiness",
           "rosidl_generator_py.generate_py_impl", "rosbags.rosbag2", "rosbags.typesys",
           "metrics_node.tables", "metrics_node.leaderboard", "metrics_node.tolerance",
           "sensor_msgs.msg", "visualization_msgs.msg", "tf2_msgs.msg", "coacd")
PR_SET_PDEATHSIG = 1


class LauncherGone(RuntimeError):
    """The launcher process has ended (or never started): start nodes without it."""


def set_parent_death_signal(parent_pid: int, sig: int = signal.SIGTERM) -> None:
    """Have the kernel send `sig` to this process when its parent dies (Linux); if the parent
    is gone already, send it now."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, sig)
    except (OSError, AttributeError):
        return  # not Linux: the graph still stops its nodes in order
    if os.getppid() != parent_pid:
        os.kill(os.getpid(), sig)


# --------------------------------------------------------------------------- the server

class _TracerForkHooks:
    """rclpy's wheels load LTTng-UST (ros2_tracing), whose two listener threads run from the
    import of rclpy on. A fork must be bracketed by its hooks, as its fork wrapper library
    does: before, it takes its locks (no listener is halfway through one in the child);
    after, it restores them, and the child starts listeners of its own."""

    def __init__(self) -> None:
        self._ust = None
        try:
            maps = Path("/proc/self/maps").read_text().split("\n")
        except OSError:
            return
        paths = {line.split()[-1] for line in maps if "/liblttng-ust-" in line
                 and "tracepoint" not in line and ".so" in line.split()[-1]}
        for path in sorted(paths):
            try:
                lib = ctypes.CDLL(path)
                hooks = (lib.ust_before_fork, lib.ust_after_fork_parent, lib.ust_after_fork_child)
            except (OSError, AttributeError):
                continue
            self._ust = hooks
            return

    @property
    def active(self) -> bool:
        return self._ust is not None

    def fork(self) -> int:
        if self._ust is None:
            return os.fork()
        before, after_parent, after_child = self._ust
        sigset = ctypes.create_string_buffer(128)  # sigset_t: the signal mask it saves
        before(sigset)
        try:
            pid = os.fork()
        except OSError:
            after_parent(sigset)
            raise
        (after_child if pid == 0 else after_parent)(sigset)
        return pid


def _child(request: dict[str, Any], parent_pid: int, close: list[int]) -> None:
    """In the forked child: become the node, run it, exit with its code. Never returns."""
    code: int = 1
    try:
        os.setsid()
        set_parent_death_signal(parent_pid)
        signal.set_wakeup_fd(-1)
        for fd in close:
            os.close(fd)
        for sig in (signal.SIGCHLD, signal.SIGTERM):
            signal.signal(sig, signal.SIG_DFL)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})
        log = os.open(request["log"], os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
        null = os.open(os.devnull, os.O_RDONLY)
        os.dup2(null, 0)
        os.dup2(log, 1)
        os.dup2(log, 2)
        os.close(log)
        os.close(null)
        os.chdir(request["cwd"])
        os.environ.clear()
        os.environ.update(request["env"])
        # Each node its own random state, as a fresh process would have.
        import random
        random.seed()
        if "numpy" in sys.modules:
            sys.modules["numpy"].random.seed()
        module = importlib.import_module(request["module"])
        sys.argv = [getattr(module, "__file__", None) or request["module"], *request["args"]]
        code = module.main()
    except SystemExit as exc:
        code = exc.code
    except KeyboardInterrupt:
        # As a Python process does with an uncaught KeyboardInterrupt: end by SIGINT.
        _exit_hooks()
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        os.kill(os.getpid(), signal.SIGINT)
    except BaseException:  # noqa: BLE001 - the node's traceback goes to its log
        import traceback
        traceback.print_exc()
        code = 1
    if code is None:
        code = 0
    elif not isinstance(code, int):
        print(code, file=sys.stderr)
        code = 1
    _exit_hooks()
    os._exit(code)


def _exit_hooks() -> None:
    import atexit
    try:
        atexit._run_exitfuncs()  # what a normal interpreter exit runs (rclpy, logging, ...)
    finally:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass


def serve(preload: tuple[str, ...] = PRELOAD) -> int:
    """The launcher's loop (`python -m grasp_eval.node_launcher`)."""
    # Requests and replies on fds of their own: whatever a module prints goes to the log.
    requests, replies = os.dup(0), os.dup(1)
    os.dup2(2, 1)
    null = os.open(os.devnull, os.O_RDONLY)
    os.dup2(null, 0)
    os.close(null)
    # The run script stops the launcher by closing its stdin. SIGINT is blocked, not
    # ignored: a child inherits the mask, so a SIGINT sent to it before it has set itself up
    # stays pending and reaches it then (an ignored one would be lost: a node stopped the
    # instant it was started would run on).
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    for name in preload:
        try:
            importlib.import_module(name)
        except Exception as exc:  # noqa: BLE001 - the child imports it again and fails there
            print(f"node_launcher: could not preload {name}: {exc}", file=sys.stderr)
    hooks = _TracerForkHooks()
    print(f"node_launcher: ready, {len(sys.modules)} modules imported; tracer fork hooks: "
          f"{'yes' if hooks.active else 'none'}", file=sys.stderr)
    wake_r, wake_w = os.pipe()
    os.set_blocking(wake_w, False)
    signal.signal(signal.SIGCHLD, lambda *_: None)
    signal.set_wakeup_fd(wake_w)

    def send(obj: dict[str, Any]) -> None:
        os.write(replies, (json.dumps(obj) + "\n").encode())

    def reap() -> None:
        while True:
            try:
                pid, status = os.waitpid(-1, os.WNOHANG)
            except ChildProcessError:
                return
            if pid == 0:
                return
            send({"exit": pid, "code": os.waitstatus_to_exitcode(status)})

    buf = b""
    me = os.getpid()
    while True:
        ready, _, _ = select.select([requests, wake_r], [], [], 1.0)
        if wake_r in ready:
            os.read(wake_r, 4096)
        reap()
        if requests not in ready:
            continue
        data = os.read(requests, 1 << 16)
        if not data:
            return 0
        buf += data
        while b"\n" in buf:
            line, buf = buf.split(b"\n", 1)
            try:
                request = json.loads(line)
                pid = hooks.fork()
            except (OSError, ValueError) as exc:
                send({"error": str(exc)})
                continue
            if pid == 0:
                _child(request, me, [requests, replies, wake_r, wake_w])
            send({"pid": pid})


# --------------------------------------------------------------------------- the client

class NodeLauncher:
    """The run script's handle on one launcher process."""

    def __init__(self, log_path: Path, marker: list[str], env: dict[str, str],
                 preexec_fn: Callable[[], None] | None = None) -> None:
        """`marker`: extra arguments that only identify the launcher (and so its children,
        which share its command line) in `ps` and /proc."""
        with open(log_path, "ab") as log:
            self._popen = subprocess.Popen(
                [sys.executable, "-u", "-m", "grasp_eval.node_launcher", *marker],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=log, start_new_session=True,
                env=env, preexec_fn=preexec_fn)
        self._cv = threading.Condition()
        self._spawn_lock = threading.Lock()
        self._exits: dict[int, int] = {}
        self._replies: list[dict[str, Any]] = []
        self._gone = False
        threading.Thread(target=self._read, name="node-launcher", daemon=True).start()

    @property
    def pid(self) -> int:
        return self._popen.pid

    @property
    def gone(self) -> bool:
        return self._gone

    def _read(self) -> None:
        for line in self._popen.stdout:
            msg = json.loads(line)
            with self._cv:
                if "exit" in msg:
                    self._exits[int(msg["exit"])] = int(msg["code"])
                else:
                    self._replies.append(msg)
                self._cv.notify_all()
        with self._cv:
            self._gone = True
            self._cv.notify_all()

    def spawn(self, module: str, args: list[str], env: dict[str, str], log_path: Path,
              timeout_s: float = 120.0) -> "LaunchedProcess":
        """Fork a node; waits while the launcher is still importing (its first request)."""
        with self._spawn_lock:
            request = {"module": module, "args": args, "env": env, "cwd": os.getcwd(),
                       "log": str(log_path)}
            try:
                self._popen.stdin.write((json.dumps(request) + "\n").encode())
                self._popen.stdin.flush()
            except (OSError, ValueError) as exc:
                raise LauncherGone(f"the node launcher is gone ({exc})") from None
            with self._cv:
                if not self._cv.wait_for(lambda: self._replies or self._gone, timeout_s):
                    raise LauncherGone(f"the node launcher did not answer in {timeout_s:.0f} s")
                if not self._replies:
                    raise LauncherGone("the node launcher has ended")
                reply = self._replies.pop(0)
        if "error" in reply:
            raise LauncherGone(f"the node launcher could not fork: {reply['error']}")
        return LaunchedProcess(int(reply["pid"]), [module, *args], self)

    def exit_code(self, pid: int) -> int | None:
        """The child's exit code, None while it runs. A child whose launcher is gone has
        been sent SIGTERM by the kernel: once it is no longer running, that is its code."""
        with self._cv:
            if pid in self._exits:
                return self._exits[pid]
            if not self._gone:
                return None
        return None if running(pid) else -signal.SIGTERM

    def wait_exit(self, pid: int, timeout_s: float | None) -> int | None:
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while True:
            code = self.exit_code(pid)
            if code is not None:
                return code
            left = None if deadline is None else deadline - time.monotonic()
            if left is not None and left <= 0:
                return None
            with self._cv:
                self._cv.wait(0.2 if left is None else min(0.2, left))

    def close(self, timeout_s: float = 10.0) -> None:
        """End the launcher (its children, if any are left, get SIGTERM)."""
        try:
            self._popen.stdin.close()
        except OSError:
            pass
        try:
            self._popen.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self._popen.kill()
            self._popen.wait()


class LaunchedProcess:
    """A node forked by the launcher: the part of `subprocess.Popen` the graph uses."""

    def __init__(self, pid: int, args: list[str], launcher: NodeLauncher) -> None:
        self.pid, self.args, self._launcher = pid, args, launcher
        self.returncode: int | None = None

    def poll(self) -> int | None:
        if self.returncode is None:
            self.returncode = self._launcher.exit_code(self.pid)
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        if self.returncode is None:
            self.returncode = self._launcher.wait_exit(self.pid, timeout)
        if self.returncode is None:
            raise subprocess.TimeoutExpired(self.args, timeout or 0.0)
        return self.returncode

    def send_signal(self, sig: int) -> None:
        if self.poll() is None:
            try:
                os.kill(self.pid, sig)
            except ProcessLookupError:
                pass

    def terminate(self) -> None:
        self.send_signal(signal.SIGTERM)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)


def running(pid: int) -> bool:
    """Is `pid` a live process (not exited, not a zombie)?"""
    try:  # the state letter follows the ")" closing the command name; Z: exited, not reaped
        return Path(f"/proc/{pid}/stat").read_bytes().rpartition(b")")[2].split()[0] != b"Z"
    except (OSError, IndexError):
        return False


if __name__ == "__main__":
    sys.exit(serve())
