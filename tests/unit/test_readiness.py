"""Readiness by announcement (grasp_eval_core.ready): a publisher waits for the nodes it
names and for every announced subscriber of its topic, and an anonymous subscriber never
stands in for a named node."""
from __future__ import annotations

from grasp_eval_core.ready import subscribes_to, waiting_for

RECORDER = ("/grasp_eval/*", "/tf", "/tf_static")


def test_patterns_match_topics_as_the_recorder_records_them() -> None:
    assert subscribes_to(RECORDER, "/grasp_eval/estimates")
    assert subscribes_to(RECORDER, "/tf") and not subscribes_to(RECORDER, "/tf_extra")
    assert not subscribes_to(RECORDER, "/dope/pose_soup")
    assert not subscribes_to([], "/grasp_eval/estimates")


def test_a_required_node_that_has_not_announced_itself_is_waited_for() -> None:
    announced = {"grasp_eval_recorder": RECORDER}
    missing = waiting_for("/grasp_eval/estimates", 5, announced,
                          ["grasp_eval_recorder", "grasp_eval_metrics"])
    # five anonymous subscribers (a Foxglove relay, ...) do not stand in for the metrics node
    assert missing == ["grasp_eval_metrics to announce itself"]


def test_the_publisher_waits_for_every_announced_subscriber_of_its_topic() -> None:
    announced = {"grasp_eval_recorder": RECORDER,
                 "grasp_eval_metrics": ("/grasp_eval/estimates", "/grasp_eval/trial_results"),
                 "grasp_eval_run": ("/grasp_eval/run_status",)}
    assert waiting_for("/grasp_eval/estimates", 1, announced) == [
        "/grasp_eval/estimates to reach 2 announced subscribers "
        "(grasp_eval_metrics, grasp_eval_recorder; matched 1)"]
    assert waiting_for("/grasp_eval/estimates", 2, announced, ["grasp_eval_metrics"]) == []
    assert waiting_for("/grasp_eval/run_status", 2, announced) == []  # recorder and monitor
    assert waiting_for("/grasp_eval/run_status", 1, announced) != []
    assert waiting_for("/somewhere/else", 0, announced) == []  # nobody announced it
