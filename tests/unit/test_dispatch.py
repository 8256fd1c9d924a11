"""The bridge's flow control and work assignment (pure core)."""
from __future__ import annotations

import random

from hypothesis import given, settings, strategies as st

from pose_estimate_bridge.dispatch import Dispatcher

BOTH = {"parallel", "underactuated"}


def _fill(d: Dispatcher, n: int) -> None:
    for i in range(n):
        d.add(f"p{i}", i, BOTH)


def test_window_and_capacity_bound_the_trials_in_flight() -> None:
    d = Dispatcher(window=3)
    _fill(d, 10)
    d.heartbeat("w0", "a", 2, BOTH, now=0.0)
    d.heartbeat("w1", "b", 2, BOTH, now=0.0)
    first = d.assign(0.0)
    assert len(first) == 3 and d.in_flight == 3
    assert [a.seq for a in first] == [0, 1, 2]  # dataset order
    assert d.assign(0.0) == []  # window full
    d.result("p0", "parallel", "w0")
    assert d.assign(0.0) == []  # half done is still in flight
    d.result("p0", "underactuated", "w0")
    nxt = d.assign(0.0)
    assert [a.seq for a in nxt] == [3]


def test_no_worker_no_assignment() -> None:
    d = Dispatcher(window=4)
    _fill(d, 2)
    assert d.assign(0.0) == []


def test_lost_worker_pairs_are_redispatched_for_missing_grippers_only() -> None:
    d = Dispatcher(window=4, worker_timeout_s=2.0)
    _fill(d, 2)
    d.heartbeat("w0", "a", 2, BOTH, now=0.0)
    assert len(d.assign(0.0)) == 2
    d.result("p0", "parallel", "w0")
    d.heartbeat("w1", "b", 2, BOTH, now=2.5)
    assert sorted(d.expire(now=2.5)) == ["p0", "p1"]
    again = {a.pair_id: a for a in d.assign(2.5)}
    assert again["p0"].worker == "w1" and again["p0"].attempt == 1
    assert again["p0"].grippers == ("underactuated",)
    assert again["p1"].grippers == ("parallel", "underactuated")


def test_restarted_worker_new_incarnation_releases_its_pairs() -> None:
    d = Dispatcher(window=4)
    _fill(d, 1)
    d.heartbeat("w0", "a", 1, BOTH, now=0.0)
    d.assign(0.0)
    assert d.heartbeat("w0", "b", 1, BOTH, now=0.1) == ["p0"]
    (a,) = d.assign(0.1)
    assert a.worker == "w0" and a.attempt == 1


def test_late_result_of_a_lost_worker_counts_once() -> None:
    d = Dispatcher(window=2, worker_timeout_s=1.0)
    _fill(d, 1)
    d.heartbeat("w0", "a", 1, {"parallel"}, now=0.0)
    d.pairs["p0"].grippers = frozenset({"parallel"})
    d.assign(0.0)
    d.heartbeat("w1", "b", 1, {"parallel"}, now=1.5)
    d.expire(1.5)
    d.assign(1.5)
    assert d.result("p0", "parallel", "w0") is True   # the presumed-lost one finished after all
    assert d.result("p0", "parallel", "w1") is False  # the re-run is a duplicate
    assert d.duplicates == 1 and d.finished


def test_resumed_pairs_skip_done_grippers() -> None:
    d = Dispatcher(window=2)
    d.add("p0", 0, BOTH, already_done=BOTH)
    d.add("p1", 1, BOTH, already_done={"parallel"})
    d.heartbeat("w0", "a", 2, BOTH, now=0.0)
    (a,) = d.assign(0.0)
    assert a.pair_id == "p1" and a.grippers == ("underactuated",)


