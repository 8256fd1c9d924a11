"""Faults injected into real runs: SIGKILL of a simulator worker, of the metrics node, of the
recorder, of the bridge, of the whole run script, at a random moment.

Afterwards the run completes by itself (a killed bridge or recorder is restarted) or stops
with a clear message, and `--resume` finishes it: no trial finished before the fault is run
again, none is in the table twice, and the final tables equal those of an uninterrupted run
of the same inputs. The moment is drawn from GRASP_EVAL_FAULT_SEED (default: the clock) and
printed with every failure, so a failing moment can be replayed. No moment is raced for: the
bridge's test hook (graph_run.BridgeHold) holds the run's end until the kill is done.
The random kills of a worker, the metrics node, the recorder and the bridge share one run
(one graph start-up instead of four); each node's restart is seen before the next kill.
"""
from __future__ import annotations

import contextlib
import os
import random
import signal
import subprocess
import time
from collections import Counter
from collections.abc import Callable, Sequence
from pathlib import Path

import pytest

from graph_run import (HOLD_DONE, HOLD_EXIT, HOLD_START, BridgeHold, exactly_once, make_tiny, node_pids,
                       run_cmd, run_pids, wait_rows)
from graph_run import bridge_hold  # noqa: F401 - a fixture, used by its name
from grasp_eval_core.trials import read_trials

pytestmark = pytest.mark.ros
GRIPPERS = ("parallel",)
SEED = int(os.environ.get("GRASP_EVAL_FAULT_SEED", time.time_ns() % 1_000_000))


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> dict:
    return make_tiny(tmp_path_factory.mktemp("faults"))


