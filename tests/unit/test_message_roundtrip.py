"""A pose pair survives PoseEstimate (and its CDR) with score and visib_fract as given:
a negative score (estimators may give logits) stays negative, a missing one stays missing."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from grasp_eval_core.ids import PosePairId
from grasp_eval_core.trials import PosePair

K = np.array([[1066.8, 0.0, 312.99], [0.0, 1067.5, 241.31], [0.0, 0.0, 1.0]])


def pair(score: float | None, visib_fract: float | None) -> PosePair:
    R = Rotation.from_euler("xyz", [10.0, -20.0, 30.0], degrees=True).as_matrix()
    return PosePair(estimator="est", dataset="ycbv", scene_id=48, im_id=1, obj_id=2, gt_id=0,
                    score=score, visib_fract=visib_fract, gt_R=R,
                    gt_t=[10.0, -20.0, 800.0], est_R=R, est_t=[12.0, -19.0, 805.0])


def round_trip(row: PosePair) -> PosePair:
    """PosePair -> PoseEstimate -> CDR bytes -> PoseEstimate -> PosePair."""
    from rclpy.serialization import deserialize_message, serialize_message

    from grasp_eval_msgs.msg import PoseEstimate
    from grasp_eval_ros.messages import pose_estimate_msg, pose_pair_from_msg

    msg = pose_estimate_msg(row, K, run_id="r", seq=0, grippers=["parallel"])
    return pose_pair_from_msg(deserialize_message(serialize_message(msg), PoseEstimate))


@pytest.mark.parametrize("score", [-3.25, -1.0, -1e-9, 0.0, 0.5, 7.0])
def test_given_score_of_any_sign_survives(score: float) -> None:
    assert round_trip(pair(score, 0.8)).score == score


def test_missing_score_and_visib_fract_stay_missing() -> None:
    from grasp_eval_ros.messages import pose_estimate_msg

    msg = pose_estimate_msg(pair(None, None), K, run_id="r", seq=0, grippers=["parallel"])
    assert math.isnan(msg.score) and msg.visib_fract == -1.0  # the documented sentinels
    back = round_trip(pair(None, None))
    assert back.score is None and back.visib_fract is None


@pytest.mark.parametrize("visib_fract", [0.0, 0.25, 1.0])
def test_visib_fract_in_range_survives(visib_fract: float) -> None:
    assert round_trip(pair(0.9, visib_fract)).visib_fract == visib_fract


def test_the_rest_of_the_pair_survives() -> None:
    row = pair(-2.0, 0.5)
    assert round_trip(row) == row


def test_the_message_names_the_pair_by_its_id() -> None:
    from grasp_eval_ros.messages import pose_estimate_msg

    msg = pose_estimate_msg(pair(0.5, 0.5), K, run_id="r", seq=0, grippers=["parallel"])
    assert msg.pose_pair_id == "est/ycbv/48/1/2/0" == str(pair(0.5, 0.5).id)
    assert PosePairId.parse(msg.pose_pair_id) == round_trip(pair(0.5, 0.5)).id


def test_trials_recorded_survives_cdr() -> None:
    """The metrics node's acknowledgement: parallel arrays, as the bridge reads them."""
    from rclpy.serialization import deserialize_message, serialize_message

    from grasp_eval_msgs.msg import TrialsRecorded

    msg = TrialsRecorded()
    msg.run_id = "r"
    msg.pose_pair_ids = ["est/ycbv/48/1/2/0", "est/ycbv/48/1/5/0"]
    msg.grippers, msg.errored = ["parallel", "underactuated"], [False, True]
    back = deserialize_message(serialize_message(msg), TrialsRecorded)
    assert (back.run_id, list(back.pose_pair_ids), list(back.grippers), list(back.errored)) == \
           ("r", msg.pose_pair_ids, msg.grippers, [False, True])