def test_gripper_specific_workers() -> None:
    d = Dispatcher(window=4)
    d.add("p0", 0, {"underactuated"})
    d.add("p1", 1, {"parallel"})
    d.heartbeat("wp", "a", 1, {"parallel"}, now=0.0)
    (a,) = d.assign(0.0)
    assert (a.pair_id, a.worker) == ("p1", "wp")
    d.heartbeat("wu", "b", 1, {"underactuated"}, now=0.0)
    (b,) = d.assign(0.0)
    assert (b.pair_id, b.worker) == ("p0", "wu")


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 40), st.integers(1, 6), st.integers(1, 3), st.integers(0, 10_000))
def test_every_pair_completes_exactly_once_despite_worker_crashes(n: int, window: int,
                                                                   workers: int, seed: int) -> None:
    rng = random.Random(seed)
    d = Dispatcher(window=window, worker_timeout_s=1.0)
    _fill(d, n)
    now, incarnation = 0.0, {f"w{i}": 0 for i in range(workers)}
    accepted: list[tuple[str, str]] = []
    inbox: dict[str, list] = {w: [] for w in incarnation}
    for _ in range(20 * n + 50):
        now += 0.3
        for w in incarnation:
            d.heartbeat(w, str(incarnation[w]), 2, BOTH, now)
        d.expire(now)
        for a in d.assign(now):
            inbox[a.worker].append(a)
        for w, jobs in inbox.items():
            if jobs and rng.random() < 0.1:  # crash: drops what it held, restarts
                jobs.clear()
                incarnation[w] += 1
                continue
            if jobs and rng.random() < 0.7:
                job = jobs.pop(0)
                for g in job.grippers:
                    if d.result(job.pair_id, g, w):
                        accepted.append((job.pair_id, g))
        assert d.in_flight <= window
        assert d.completed == sum(s.complete for s in d.pairs.values())  # the kept count
        if d.finished:
            break
    assert d.finished
    assert sorted(accepted) == sorted((f"p{i}", g) for i in range(n) for g in BOTH)


def test_reopened_trials_are_dispatched_again() -> None:
    d = Dispatcher(window=2)
    d.add("p0", 0, BOTH)
    d.heartbeat("w0", "a", 1, BOTH, now=0.0)
    d.assign(0.0)
    d.result("p0", "parallel", "w0")
    d.result("p0", "underactuated", "w0")
    assert d.finished
    d.reopen("p0", {"underactuated"})  # its result never reached the trials table
    assert not d.finished
    (a,) = d.assign(0.1)
    assert a.grippers == ("underactuated",) and a.attempt == 1
    assert d.result("p0", "underactuated", "w0") and d.finished


def test_restarted_bridge_adopts_the_pairs_workers_still_hold() -> None:
    """A fresh dispatcher (the bridge was restarted) meets a worker busy with p1: p1 is not
    sent to a second worker, its result is accepted once, and it is re-queued if that worker
    is lost after all."""
    d = Dispatcher(window=4, worker_timeout_s=5.0)
    _fill(d, 3)
    d.heartbeat("w0", "a", 1, BOTH, now=0.0, in_flight=["p1", "unknown"])
    d.heartbeat("w1", "b", 1, BOTH, now=0.0)
    assert d.holder("p1") == "w0" and d.adopted == 1
    sent = d.assign(0.0)
    assert [(a.pair_id, a.worker) for a in sent] == [("p0", "w1")]  # w0 is busy with p1
    assert d.result("p1", "parallel", "w0") and d.result("p1", "underactuated", "w0")
    assert d.holder("p1") is None
    # A pair already complete is never adopted again.
    d.heartbeat("w0", "a", 1, BOTH, now=1.0, in_flight=["p1"])
    assert d.holder("p1") is None and d.adopted == 1
    # Adopted, then lost: back in the queue with the next attempt.
    d.heartbeat("w0", "a", 1, BOTH, now=1.0, in_flight=["p2"])
    assert d.holder("p2") == "w0"
    assert sorted(d.expire(now=7.0)) == ["p0", "p2"]
    assert d.pairs["p2"].attempt == 1
