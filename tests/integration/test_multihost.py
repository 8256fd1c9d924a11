"""Workers on other hosts: the graph spread over three network namespaces of this machine.

Host 0 (10.77.0.1) runs `grasp-eval run --workers 0 --remote-workers 2` (bridge, metrics,
recorder); hosts 1 and 2 (10.77.0.2, .3) each run one `grasp-eval worker`. The hosts are
joined by a bridge and veth pairs (grasp_eval.netns), so every DDS packet between them
crosses a network interface, and discovery is restricted to the given addresses: loopback
range plus ROS_STATIC_PEERS. The results must equal those of a run on one host, and a
process that neither lists the head nor is listed by it must not discover anything.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Callable, Iterator

import pytest

from graph_run import GRASP_EVAL, HOLD_DONE, BridgeHold, make_tiny, run_cmd
from graph_run import bridge_hold  # noqa: F401 - a fixture, used by its name
from grasp_eval.netns import HostsUnavailable, TestHosts
from grasp_eval_core.trials import read_trials

pytestmark = pytest.mark.ros
HEAD, HOST_A, HOST_B = 0, 1, 2


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> dict:
    return make_tiny(tmp_path_factory.mktemp("multihost"))


@pytest.fixture(scope="module")
def hosts() -> Iterator[TestHosts]:
    """Three test hosts; skips (with the reason) where namespaces cannot be made."""
    try:
        h = TestHosts(3).__enter__()
    except HostsUnavailable as exc:
        pytest.skip(f"no test hosts on this machine: {exc}")
    try:
        yield h
    finally:
        h.close()


def _env(peers: str | None) -> dict[str, str]:
    """Loopback-range discovery plus exactly these static peers (None: none at all)."""
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env.pop("ROS_STATIC_PEERS", None)
    if peers is not None:
        env["ROS_STATIC_PEERS"] = peers
    return env


def _veth_bytes(hosts: TestHosts) -> dict[str, tuple[int, int]]:
    """(received, sent) bytes of the head's end of each veth pair, from host 0's /proc/net/dev."""
    text = hosts.run(HEAD, ["cat", "/proc/net/dev"], capture_output=True, text=True).stdout
    out = {}
    for line in text.splitlines():
        name, _, rest = line.partition(":")
        if name.strip().startswith("veth"):
            fields = rest.split()
            out[name.strip()] = (int(fields[0]), int(fields[8]))
    return out


def _popen_logged(hosts: TestHosts, host: int, cmd: list[str], env: dict, log) -> subprocess.Popen:
    with open(log, "w") as f:
        return hosts.popen(host, cmd, env=env, stdout=f, stderr=subprocess.STDOUT)


def _run_cmd(tiny: dict, bag: str, *extra: str) -> list[str]:
    return run_cmd(tiny, bag, "--gripper", "parallel", *extra)


def _outcomes(bag_dir) -> dict:
    rows = read_trials(bag_dir / "trials.csv")
    keys = [r.id for r in rows]
    assert len(keys) == len(set(keys)), "a trial was written twice"
    return {r.id: (r.success, r.fail_stage, r.final_dev_mm) for r in rows}


@pytest.fixture(scope="module")
def single(tiny: dict) -> dict:
    """The reference: the same inputs on one host with two local workers."""
    out = subprocess.run(_run_cmd(tiny, "single", "--workers", "2"), capture_output=True,
                         text=True, timeout=240)
    assert out.returncode == 0, out.stderr[-3000:]
    outcomes = _outcomes(tiny["bags"] / "single")
    assert len(outcomes) == tiny["pairs"] and all(v[0] is not None for v in outcomes.values())
    return outcomes


def _multi_host_run(tiny: dict, hosts: TestHosts, bag: str, logs_dir,
                    kill_after_rows: int = 0, hold: BridgeHold | None = None
                    ) -> tuple[dict[str, str], dict[str, int]]:
    """One `grasp-eval worker` on each of hosts A and B, then the run on the head with
    `--workers 0 --remote-workers 2`; workers get SIGTERM once the run has ended (or, with
    `kill_after_rows`, remote-a gets SIGKILL once that many trials are in the table, or once
    the head's bridge holds at the end of the run (`hold`): the kill never comes too late).
    Returns every log's text and each worker's exit code."""
    head, a, b = hosts.addresses
    worker_cmd = [GRASP_EVAL, "worker", "--dataset", str(tiny["dataset"]), "--gripper", "parallel",
                  "--run-id", bag, "--peers", head]
    logs = {name: logs_dir / f"{bag}-{name}.log" for name in ("remote-a", "remote-b", "head")}
    workers = {name: _popen_logged(hosts, host, [*worker_cmd, "--name", name], _env(None), logs[name])
               for name, host in (("remote-a", HOST_A), ("remote-b", HOST_B))}
    trials_csv = tiny["bags"] / bag / "trials.csv"
    head_env = _env(f"{a};{b}") if hold is None else hold.env(_env(f"{a};{b}"))
    try:
        run = _popen_logged(hosts, HEAD, _run_cmd(tiny, bag, "--workers", "0", "--remote-workers", "2"),
                            head_env, logs["head"])
        deadline = time.monotonic() + 200
        while run.poll() is None:
            if kill_after_rows:
                rows = len(trials_csv.read_text().splitlines()) - 1 if trials_csv.exists() else 0
                if rows >= kill_after_rows or (hold is not None and hold.taken):
                    hosts.send_signal(workers["remote-a"], signal.SIGKILL)
                    kill_after_rows = 0
                    if hold is not None:
                        hold.release()
            # A worker that dies unasked would leave the run waiting for it.
            ended = {n: p.returncode for n, p in workers.items()
                     if p.poll() is not None and p.returncode != -signal.SIGKILL}
            if ended or time.monotonic() > deadline:
                hosts.send_signal(run, signal.SIGINT)
                run.wait(timeout=60)
                pytest.fail(f"workers ended early {ended} or the run took too long:\n"
                            + "\n".join(f.read_text()[-2000:] for f in logs.values()))
            time.sleep(0.2)
    finally:
        for proc in workers.values():
            hosts.send_signal(proc, signal.SIGTERM)
        for proc in workers.values():
            proc.wait(timeout=60)
    text = {name: f.read_text() for name, f in logs.items()}
    print(*text.values(), _veth_bytes(hosts), sep="\n")  # shown with -s or on failure
    assert run.returncode == 0, "\n".join(t[-3000:] for t in text.values())
    return text, {name: p.returncode for name, p in workers.items()}


def _trials_by_worker(run_dir) -> Counter:
    from grasp_eval.bag_trials import recorded_messages

    return Counter(m.worker for _, _, m in recorded_messages(run_dir, ["/grasp_eval/trial_results"]))


def test_remote_workers_on_two_hosts_give_the_single_host_results(tiny: dict, hosts: TestHosts,
                                                                  single: dict, tmp_path) -> None:
    before = _veth_bytes(hosts)
    text, codes = _multi_host_run(tiny, hosts, "multi", tmp_path)

    # The DDS conversation crossed the interfaces to both worker hosts, both ways.
    after = _veth_bytes(hosts)
    for veth in ("veth1", "veth2"):
        received, sent = (x - y for x, y in zip(after[veth], before.get(veth, (0, 0))))
        assert received > 20_000 and sent > 20_000, (veth, received, sent)

    # A clean stop on SIGTERM, after having run trials.
    for name, code in codes.items():
        assert code == 0, text[name][-2000:]
        assert f"grasp-eval worker {name}: stopped after" in text[name]
        assert "stopped after 0 trials" not in text[name], text[name][-2000:]

    # Every trial exactly once, with the single-host run's outcomes; the same summary.
    run_dir = tiny["bags"] / "multi"
    assert _outcomes(run_dir) == single
    assert (run_dir / "report" / "summary.csv").read_text() == \
           (tiny["bags"] / "single" / "report" / "summary.csv").read_text()

    # Both remote workers did trials, and nothing else did (no local worker was started).
    by_worker = _trials_by_worker(run_dir)
    assert set(by_worker) == {"remote-a", "remote-b"}, by_worker
    assert sum(by_worker.values()) == tiny["pairs"]
    assert not list((run_dir / "logs").glob("grasp_eval_sim_worker_*.log"))


def test_a_remote_worker_that_disappears_loses_nothing(tiny: dict, hosts: TestHosts, single: dict, tmp_path,
                                                       bridge_hold: Callable[[str], BridgeHold]) -> None:
    """remote-a is SIGKILLed mid-run (as a machine that drops off the network): the bridge
    re-dispatches what it held once its heartbeat is missing, remote-b finishes the run."""
    _, codes = _multi_host_run(tiny, hosts, "multi-kill", tmp_path, kill_after_rows=2,
                               hold=bridge_hold(HOLD_DONE))
    assert codes["remote-a"] == -signal.SIGKILL and codes["remote-b"] == 0
    run_dir = tiny["bags"] / "multi-kill"
    assert _outcomes(run_dir) == single  # every trial exactly once, the same outcomes
    assert _trials_by_worker(run_dir)["remote-b"] > 0


# A probe node: lists the node names it discovers within a few seconds.
_PROBE = r"""
import json, sys, time
import rclpy
rclpy.init()
node = rclpy.create_node(sys.argv[1])
deadline = time.monotonic() + float(sys.argv[2])
while time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.1)
print(json.dumps(sorted(n for n, _ in node.get_node_names_and_namespaces() if n != sys.argv[1])))
node.destroy_node()
rclpy.shutdown()
"""


def test_discovery_stays_within_the_static_peers(hosts: TestHosts) -> None:
    """The head lists host A only. A process on host A that lists the head discovers it (the
    check can see nodes); processes on host B that list nothing, or a wrong address, see
    nothing, though the head's packets could reach them."""
    head, a, _ = hosts.addresses
    py = [sys.executable, "-c", _PROBE]
    head_node = hosts.popen(HEAD, [*py, "head_node", "14"], env=_env(a), stdout=subprocess.DEVNULL)
    try:
        time.sleep(1.0)
        probes = {"listed": hosts.popen(HOST_A, [*py, "probe_listed", "6"], env=_env(head),
                                        stdout=subprocess.PIPE, text=True),
                  "no_peers": hosts.popen(HOST_B, [*py, "probe_no_peers", "6"], env=_env(None),
                                          stdout=subprocess.PIPE, text=True),
                  "wrong_peer": hosts.popen(HOST_B, [*py, "probe_wrong_peer", "6"], env=_env("10.77.0.99"),
                                            stdout=subprocess.PIPE, text=True)}
        seen = {name: json.loads(p.communicate(timeout=60)[0]) for name, p in probes.items()}
    finally:
        hosts.send_signal(head_node, signal.SIGKILL)
        head_node.wait(timeout=30)
    assert "head_node" in seen["listed"], seen
    # Host B's two probes see each other over loopback, but nothing of hosts 0 and A.
    for name in ("no_peers", "wrong_peer"):
        assert not {"head_node", "probe_listed"} & set(seen[name]), seen
