"""The replay bridge: a BridgeNode whose pose pairs are the PoseEstimates recorded in a bag.

Started by ``grasp-eval replay`` (``replay.py``, which also holds the pure part: which
recorded messages are played, in what order and when) as one node of a fresh graph.

Run: python -m grasp_eval.replay_node --ros-args -p replay_from:="['bags/<run>/<run>_0.mcap']" \
        -p dataset:=DIR -p rate:=0.0
"""
from __future__ import annotations

import sys
import time

from grasp_eval_msgs.msg import RunStatus
from grasp_eval_core.bop import BopDataset
from grasp_eval_core.errors import InputError
from pose_estimate_bridge.node import BridgeNode
from pose_estimate_bridge.node import main as bridge_main
from pose_estimate_bridge.ros_common import TOPIC_ESTIMATES

from .bag import read_ros_messages
from .replay import release_due, replay_queue


class ReplayBridgeNode(BridgeNode):
    """The bridge in replay mode.

    Parameters (besides BridgeNode's): replay_from, the bag segments to read the recorded
    /grasp_eval/estimates from; rate, X times the recorded pace (0: as fast as possible).
    """

    def load_pairs(self) -> None:
        self.dataset = BopDataset(self.dataset_dir) if self.dataset_dir else None
        segments = list(self.declare_parameter("replay_from", [""]).value)
        self.rate = float(self.declare_parameter("rate", 0.0).value)
        recorded = ((log_time, msg) for segment in segments if segment
                    for _, _, log_time, msg in read_ros_messages(segment, [TOPIC_ESTIMATES]))
        self.queue = replay_queue(recorded)
        if not self.queue:
            raise InputError("the bag holds no /grasp_eval/estimates to replay", source=segments[0])
        self.t_first = self.queue[0][1]
        self.started: float | None = None
        self.get_logger().info(f"replaying {len(self.queue)} pose pairs from {len(segments)} bag segment(s)")
        if self.rate <= 0:
            self._release(float("inf"))
        else:
            self.create_timer(0.05, self._paced)

    def _paced(self) -> None:
        if self.state != RunStatus.STATE_RUNNING:  # the clock starts with the run
            return
        if self.started is None:
            self.started = time.monotonic()
        self._release((time.monotonic() - self.started) * self.rate)

    def _release(self, elapsed_recorded_s: float) -> None:
        for msg in release_due(self.queue, self.t_first, elapsed_recorded_s):
            self.add_message(msg)
        if not self.queue:
            self.input_done = True


def main(argv: list[str] | None = None) -> int:
    """Entry point: the bridge's main loop with the replay node."""
    return bridge_main(argv, node_class=ReplayBridgeNode)


if __name__ == "__main__":
    sys.exit(main())