@pytest.fixture(scope="module")
def reference(tiny: dict) -> dict:
    """The uninterrupted run every faulty run must end up equal to."""
    # one worker: the outcomes do not depend on how many simulate them
    out = subprocess.run(run_cmd(tiny, "reference", "--gripper", "parallel", "--workers", "1"),
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    run_dir = tiny["bags"] / "reference"
    assert not list((run_dir / "report").glob("*.png"))  # --no-plots: the tables only
    return {"trials": {r.id: r for r in read_trials(run_dir / "trials.csv")},
            "summary": (run_dir / "report" / "summary.csv").read_text()}


def _moment(tiny: dict, what: str, last: int) -> tuple[int, float, str]:
    """Kill after a random number of finished trials (from none, while the graph starts, up
    to `last`) plus a random delay."""
    rng = random.Random(f"{SEED}-{what}")
    rows, delay = rng.randint(0, last), rng.uniform(0.0, 0.6)
    return rows, delay, f"(GRASP_EVAL_FAULT_SEED={SEED}: killed after {rows} trials + {delay:.2f} s)"


def _same_as_reference(run_dir: Path, reference: dict, tiny: dict, where: str) -> None:
    rows = read_trials(run_dir / "trials.csv")
    exactly_once(rows, tiny["pairs"], GRIPPERS)
    for r in rows:
        ref = reference["trials"][r.id]
        assert (r.success, r.fail_stage, r.final_dev_mm, r.te_mm) == \
               (ref.success, ref.fail_stage, ref.final_dev_mm, ref.te_mm), f"{r.id} {where}"
    assert (run_dir / "report" / "summary.csv").read_text() == reference["summary"], where


def _results_per_segment(run_dir: Path) -> list[Counter]:
    """Trial ids of the recorded results, one Counter per MCAP file of the run's bag."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from grasp_eval.run_bag import mcap_files

    out = []
    for path in mcap_files(run_dir):
        with open(path, "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            out.append(Counter(m.trial_id for _, _, _, m in
                               reader.iter_decoded_messages(topics=["/grasp_eval/trial_results"])))
    return out


def _wait_pids(run_dir: Path, victim: str, proc: subprocess.Popen, exclude: Sequence[int] = (),
               timeout: float = 120) -> list[int]:
    """The victim's pids (but `exclude`): waits for it to be started, or restarted."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        pids = [p for p in node_pids(run_dir, victim) if p not in exclude]
        if pids:
            return pids
        assert proc.poll() is None, f"the run ended while {victim} was not running"
        time.sleep(0.02)
    raise AssertionError(f"{victim} did not {'re' if exclude else ''}start in {timeout:.0f} s")


def _wait_gone(run_dir: Path, node: str, proc: subprocess.Popen, timeout: float = 120) -> None:
    deadline = time.monotonic() + timeout
    while node_pids(run_dir, node):
        assert proc.poll() is None, f"the run ended before {node} exited"
        assert time.monotonic() < deadline, f"{node} did not exit in {timeout:.0f} s"
        time.sleep(0.02)


def _kill_and_wait_restart(run_dir: Path, victim: str, proc: subprocess.Popen) -> None:
    pids = _wait_pids(run_dir, victim, proc)
    if victim == "grasp_eval_recorder":
        # A recorder killed while it starts has written nothing: the moment this test makes
        # is a recorder writing its segment, which the restarted one must repair.
        _wait_recorder_writing(run_dir, proc)
    for pid in pids:
        os.kill(pid, signal.SIGKILL)
    # The run script has seen the death (and restarted the node) before the next fault.
    _wait_pids(run_dir, victim, proc, exclude=pids)


def _wait_recorder_writing(run_dir: Path, proc: subprocess.Popen, timeout: float = 120) -> None:
    """Until the recorder has opened its segment (its "recorder: writing" line)."""
    log = run_dir / "logs" / "grasp_eval_recorder.log"
    deadline = time.monotonic() + timeout
    while not (log.exists() and "recorder: writing " in log.read_text(errors="replace")):
        assert proc.poll() is None, "the run ended before the recorder wrote its segment"
        assert time.monotonic() < deadline, f"the recorder did not open its segment in {timeout:.0f} s"
        time.sleep(0.02)


def _kill_bridge(run_dir: Path, hold: BridgeHold, proc: subprocess.Popen) -> None:
    pids = _wait_pids(run_dir, "grasp_eval_bridge", proc)
    for pid in pids:  # frozen first: it cannot take the hold between here and the kill
        os.kill(pid, signal.SIGSTOP)
    hold.disarm()  # the restarted bridge must not hold
    for pid in pids:
        os.kill(pid, signal.SIGKILL)


def _stop_stuck_run(run_dir: Path, proc: subprocess.Popen) -> str:
    """Stop a run that hangs (as Ctrl-C does, then for good), so no node outlives the test;
    returns its stderr and the tail of each node's log, to say where it hung."""
    proc.send_signal(signal.SIGINT)
    try:
        _, stderr = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, stderr = proc.communicate()
        for pid_file in (run_dir / "logs").glob("*.pid"):
            with contextlib.suppress(OSError, ValueError):
                pid = int(pid_file.read_text().strip())
                # only a node of this run: a pid left in a file may have been reused
                if str(run_dir).encode() in Path(f"/proc/{pid}/cmdline").read_bytes():
                    os.kill(pid, signal.SIGKILL)
    logs = "".join(f"--- {log.name}:\n{log.read_text(errors='replace')[-1500:]}\n"
                   for log in sorted((run_dir / "logs").glob("*.log")))
    return f"{logs}--- run stderr:\n{stderr[-3000:]}"


def _finish_run(tiny: dict, run_dir: Path, proc: subprocess.Popen, victims: Sequence[str],
                reference: dict, where: str) -> str:
    """The run ends by itself (every victim restarted), or stops with a clear message and
    `--resume` finishes it; either way it equals the reference. Returns the run's stderr."""
    try:
        _, stderr = proc.communicate(timeout=300)
    except subprocess.TimeoutExpired:
        pytest.fail(f"{where}: the run did not end in 300 s\n{_stop_stuck_run(run_dir, proc)}")
    if proc.returncode != 0:  # allowed: a clear stop, then --resume finishes the run
        assert "grasp-eval:" in stderr, stderr[-3000:]
        again = subprocess.run(run_cmd(tiny, run_dir.name, "--gripper", "parallel", "--resume"),
                               capture_output=True, text=True, timeout=300)
        assert again.returncode == 0, f"{where}\n{again.stderr[-3000:]}"
    else:
        for victim in victims:
            assert f"{victim} exited with -9; restarted" in stderr, f"{where}\n{stderr[-3000:]}"
    _same_as_reference(run_dir, reference, tiny, where)
    # The bag survived: a killed recorder's segment was repaired (to its last complete
    # chunk) and merged, and the run directory opens as one bag. Messages published while
    # no recorder was up are missing from the bag, never from the table.
    from grasp_eval_ros.bag import topic_counts

    counts = topic_counts(run_dir)
    assert counts["/grasp_eval/run_info"] >= 1 and counts["/grasp_eval/workers"] >= 1, counts
    return stderr


RANDOM_VICTIMS = ("grasp_eval_sim_worker_0", "grasp_eval_metrics", "grasp_eval_recorder")


def test_nodes_killed_at_random_moments_are_restarted_and_the_run_completes(
        tiny: dict, reference: dict, bridge_hold: Callable[[str], BridgeHold]) -> None:
    """One run, four faults: a worker, the metrics node and the recorder (in a random order),
    then the bridge, each SIGKILLed after a random number of finished trials plus a random
    delay. A worker's pose pairs go to the other worker; results published while the metrics
    node is down reach the bridge but not the table, so the bridge has exactly those run
    again; a restarted recorder writes a new segment; a restarted bridge adopts what the
    workers hold. The bridge comes last: its hold keeps the run from ending before every
    kill is done, and the restarted one must not hold. Every trial ends up in the table
    once, as in the reference."""
    run_dir = tiny["bags"] / "kill-random"
    hold = bridge_hold(HOLD_DONE)
    proc = subprocess.Popen(run_cmd(tiny, run_dir.name, "--gripper", "parallel", "--workers", "2"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=hold.env())
    rng = random.Random(f"{SEED}-random-kills")
    victims = [*rng.sample(RANDOM_VICTIMS, len(RANDOM_VICTIMS)), "grasp_eval_bridge"]
    moments = sorted(rng.randint(0, tiny["pairs"] - 1) for _ in victims)
    where = f"(GRASP_EVAL_FAULT_SEED={SEED}: killed"
    for victim, rows in zip(victims, moments):
        delay = rng.uniform(0.0, 0.6)
        wait_rows(run_dir / "trials.csv", rows, proc)
        time.sleep(delay)
        where += f" {victim} after {rows} trials + {delay:.2f} s"
        if hold.taken:  # every trial was done first: the kill comes before the end is announced
            where += " (the bridge holding at the end of the run)"
        where += ";"
        if victim == "grasp_eval_bridge":
            _kill_bridge(run_dir, hold, proc)
        else:
            _kill_and_wait_restart(run_dir, victim, proc)
    where += ")"
    stderr = _finish_run(tiny, run_dir, proc, victims, reference, where)
    assert len(_results_per_segment(run_dir)) >= 2, where
    recorder_log = (run_dir / "logs" / "grasp_eval_recorder.log").read_text()[-2000:]
    assert "repaired .segment_" in stderr, f"{where}\n{stderr[-3000:]}\n{recorder_log}"


def test_a_bridge_cut_off_from_the_graph_at_its_start_is_restarted(
        tiny: dict, reference: dict, bridge_hold: Callable[[str], BridgeHold]) -> None:
    """A bridge that says nothing after its start (here: stopped there by its hold, as one
    that hears none of the other nodes and is heard by none) is killed by the run script
    once the start limit has passed, and the restarted one runs the whole run."""
    run_dir = tiny["bags"] / "bridge-cut-off"
    hold = bridge_hold(HOLD_START)
    proc = subprocess.Popen(run_cmd(tiny, run_dir.name, "--gripper", "parallel", "--workers", "1",
                                    "--bridge-start-limit", "10"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=hold.env())
    hold.wait_held(proc)
    stderr = _finish_run(tiny, run_dir, proc, ["grasp_eval_bridge"], reference, "(bridge held at its start)")
    assert "the bridge looks cut off from the graph (nothing heard from it in the" in stderr, stderr[-3000:]


@pytest.mark.parametrize("victim", ["grasp_eval_bridge", "grasp_eval_metrics"])
def test_node_killed_at_the_end_of_the_run(tiny: dict, reference: dict, victim: str,
                                            bridge_hold: Callable[[str], BridgeHold]) -> None:
    """The last instants a fault can hit: every trial done, and the other one of bridge and
    metrics node has exited. A bridge killed after the run was done does not wait for a
    metrics node that has left; a metrics node that hung at the end is killed after the
    bridge left, and the one restarted then does not wait for the bridge: the run script
    writes the report from the table. The moment is made with the bridge's hold, never
    waited for."""
    bridge = "grasp_eval_bridge"
    run_dir = tiny["bags"] / f"kill-{victim}-end"
    hold = bridge_hold(HOLD_EXIT if victim == bridge else HOLD_DONE)
    proc = subprocess.Popen(run_cmd(tiny, run_dir.name, "--gripper", "parallel", "--workers", "1"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=hold.env())
    if victim == bridge:  # the metrics node has finished, the bridge not yet
        where = "(at the end of the run, after the metrics node exited)"
        pid = hold.wait_held(proc)  # DONE is out and acknowledged: the metrics node leaves
        _wait_gone(run_dir, "grasp_eval_metrics", proc)
        os.kill(pid, signal.SIGKILL)
    else:  # the metrics node hangs at the end, the bridge finishes, the hung node is killed
        where = "(metrics node hung at the end of the run, killed after the bridge exited)"
        pid = hold.wait_held(proc)  # every trial is in the table, DONE not sent yet
        pids = _wait_pids(run_dir, victim, proc)
        for p in pids:
            os.kill(p, signal.SIGSTOP)
        try:
            os.kill(pid, signal.SIGCONT)
            _wait_gone(run_dir, bridge, proc)
        finally:  # killed also if the wait failed: a stopped metrics node would hang the run
            for p in pids:
                os.kill(p, signal.SIGKILL)
    stderr = _finish_run(tiny, run_dir, proc, [victim], reference, where)
    if victim == "grasp_eval_metrics":
        assert "report written from" in stderr, stderr[-3000:]  # by the run script, see run_graph


def test_killed_run_script_leaves_no_node_behind_and_resume_finishes_it(
        tiny: dict, reference: dict, bridge_hold: Callable[[str], BridgeHold]) -> None:
    bags = tiny["bags"] / "own"  # --resume without --bag picks the newest matching run in here
    cmd = run_cmd(tiny, None, "--gripper", "parallel", "--workers", "1", bags=bags)
    # The run script cannot finish before the kill: its bridge holds just before it exits.
    hold = bridge_hold(HOLD_EXIT)
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=hold.env())
    deadline = time.monotonic() + 60
    while not list(bags.glob("run-*/trials.csv")) and time.monotonic() < deadline:
        time.sleep(0.1)
    (run_dir,) = [p.parent for p in bags.glob("run-*/trials.csv")]
    rows, delay, where = _moment(tiny, "run-script", last=tiny["pairs"])  # up to the report
    wait_rows(run_dir / "trials.csv", rows, proc)
    time.sleep(delay)
    if hold.taken:
        where += " (the bridge was holding just before its exit)"
    proc.kill()
    proc.communicate(timeout=30)
    hold.release()  # a bridge stopped at the hold goes on, and sees its parent has died
    # Every node learns that its parent died (PR_SET_PDEATHSIG) and stops by itself.
    deadline = time.monotonic() + 30
    while run_pids(run_dir) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not run_pids(run_dir), f"nodes of the killed run are still running {where}"
    before = read_trials(run_dir / "trials.csv")
    done_before = {r.id for r in before}
    assert len(done_before) <= tiny["pairs"], where

    again = subprocess.run([*cmd, "--resume"], capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, f"{where}\n{again.stderr[-3000:]}"
    assert list(bags.glob("run-*")) == [run_dir], "--resume started a new run instead"
    _same_as_reference(run_dir, reference, tiny, where)
    after = read_trials(run_dir / "trials.csv")
    assert [r.id for r in after[: len(before)]] == [r.id for r in before], "rows were rewritten"
    # No trial finished before the kill was simulated again: the resumed attempt's bag
    # segment has none of their results.
    segments = _results_per_segment(run_dir)
    assert len(segments) >= 2, where
    redone = set(segments[-1]) & {str(r.id) for r in before}
    assert not redone, f"finished trials were run again: {sorted(redone)} {where}"


def test_a_second_run_script_on_the_same_run_is_refused(tiny: dict,
                                                        bridge_hold: Callable[[str], BridgeHold]) -> None:
    cmd = run_cmd(tiny, "locked", "--gripper", "parallel", "--workers", "1")
    # The first run cannot end while the second one starts: its bridge holds at the end.
    hold = bridge_hold(HOLD_DONE)
    first = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                             env=hold.env())
    try:
        wait_rows(tiny["bags"] / "locked" / "trials.csv", 0, first, timeout=60)
        second = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
        assert second.returncode == 2, second.stderr
        assert "locked: is in use by grasp-eval pid" in second.stderr, second.stderr
    finally:
        first.send_signal(signal.SIGINT)
        hold.release()
        first.communicate(timeout=120)
