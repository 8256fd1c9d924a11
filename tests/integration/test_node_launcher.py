"""The node launcher (grasp_eval/node_launcher.py), as a real process forking real children:
each child is set up as `subprocess.Popen` would have (arguments, environment, directory,
log, own session, its own random state), its exit code comes back in Popen's convention,
children die with the launcher, and the graph starts nodes as processes of their own once
the launcher is gone."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from grasp_eval.graph import Graph, Proc
from grasp_eval.node_launcher import LauncherGone, NodeLauncher, running

PROBE = '''
import json, os, random, sys, time

def main():
    mode = sys.argv[1]
    print(json.dumps({"argv": sys.argv[1:], "var": os.environ.get("PROBE_VAR"), "cwd": os.getcwd(),
                      "own_session": os.getsid(0) == os.getpid(), "ppid": os.getppid(),
                      "random": random.random(), "stdin": sys.stdin.read()}), flush=True)
    if mode == "exit":
        return int(sys.argv[2])
    if mode == "raise":
        raise ValueError("a bad node")
    if mode == "sleep":
        time.sleep(120)
    return None


if __name__ == "__main__":  # started as a process of its own
    sys.exit(main())
'''


@pytest.fixture
def probe_env(tmp_path: Path) -> dict[str, str]:
    (tmp_path / "launcher_probe.py").write_text(PROBE)
    env = dict(os.environ)
    env["PYTHONPATH"] = f"{tmp_path}{os.pathsep}{env.get('PYTHONPATH', '')}"
    return env


def _launcher(tmp_path: Path, env: dict[str, str]) -> NodeLauncher:
    # no preload of the graph's modules needed here: the probe imports in its child
    return NodeLauncher(tmp_path / "launcher.log", ["--marker", str(tmp_path)], env)


def _report(log: Path) -> dict:
    return json.loads(log.read_text().splitlines()[0])


def test_children_are_set_up_as_processes_and_report_their_exit_codes(tmp_path, probe_env) -> None:
    launcher = _launcher(tmp_path, probe_env)
    try:
        env = {**probe_env, "PROBE_VAR": "given"}
        ok = launcher.spawn("launcher_probe", ["exit", "0"], env, tmp_path / "ok.log")
        three = launcher.spawn("launcher_probe", ["exit", "3"], env, tmp_path / "three.log")
        bad = launcher.spawn("launcher_probe", ["raise"], env, tmp_path / "bad.log")
        none = launcher.spawn("launcher_probe", ["none"], env, tmp_path / "none.log")
        assert (ok.wait(30), three.wait(30), bad.wait(30), none.wait(30)) == (0, 3, 1, 0)
        assert len({ok.pid, three.pid, bad.pid, none.pid}) == 4
        first, second = _report(tmp_path / "ok.log"), _report(tmp_path / "three.log")
        assert first["argv"] == ["exit", "0"] and first["var"] == "given"
        assert first["cwd"] == os.getcwd() and first["own_session"] and first["stdin"] == ""
        assert first["ppid"] == launcher.pid
        assert first["random"] != second["random"]  # each child its own random state
        assert "ValueError: a bad node" in (tmp_path / "bad.log").read_text()
        # a signal: Popen's convention, negative; a timeout: TimeoutExpired
        sleeper = launcher.spawn("launcher_probe", ["sleep"], env, tmp_path / "sleep.log")
        with pytest.raises(subprocess.TimeoutExpired):
            sleeper.wait(timeout=0.3)
        assert sleeper.poll() is None
        sleeper.kill()
        assert sleeper.wait(30) == -signal.SIGKILL and sleeper.returncode == -signal.SIGKILL
        # SIGINT the instant a child is forked, before it has set itself up: not lost (the
        # run script stops a node restarted a moment ago that way)
        early = launcher.spawn("launcher_probe", ["sleep"], env, tmp_path / "early.log")
        early.send_signal(signal.SIGINT)
        assert early.wait(30) == -signal.SIGINT
    finally:
        launcher.close()
    # the launcher's own output (its ready line) went to its log, not into the protocol
    assert "node_launcher: ready" in (tmp_path / "launcher.log").read_text()


def test_children_die_with_the_launcher_and_the_graph_then_starts_processes(
        tmp_path, probe_env, capsys, monkeypatch) -> None:
    monkeypatch.setenv("PYTHONPATH", probe_env["PYTHONPATH"])
    with Graph(tmp_path / "run") as graph:
        graph.add(Proc("sleeper", "launcher_probe", {}, extra_args=["sleep"], ros_args=False))
        graph.add(Proc("later", "launcher_probe", {}, extra_args=["exit", "4"], ros_args=False))
        forked = graph.start("sleeper").popen
        assert int((tmp_path / "run" / "logs" / "sleeper.pid").read_text()) == forked.pid
        deadline = time.monotonic() + 30
        log = tmp_path / "run" / "logs" / "sleeper.log"
        while not (log.exists() and "sleep" in log.read_text()):
            assert time.monotonic() < deadline, "the forked node never started"
            time.sleep(0.05)
        os.kill(graph.launcher.pid, signal.SIGKILL)
        # the kernel sends SIGTERM to the launcher's children
        assert forked.wait(30) == -signal.SIGTERM and not running(forked.pid)
        capsys.readouterr()
        later = graph.start("later")
        assert isinstance(later.popen, subprocess.Popen) and later.popen.wait(60) == 4
        assert "starting the nodes as processes of their own" in capsys.readouterr().err
        assert graph.launcher is None


def test_spawn_after_close_says_the_launcher_is_gone(tmp_path, probe_env) -> None:
    launcher = _launcher(tmp_path, probe_env)
    launcher.close()
    with pytest.raises(LauncherGone):
        launcher.spawn("launcher_probe", ["exit", "0"], probe_env, tmp_path / "x.log")
