"""The bridge's pair sources: where its pose pairs come from (the bridge is node.py).

A source is composed into the one BridgeNode: the bridge declares its own parameters and
creates its publishers, then calls ``source.attach(bridge)``; the source declares its own
parameters (one frozen dataclass, params.py), creates what it needs on the bridge's node,
queues pose pairs with ``bridge.add_pair``/``bridge.add_message`` and ends its input with
``bridge.close_input()``. Live mode's source is live_source.py.
"""
from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING

from grasp_eval_core.errors import InputError
from grasp_eval_core.pose_pairs import camera_k, pose_pairs_from_results
from grasp_eval_ros.params import declare
from grasp_eval_ros.topics import TOPIC_ESTIMATES

from .params import DatasetSourceParams, ReplaySourceParams
from .replay import release_due, replay_queue

if TYPE_CHECKING:
    from .node import BridgeNode


class PairSource:
    """What the bridge needs of a source of pose pairs (the defaults: nothing to add)."""

    def attach(self, bridge: "BridgeNode") -> None:
        """Declare the source's parameters, set up on the bridge's node, queue pairs."""
        raise NotImplementedError

    def progress(self) -> str:
        """A line of progress for RunStatus.message ("" = the bridge's own)."""
        return ""

    def close(self) -> None:
        """The bridge is going away (every way out of its main loop)."""


class DatasetSource(PairSource):
    """Dataset mode: every matched GT instance of every BOP results file, in order."""

    def attach(self, bridge: "BridgeNode") -> None:
        p = declare(bridge, DatasetSourceParams)
        if bridge.dataset is None:
            raise InputError("dataset mode needs a BOP dataset (parameter dataset)", source="dataset")
        pairs, sources = pose_pairs_from_results(
            bridge.dataset, [Path(r) for r in p.results], min_visib=bridge.params.min_visib,
            on_bad_row=p.on_bad_row, ortho_tol=p.ortho_tol, estimators=list(p.estimators) or None)
        log = bridge.get_logger()
        for s in sources:
            log.info(f"{s.path.name}: estimator {s.estimator!r}: {s.read.summary()}; {s.match_summary}")
            for line, problem in s.read.skipped:
                log.warning(f"{s.path}:{line}: skipped: {problem}")
        if p.limit > 0:
            pairs = pairs[: p.limit]
        for row in pairs:
            bridge.add_pair(row, camera_k(bridge.dataset, row))
        resumed = sum(1 for s in bridge.dispatcher.pairs.values() if s.complete)
        log.info(f"{len(pairs)} pose pairs x {len(bridge.params.grippers)} grippers"
                 + (f"; {resumed} pose pairs already done (resumed)" if resumed else ""))
        bridge.close_input()


class ReplaySource(PairSource):
    """Replay mode: the PoseEstimates recorded in a bag, each pose pair once, bit for bit,
    at `rate` times the recorded pace (0: as fast as the workers go)."""

    def attach(self, bridge: "BridgeNode") -> None:
        from grasp_eval_ros.bag import read_ros_messages  # rosbags: only in replay mode

        self.bridge = bridge
        self.params = p = declare(bridge, ReplaySourceParams)
        if not p.replay_from:
            raise InputError("replay mode needs the bag segments to play (parameter replay_from)",
                             source="replay_from")
        recorded = ((log_time, msg) for segment in p.replay_from
                    for _, _, log_time, msg in read_ros_messages(segment, [TOPIC_ESTIMATES]))
        self.queue = replay_queue(recorded)
        if not self.queue:
            raise InputError(f"the bag holds no {TOPIC_ESTIMATES} to replay", source=p.replay_from[0])
        self.t_first = self.queue[0][1]
        self.started: float | None = None
        bridge.get_logger().info(f"replaying {len(self.queue)} pose pairs from "
                                 f"{len(p.replay_from)} bag segment(s)")
        if p.rate <= 0:
            self._release(float("inf"))
        else:
            bridge.create_timer(0.05, self._paced)

    def _paced(self) -> None:
        if not self.bridge.running:  # the recorded clock starts with the run
            return
        if self.started is None:
            self.started = time.monotonic()
        self._release((time.monotonic() - self.started) * self.params.rate)

    def _release(self, elapsed_recorded_s: float) -> None:
        for msg in release_due(self.queue, self.t_first, elapsed_recorded_s):
            self.bridge.add_message(msg)
        if not self.queue:
            self.bridge.close_input()


def make_source(name: str) -> PairSource:
    """The source called `name` (the bridge's parameter `source`)."""
    if name == "dataset":
        return DatasetSource()
    if name == "replay":
        return ReplaySource()
    if name == "live":
        from .live_source import LiveSource  # PIL and the camera messages: only live mode

        return LiveSource()
    raise InputError(f"unknown source {name!r}: expected dataset, live or replay", source="source")
