"""The whole node graph on a tiny dataset, as real processes: ./grasp-eval run, replay, report.

Every estimate must yield exactly one result per gripper (also with two workers; killed
nodes are tested in test_faults.py); the bag, read back with rosbags' AnyReader and with mcap's own
reader, holds every topic with the expected counts; replaying it gives identical outcomes;
SIGINT mid-run leaves a readable bag and a run that resumes without redoing anything; the
run ends on the metrics node's acknowledgements (the bridge does not read trials.csv after
its start), and trials that could not run are counted from the last EvalSummary.
"""
from __future__ import annotations

import math
import os
import shutil
import signal
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from graph_run import GRASP_EVAL, HOLD_DONE, BridgeHold, exactly_once, make_tiny, run_cmd, wait_rows
from graph_run import bridge_hold  # noqa: F401 - a fixture, used by its name
from grasp_eval_core.trials import read_trials

pytestmark = pytest.mark.ros


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> dict:
    return make_tiny(tmp_path_factory.mktemp("tiny"))


def test_run_two_workers_every_estimate_once_per_gripper_and_bag_decodes(tiny: dict) -> None:
    out = subprocess.run(run_cmd(tiny, "two", plots=True), capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    run_dir = tiny["bags"] / "two"
    rows = read_trials(run_dir / "trials.csv")
    exactly_once(rows, tiny["pairs"], ("parallel", "underactuated"))
    assert {r.estimator for r in rows} == {"noisy"}
    assert "Success Rate (Parallel)" in out.stdout  # the summary table is printed
    assert (run_dir / "report" / "summary.csv").exists()
    assert (run_dir / "report" / "failure_curves_by_gripper.png").exists()

    # Both workers took part.
    from collections import Counter

    from grasp_eval.bag_trials import bag_segments, recorded_messages

    (segment,) = bag_segments(run_dir)
    assert segment == run_dir and (run_dir / "metadata.yaml").exists()  # the run dir is the bag
    workers = Counter(m.worker for _, _, m in recorded_messages(run_dir, ["/grasp_eval/trial_results"]))
    assert set(workers) == {"grasp_eval_sim_worker_0", "grasp_eval_sim_worker_1"}

    # Independent reader 1: rosbags AnyReader over the rosbag2 directory.
    from rosbags.highlevel import AnyReader

    from grasp_eval_ros.bag import open_typestore

    store = open_typestore()
    counts: Counter = Counter()
    with AnyReader([segment], default_typestore=store) as reader:
        for conn, _, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            counts[conn.topic] += 1
            if conn.topic == "/grasp_eval/trial_results":
                assert msg.status == 0 and msg.gripper in ("parallel", "underactuated")
    n = tiny["pairs"]
    assert counts["/grasp_eval/estimates"] == n
    assert counts["/grasp_eval/pose/estimated"] == n == counts["/grasp_eval/pose/ground_truth"]
    assert counts["/grasp_eval/trial_results"] == 2 * n
    assert counts["/grasp_eval/trial_metrics"] == n
    assert counts["/grasp_eval/summary"] >= 1 and counts["/grasp_eval/run_status"] >= 1

    # Independent reader 2: the mcap library with its ROS 2 decoder, straight off the file.
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    (mcap_file,) = run_dir.glob("two_*.mcap")
    with open(mcap_file, "rb") as f:
        decoded = Counter(ch.topic for _, ch, _, _ in
                          make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages())
    assert decoded["/grasp_eval/trial_results"] == 2 * n

    # The tables recomputed from the bag alone equal those of the run.
    rep = subprocess.run([GRASP_EVAL, "report", str(run_dir), "--out", str(run_dir / "from_bag"),
                          "--no-plots"], capture_output=True, text=True, timeout=120)
    assert rep.returncode == 0, rep.stderr
    ours = (run_dir / "report" / "summary.csv").read_text().splitlines()
    again = (run_dir / "from_bag" / "summary.csv").read_text().splitlines()
    assert [line.split(",")[:5] + line.split(",")[11:12] for line in ours] == \
           [line.split(",")[:5] + line.split(",")[11:12] for line in again]

    # Replaying the bag gives identical outcomes, trial by trial.
    rp = subprocess.run([GRASP_EVAL, "replay", str(run_dir), "--bag", "two-replay",
                         "--bags-dir", str(tiny["bags"]), "--quiet", "--workers", "1",
                         "--no-margins", "--no-plots"],
                        capture_output=True, text=True, timeout=300)
    assert rp.returncode == 0, rp.stderr[-3000:]
    first = {r.id: r for r in rows}
    replayed = {r.id: r for r in read_trials(tiny["bags"] / "two-replay" / "trials.csv")}
    assert replayed.keys() == first.keys()
    for key, r in first.items():
        assert (replayed[key].success, replayed[key].fail_stage, replayed[key].final_dev_mm) == \
               (r.success, r.fail_stage, r.final_dev_mm), key


def test_sigint_leaves_a_readable_bag_and_the_same_command_resumes(tiny: dict) -> None:
    run_dir = tiny["bags"] / "interrupted"
    cmd = run_cmd(tiny, "interrupted", "--gripper", "parallel", "--workers", "1")
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    wait_rows(run_dir / "trials.csv", 2, proc)
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr[-2000:]
    done_before = {r.id for r in read_trials(run_dir / "trials.csv")}
    assert 2 <= len(done_before) < tiny["pairs"]

    from grasp_eval_ros.bag import topic_counts

    counts = topic_counts(run_dir)
    assert counts["/grasp_eval/trial_results"] >= 2  # closed cleanly: metadata.yaml has counts

    again = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr[-3000:]
    rows = read_trials(run_dir / "trials.csv")
    exactly_once(rows, tiny["pairs"], ("parallel",))
    # Nothing finished before the interruption was run again: the bag (both segments) holds
    # each trial's result once.
    from collections import Counter

    from grasp_eval.bag_trials import recorded_messages

    assert len(list(run_dir.glob("interrupted_*.mcap"))) == 2
    results = Counter(m.trial_id for _, _, m in recorded_messages(run_dir, ["/grasp_eval/trial_results"]))
    assert set(results.values()) == {1} and len(results) == tiny["pairs"]


def test_foxglove_client_sees_a_running_graph(tiny: dict, bridge_hold: Callable[[str], BridgeHold]) -> None:
    """`run --foxglove`: a WebSocket client (offering both Foxglove subprotocols) connected to
    127.0.0.1 is advertised the graph's topics while the run goes on."""
    import json as _json
    import socket as _socket

    from websockets.sync.client import connect

    with _socket.socket() as s:  # a free port on loopback
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    # The run cannot end before the client has looked around: its bridge holds at the end
    # until released.
    hold = bridge_hold(HOLD_DONE)
    # one gripper: the client looks at topics, not at outcomes
    proc = subprocess.Popen(run_cmd(tiny, "foxglove", "--workers", "1", "--gripper", "parallel",
                                     "--foxglove", "--foxglove-port", str(port)),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=hold.env())
    topics: set[str] = set()
    try:
        deadline = time.monotonic() + 90
        ws = None
        while ws is None and time.monotonic() < deadline:
            try:
                ws = connect(f"ws://127.0.0.1:{port}", open_timeout=2,
                             subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"])
            except OSError:
                time.sleep(0.3)
        assert ws is not None, "the Foxglove server never listened"
        with ws:
            while time.monotonic() < deadline and not {"/grasp_eval/estimates",
                                                       "/grasp_eval/trial_results"} <= topics:
                try:
                    frame = ws.recv(timeout=0.5)
                except TimeoutError:
                    continue
                if isinstance(frame, str):
                    msg = _json.loads(frame)
                    if msg.get("op") == "advertise":
                        topics |= {ch["topic"] for ch in msg["channels"]}
    finally:
        hold.release()
        _, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 0, stderr[-2000:]
    assert {"/grasp_eval/estimates", "/grasp_eval/trial_results"} <= topics, topics


def test_the_run_ends_on_acknowledgements_not_on_reading_the_trials_table(tiny: dict) -> None:
    """The bridge learns what is recorded from the metrics node's acknowledgements
    (/grasp_eval/trials_recorded), not by reading trials.csv again: with the table moved
    away as soon as the metrics node has created it (so the bridge reads, at most, an empty
    table at its start), the run still ends at once, nothing run twice."""
    run_dir = tiny["bags"] / "acks"
    csv, moved = run_dir / "trials.csv", run_dir / "trials.moved.csv"
    proc = subprocess.Popen(run_cmd(tiny, "acks", "--gripper", "parallel", "--workers", "1"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while not csv.exists():  # the metrics node creates it (header only) and keeps it open
            assert proc.poll() is None and time.monotonic() < deadline, "no trials.csv was created"
            time.sleep(0.01)
        os.rename(csv, moved)  # the metrics node goes on appending to the file it holds open
        _, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, stderr[-3000:]
    assert not csv.exists()
    exactly_once(read_trials(moved), tiny["pairs"], ("parallel",))
    bridge_log = (run_dir / "logs" / "grasp_eval_bridge.log").read_text()
    assert "running them again" not in bridge_log, bridge_log[-2000:]  # no re-run was needed


def test_errored_trials_are_counted_from_the_eval_summary(tiny: dict, tmp_path: Path) -> None:
    """A worker whose copy of the dataset lacks one object's mesh cannot run that object's
    trials (STATUS_ERROR): the run ends (the metrics node acknowledges errored results too),
    exits 1 and reports how many trials could not run as the last EvalSummary counts them;
    resuming runs just those again, and counts them once (the metrics node's log, appended
    to by both attempts, names each of them twice)."""
    from grasp_eval.bag_trials import recorded_messages

    obj_ids = [int(line.split(",")[2]) for line in tiny["results"].read_text().splitlines()[1:]]
    broken = min(set(obj_ids), key=lambda o: (obj_ids.count(o), o))
    n_err = obj_ids.count(broken)
    assert 0 < n_err < tiny["pairs"]
    copy = tmp_path / "copy" / tiny["dataset"].name  # same dataset name, one mesh missing
    shutil.copytree(tiny["dataset"], copy)
    for mesh in copy.glob(f"models*/obj_{broken:06d}.ply"):
        mesh.unlink()
    worker = subprocess.Popen([GRASP_EVAL, "worker", "--dataset", str(copy), "--name", "w-broken",
                               "--gripper", "parallel", "--run-id", "errored", "--quiet"],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    cmd = run_cmd(tiny, "errored", "--gripper", "parallel", "--workers", "0", "--remote-workers", "1")
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
        again = subprocess.run(cmd, capture_output=True, text=True, timeout=300)  # resumes
    finally:
        worker.send_signal(signal.SIGINT)
        try:
            worker.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            worker.kill()
            worker.communicate()
    assert out.returncode == 1, out.stderr[-3000:]
    assert f"; {n_err} trials could not run (see logs)" in out.stderr, out.stderr[-3000:]
    run_dir = tiny["bags"] / "errored"
    rows = read_trials(run_dir / "trials.csv")
    assert len(rows) == tiny["pairs"] - n_err and broken not in {r.obj_id for r in rows}
    summaries = [m for _, _, m in recorded_messages(run_dir, ["/grasp_eval/summary"])]
    assert summaries[-1].finished and summaries[-1].trials_errored == n_err
    assert again.returncode == 1, again.stderr[-3000:]
    assert f"(resumed run); {n_err} trials could not run (see logs)" in again.stderr, again.stderr[-3000:]
    assert len(read_trials(run_dir / "trials.csv")) == tiny["pairs"] - n_err
    log = (run_dir / "logs" / "grasp_eval_metrics.log").read_text()
    assert log.count("trial failed to run") == 2 * n_err


def test_the_reference_grasps_margins_reach_the_tolerance_table(tiny: dict, tmp_path: Path) -> None:
    """Without --no-margins a run measures the margins of its reference grasps before the
    graph starts (here of the one object in a one-object slice of the results), writes them
    to margins.json and fills the tolerance table's margin columns with them."""
    import csv
    import json

    header, *lines = tiny["results"].read_text().splitlines()
    obj = int(lines[0].split(",")[2])
    results = tmp_path / "one_ycbv-test.csv"
    results.write_text("\n".join([header, *(x for x in lines if int(x.split(",")[2]) == obj)]) + "\n")
    out = subprocess.run(run_cmd({**tiny, "results": results}, "margins", "--gripper", "parallel",
                                 "--workers", "1", margins=True),
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    run_dir = tiny["bags"] / "margins"
    margins = json.loads((run_dir / "margins.json").read_text())
    assert list(margins) == [f"{tiny['dataset'].name} {obj} parallel"]
    (measured,) = margins.values()
    assert len(measured) == 12 and all(v > 0 for v in measured.values()), measured
    (row,) = csv.DictReader((run_dir / "report" / "tolerance.csv").open())
    assert int(row["obj_id"]) == obj
    # the table gives the smaller sign of each axis, in mm and degrees
    assert float(row["margin_x_mm"]) == pytest.approx(
        1000 * min(measured["offset_+x_m"], measured["offset_-x_m"]), abs=0.051)
    assert float(row["margin_rz_deg"]) == pytest.approx(
        math.degrees(min(measured["turn_+z_rad"], measured["turn_-z_rad"])), abs=0.051)
