"""Who runs which pose pair: the bridge's flow control and work assignment (pure core).

Simulator workers announce themselves with heartbeats (name, incarnation, capacity,
grippers). The bridge assigns each pose pair to one live worker with a free slot, so the
number of trials in flight is bounded (nothing queues up in DDS, nothing is dropped). A pose
pair is done once every gripper it needs has a result. When a worker's heartbeat stops, or
it comes back with a new incarnation (it was restarted), the pose pairs it held go back to
the front of the queue with ``attempt + 1``, for the grippers still missing only.

Results are keyed by (pose pair, gripper): a late result from a worker that was presumed
lost is accepted once and any second one is counted as a duplicate, never double-counted.
A pose pair is named by its id as it travels (``PoseEstimate.pose_pair_id``, the string form
of a ``grasp_eval_core.ids.PosePairId``), which the dispatcher only compares.
"""
from __future__ import annotations

from collections import OrderedDict, deque
from dataclasses import dataclass, field


@dataclass
class WorkerState:
    """What the dispatcher knows of one simulator worker."""

    name: str
    incarnation: str
    capacity: int
    grippers: frozenset[str]
    last_seen: float
    holding: set[str] = field(default_factory=set)  # pose-pair ids assigned to it


@dataclass
class PairState:
    """One pose pair of the run."""

    pair_id: str
    seq: int
    grippers: frozenset[str]
    done: set[str] = field(default_factory=set)     # grippers with a result
    worker: str | None = None                       # holder while in flight
    attempt: int = 0
    dispatched: bool = False

    @property
    def missing(self) -> frozenset[str]:
        return self.grippers - self.done

    @property
    def complete(self) -> bool:
        return not self.missing


@dataclass(frozen=True)
class Assignment:
    """Send pose pair `pair_id` (its `seq`) to `worker`, for `grippers`."""

    pair_id: str
    seq: int
    worker: str
    attempt: int
    grippers: tuple[str, ...]


