"""The metrics node's acknowledgements (/grasp_eval/trials_recorded): a trial is acknowledged
once its row is in the table (flushed), an errored result once it is counted, and a duplicate
result again (a bridge that re-ran a trial must learn it is recorded). The node runs in this
process and its callbacks are called directly: no DDS timing is involved."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from grasp_eval_core.trials import PosePair, read_trials

K = np.array([[1066.8, 0.0, 312.99], [0.0, 1067.5, 241.31], [0.0, 0.0, 1.0]])


@pytest.fixture
def metrics(tmp_path: Path):
    import rclpy

    from metrics_node.node import MetricsNode

    rclpy.init(args=["metrics", "--ros-args", "-p", "run_id:=r",
                     "-p", f"trials_csv:={tmp_path / 'trials.csv'}"])
    node = MetricsNode()
    sent: list = []
    node.pub_recorded.publish = sent.append  # what would go out, in order
    try:
        yield node, sent, tmp_path / "trials.csv"
    finally:
        node.writer.close()
        node.destroy_node()
        rclpy.try_shutdown()


def result(obj_id: int, gripper: str, ok: bool = True):
    from grasp_eval_msgs.msg import GraspTrialResult
    from grasp_eval_ros.messages import pose_estimate_msg

    row = PosePair(estimator="est", dataset="ycbv", scene_id=48, im_id=1, obj_id=obj_id, gt_id=0,
                   score=0.9, visib_fract=0.8, gt_R=np.eye(3), gt_t=[0.0, 0.0, 800.0],
                   est_R=np.eye(3), est_t=[2.0, 0.0, 805.0])
    est = pose_estimate_msg(row, K, run_id="r", seq=obj_id, grippers=[gripper])
    msg = GraspTrialResult()
    msg.run_id, msg.pose_pair_id, msg.trial_id = "r", est.pose_pair_id, str(row.id.trial(gripper))
    msg.gripper, msg.pose_pair = gripper, est
    msg.estimator, msg.dataset, msg.scene_id, msg.im_id, msg.obj_id = "est", "ycbv", 48, 1, obj_id
    msg.status = GraspTrialResult.STATUS_OK if ok else GraspTrialResult.STATUS_ERROR
    msg.success, msg.error = ok, "" if ok else "RuntimeError: boom"
    return msg


def acked(sent: list) -> list[tuple[str, str, bool]]:
    return [t for m in sent for t in zip(m.pose_pair_ids, m.grippers, m.errored)]


def test_recorded_errored_and_duplicate_results_are_acknowledged(metrics) -> None:
    node, sent, csv = metrics
    first = result(2, "parallel")
    node._on_result(first)
    assert acked(sent) == [("est/ycbv/48/1/2/0", "parallel", False)]
    assert [r.obj_id for r in read_trials(csv)] == [2]  # in the table by the time it is acked
    assert sent[0].run_id == "r"

    node._on_result(first)  # the same trial again (re-run): not written twice, acked again
    assert acked(sent)[1:] == [("est/ycbv/48/1/2/0", "parallel", False)]
    assert len(read_trials(csv)) == 1

    node._on_result(result(5, "underactuated", ok=False))  # could not run: counted, acked
    assert acked(sent)[2:] == [("est/ycbv/48/1/5/0", "underactuated", True)]
    assert len(read_trials(csv)) == 1 and len(node.errored) == 1

    other = result(3, "parallel")
    other.run_id = "another run"
    node._on_result(other)  # not this run's: neither recorded nor acknowledged
    assert len(sent) == 3


def test_errored_trials_are_still_counted_after_a_restart(metrics) -> None:
    # The bridge does not send an acknowledged errored trial again, so a metrics node
    # restarted mid-run must find it in the log beside the table, not lose it.
    from metrics_node.node import MetricsNode

    node, sent, csv = metrics
    node._on_result(result(5, "underactuated", ok=False))
    node._on_result(result(5, "underactuated", ok=False))  # the same error again: once
    node._on_result(result(2, "parallel"))
    node.writer.close()
    node.destroy_node()

    again = MetricsNode()
    try:
        failed = {str(t) for t in again.errored}
        assert failed == {"est/ycbv/48/1/5/0/underactuated"}
        assert again.expected == set(again.rows) | again.errored and len(again.rows) == 1
        again._dirty = True
        out: list = []
        again.pub_summary.publish = out.append
        again._publish_summary()
        assert (out[0].trials_done, out[0].trials_errored) == (2, 1)
        # A later run retries it; once it succeeds it is no longer counted as errored.
        again._on_result(result(5, "underactuated", ok=True))
        assert again.errored == set() and len(read_trials(csv)) == 2
    finally:
        again.writer.close()
        again.destroy_node()


def test_a_foreign_message_with_an_impossible_id_is_refused_not_fatal(metrics) -> None:
    node, sent, csv = metrics
    bad_pair = result(2, "parallel")
    bad_pair.pose_pair.estimator = ""  # no estimator: no pose pair id can name it
    node._on_result(bad_pair)
    bad_gripper = result(3, "parallel")
    bad_gripper.gripper = "par/allel"
    node._on_result(bad_gripper)
    assert [e for _, _, e in acked(sent)] == [True, True]  # answered, so nobody waits
    assert read_trials(csv) == [] and node.errored == set()
