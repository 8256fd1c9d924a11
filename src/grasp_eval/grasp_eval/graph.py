"""Starting the node graph as processes (there is no `ros2 launch` in the wheels).

A `Graph` owns the child processes of one run: each node is `python -m <module> --ros-args
--params-file <run>/params.yaml -r __node:=<name>`, its output goes to `<run>/logs/<name>.log`
and its pid to `<run>/logs/<name>.pid`. The nodes are forked by the run's node launcher
(node_launcher.py), which has imported their modules once; without it (`fork_nodes=False`,
GRASP_EVAL_FORK_NODES=0, or a launcher that has ended) each is started with that command.
Nodes that die are restarted under the same name: simulator workers and the metrics node on
any failure, the bridge and the recorder when a signal killed them (a bad input is not
retried). Stopping sends SIGINT in dependency order (producers first, the recorder last) so
the bag is closed cleanly. Every node gets SIGTERM from the kernel when the run script dies,
even by SIGKILL, so no orphaned node of a dead run keeps publishing into the next one.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import yaml

from .node_launcher import LaunchedProcess, LauncherGone, NodeLauncher, set_parent_death_signal


class _NoAliasDumper(yaml.SafeDumper):
    """rcl's params parser rejects YAML anchors/aliases: write every value out."""

    def ignore_aliases(self, data: Any) -> bool:
        return True


@dataclass
class Proc:
    """One node process of the graph."""

    name: str
    module: str
    params: dict[str, Any]
    restart: bool | str = False   # True: on any failure; "signal": only when killed by a signal
    max_restarts: int = 5
    popen: subprocess.Popen | LaunchedProcess | None = None
    restarts: int = 0
    log_path: Path | None = None
    extra_args: list[str] = field(default_factory=list)
    ros_args: bool = True  # False: a tool with its own argparse options (recorder, Foxglove)
    args_fn: Callable[[], list[str]] | None = None  # extra_args computed at each (re)start
    started_at: float | None = None  # time.monotonic() of the latest (re)start

    @property
    def alive(self) -> bool:
        return self.popen is not None and self.popen.poll() is None

    @property
    def returncode(self) -> int | None:
        return None if self.popen is None else self.popen.poll()

    def tail(self, lines: int = 15) -> str:
        if self.log_path is None or not self.log_path.exists():
            return ""
        return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-lines:])


class Graph:
    """The processes of one run, started and stopped together."""

    def __init__(self, run_dir: Path, fork_nodes: bool | None = None) -> None:
        """`fork_nodes`: start the nodes from a node launcher (default: unless
        GRASP_EVAL_FORK_NODES=0). The launcher starts here, so that its imports overlap
        with what the run script does before the first node starts."""
        self.run_dir = run_dir
        self.procs: dict[str, Proc] = {}
        (run_dir / "logs").mkdir(parents=True, exist_ok=True)
        self.params_file = run_dir / "params.yaml"
        if fork_nodes is None:
            fork_nodes = os.environ.get("GRASP_EVAL_FORK_NODES", "1") != "0"
        # The launcher's command line names the run's params file, as the nodes' do: its
        # children share it, so a later attempt finds them all (run_graph._stop_leftover_nodes).
        self.launcher = NodeLauncher(run_dir / "logs" / "node_launcher.log",
                                     ["--params-file", str(self.params_file)], _node_env(),
                                     preexec_fn=_die_with_parent(os.getpid())) if fork_nodes else None

    def __enter__(self) -> "Graph":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Stop every node still running, then the launcher."""
        self.stop(list(self.procs))
        if self.launcher is not None:
            self.launcher.close()
            self.launcher = None

    def add(self, proc: Proc) -> Proc:
        self.procs[proc.name] = proc
        return proc

    def write_params(self) -> Path:
        """All node parameters in one ROS 2 params file (also stored with the bag)."""
        doc = {name: {"ros__parameters": p.params} for name, p in self.procs.items() if p.ros_args}
        self.params_file.write_text(yaml.dump(doc, Dumper=_NoAliasDumper, sort_keys=False))
        return self.params_file

    def start(self, name: str) -> Proc:
        proc = self.procs[name]
        proc.log_path = self.run_dir / "logs" / f"{name}.log"
        if proc.args_fn is not None:
            proc.extra_args = proc.args_fn()
        args = list(proc.extra_args)
        if proc.ros_args:
            args += ["--ros-args", "--params-file", str(self.params_file), "-r", f"__node:={name}"]
        env = _node_env()
        proc.popen = None
        if self.launcher is not None:
            try:
                proc.popen = self.launcher.spawn(proc.module, args, env, proc.log_path)
            except LauncherGone as exc:
                print(f"grasp-eval: {exc}; starting the nodes as processes of their own",
                      file=sys.stderr)
                self.launcher = None
        if proc.popen is None:
            # Each node in its own process group: a Ctrl-C in the terminal reaches the run
            # script only, which then stops the nodes in order.
            with open(proc.log_path, "ab") as log:
                proc.popen = subprocess.Popen([sys.executable, "-u", "-m", proc.module, *args],
                                              stdout=log, stderr=subprocess.STDOUT,
                                              stdin=subprocess.DEVNULL, start_new_session=True,
                                              env=env, preexec_fn=_die_with_parent(os.getpid()))
        proc.started_at = time.monotonic()
        (self.run_dir / "logs" / f"{name}.pid").write_text(f"{proc.popen.pid}\n")
        return proc

    def supervise(self) -> list[str]:
        """Restart dead restartable processes; returns what happened, for the log."""
        events = []
        for proc in self.procs.values():
            if proc.popen is None or proc.alive or not proc.restart:
                continue
            code = proc.returncode
            if code == 0 or proc.restarts >= proc.max_restarts:
                continue  # exit 0 means the node finished its job
            if proc.restart == "signal" and code > 0:
                continue  # it stopped on purpose (e.g. bad input): running it again cannot help
            proc.restarts += 1
            self.start(proc.name)
            events.append(f"{proc.name} exited with {code}; restarted ({proc.restarts}/{proc.max_restarts})")
        return events

    def stop(self, names: list[str], timeout_s: float = 20.0) -> None:
        """SIGINT the given processes, wait, then SIGKILL what is left."""
        for name in names:
            proc = self.procs.get(name)
            if proc is not None and proc.alive:
                proc.restart = False
                proc.popen.send_signal(signal.SIGINT)
        deadline = time.monotonic() + timeout_s
        for name in names:
            proc = self.procs.get(name)
            if proc is None or proc.popen is None:
                continue
            try:
                proc.popen.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.popen.kill()
                proc.popen.wait()


def _node_env() -> dict[str, str]:
    """The nodes' environment: this one, with one BLAS thread per process, since the graph's
    parallelism is its processes (N nodes on N cores do not fight over threads; measured:
    MSPD 4.4 ms single-threaded vs 20 ms)."""
    env = os.environ.copy()
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        env.setdefault(var, "1")
    return env


def _die_with_parent(parent_pid: int) -> Callable[[], None]:
    """preexec_fn: have the kernel send SIGTERM to the child when the run script dies."""
    return lambda: set_parent_death_signal(parent_pid)