class Dispatcher:
    """Bounded, loss-free assignment of pose pairs to simulator workers."""

    def __init__(self, window: int, worker_timeout_s: float = 5.0) -> None:
        if window < 1:
            raise ValueError("window must be >= 1")
        self.window = window
        self.worker_timeout_s = worker_timeout_s
        self.pairs: OrderedDict[str, PairState] = OrderedDict()
        self.workers: dict[str, WorkerState] = {}
        self._queue: deque[str] = deque()
        self.duplicates = 0
        self.redispatched = 0
        self.unknown_results = 0
        self.adopted = 0
        self._completed = 0

    # -- input -----------------------------------------------------------------------------
    def add(self, pair_id: str, seq: int, grippers: frozenset[str] | set[str],
            already_done: set[str] | None = None) -> None:
        """Queue a pose pair; `already_done` grippers (from a resumed run) are not re-run."""
        if pair_id in self.pairs:
            raise ValueError(f"pose pair {pair_id!r} added twice")
        state = PairState(pair_id, seq, frozenset(grippers), set(already_done or ()))
        self.pairs[pair_id] = state
        if state.complete:
            self._completed += 1
        else:
            self._queue.append(pair_id)

    def heartbeat(self, name: str, incarnation: str, capacity: int, grippers: list[str] | set[str],
                  now: float, in_flight: list[str] | tuple[str, ...] = ()) -> list[str]:
        """A worker is alive. Returns pose pairs re-queued because it restarted.

        `in_flight`: the pose pairs the worker says it holds. One that no worker holds here is
        adopted (a restarted bridge meets workers still busy with its predecessor's pairs), so
        it is not sent to a second worker while the first one finishes it.
        """
        requeued: list[str] = []
        known = self.workers.get(name)
        if known is not None and known.incarnation != incarnation:
            requeued = self._release(known)
            known = None
        if known is None:
            known = self.workers[name] = WorkerState(name, incarnation, max(1, capacity),
                                                     frozenset(grippers), now)
        known.last_seen = now
        known.capacity = max(1, capacity)
        known.grippers = frozenset(grippers)
        for pair_id in in_flight:
            state = self.pairs.get(pair_id)
            if state is not None and not state.complete and state.worker is None:
                state.worker, state.dispatched = name, True
                known.holding.add(pair_id)
                self.adopted += 1
        return requeued

    def result(self, pair_id: str, gripper: str, worker: str) -> bool:
        """Record one trial result. True if it is new, False for a duplicate or unknown."""
        state = self.pairs.get(pair_id)
        if state is None or gripper not in state.grippers:
            self.unknown_results += 1
            return False
        if gripper in state.done:
            self.duplicates += 1
            return False
        state.done.add(gripper)
        if state.complete:
            self._completed += 1
        if state.complete and state.worker is not None:
            holder = self.workers.get(state.worker)
            if holder is not None:
                holder.holding.discard(pair_id)
            state.worker = None
        return True

    def reopen(self, pair_id: str, grippers: set[str]) -> None:
        """Run these grippers of a finished pose pair again (their results never reached the
        durable table, e.g. the metrics node was down when they came)."""
        state = self.pairs[pair_id]
        lost = set(grippers) & state.done
        if not lost:
            return
        if state.complete:
            self._completed -= 1
        state.done -= lost
        state.attempt += 1
        if state.worker is None:
            self._queue.appendleft(pair_id)
        self.redispatched += 1

    # -- decisions -------------------------------------------------------------------------
    def expire(self, now: float) -> list[str]:
        """Forget workers whose heartbeat stopped; returns the pose pairs re-queued."""
        requeued: list[str] = []
        for name in [n for n, w in self.workers.items() if now - w.last_seen > self.worker_timeout_s]:
            requeued += self._release(self.workers.pop(name))
        return requeued

    def assign(self, now: float) -> list[Assignment]:
        """Assignments to send now, within the window and each worker's free slots."""
        out: list[Assignment] = []
        kept: list[str] = []  # no live worker runs all their grippers right now
        while self._queue and self.in_flight < self.window and self._free_workers(now):
            pair_id = self._queue.popleft()
            state = self.pairs[pair_id]
            if state.complete or state.worker is not None:
                continue
            worker = self._pick_worker(state.missing, now)
            if worker is None:
                kept.append(pair_id)
                continue
            state.worker = worker.name
            worker.holding.add(pair_id)
            state.dispatched = True
            out.append(Assignment(pair_id, state.seq, worker.name, state.attempt,
                                  tuple(sorted(state.missing))))
        self._queue.extendleft(reversed(kept))
        return out

    # -- state -----------------------------------------------------------------------------
    @property
    def in_flight(self) -> int:
        return sum(len(w.holding) for w in self.workers.values())

    @property
    def total(self) -> int:
        return len(self.pairs)

    @property
    def completed(self) -> int:
        return self._completed  # kept as results come: asked 20 times a second

    @property
    def dispatched(self) -> int:
        return sum(1 for s in self.pairs.values() if s.dispatched or s.complete)

    @property
    def finished(self) -> bool:
        return self.completed == self.total

    def holder(self, pair_id: str) -> str | None:
        return self.pairs[pair_id].worker

    # -- internals -------------------------------------------------------------------------
    def _free_workers(self, now: float) -> list[WorkerState]:
        return [w for w in self.workers.values()
                if len(w.holding) < w.capacity and now - w.last_seen <= self.worker_timeout_s]

    def _pick_worker(self, grippers: frozenset[str], now: float) -> WorkerState | None:
        # Least loaded first, then by name, so the choice is deterministic.
        able = [w for w in self._free_workers(now) if w.grippers >= grippers]
        return min(able, key=lambda w: (len(w.holding) / w.capacity, w.name), default=None)

    def _release(self, worker: WorkerState) -> list[str]:
        requeued = []
        for pair_id in sorted(worker.holding, key=lambda p: self.pairs[p].seq, reverse=True):
            state = self.pairs[pair_id]
            state.worker = None
            if not state.complete:
                state.attempt += 1
                self._queue.appendleft(pair_id)
                requeued.append(pair_id)
        worker.holding.clear()
        self.redispatched += len(requeued)
        return list(reversed(requeued))
