"""The run script's judgement that a (re)started bridge is cut off from the graph
(run_graph.bridge_cut_off): what it restarts, and what it must leave waiting."""
from __future__ import annotations

from grasp_eval_msgs.msg import RunStatus

from grasp_eval.run_graph import bridge_cut_off
from grasp_eval_core.ready import METRICS_NODE, MONITOR_NODE, RECORDER_NODE, waiting_for


def _status(state: int, message: str = "") -> RunStatus:
    msg = RunStatus()
    msg.state, msg.message = state, message
    return msg


def test_a_silent_bridge_is_cut_off_only_after_the_limit() -> None:
    starting = _status(RunStatus.STATE_RUNNING)
    # the latest status is the killed bridge's, from before this one started
    assert bridge_cut_off(100.0, 150.0, 90.0, starting, [MONITOR_NODE], 60.0) == ""
    assert "nothing heard from it in the 61 s" in bridge_cut_off(100.0, 161.0, 90.0, starting, [MONITOR_NODE], 60.0)
    assert "nothing heard" in bridge_cut_off(100.0, 161.0, None, None, [], 60.0)
    assert bridge_cut_off(None, 161.0, None, None, [], 60.0) == ""  # not started yet


def test_a_bridge_that_hears_nobody_is_cut_off_one_waiting_for_remote_workers_is_not() -> None:
    deaf = "starting: waiting for " + "; ".join(
        waiting_for("/grasp_eval/estimates", 0, {}, [RECORDER_NODE, METRICS_NODE, MONITOR_NODE]))
    why = bridge_cut_off(100.0, 161.0, 160.5, _status(RunStatus.STATE_STARTING, deaf),
                         [MONITOR_NODE, RECORDER_NODE], 60.0)
    assert why == f"61 s after its start it still waits for {MONITOR_NODE}, {RECORDER_NODE} to announce itself"
    # the metrics node was restarted a moment ago: waiting for it is no sign
    assert bridge_cut_off(100.0, 161.0, 160.5, _status(RunStatus.STATE_STARTING,
                          f"starting: waiting for {METRICS_NODE} to announce itself"),
                          [MONITOR_NODE, RECORDER_NODE], 60.0) == ""
    remote = "starting: waiting for simulator workers (2 of 3)"
    assert bridge_cut_off(100.0, 900.0, 899.5, _status(RunStatus.STATE_STARTING, remote),
                          [MONITOR_NODE, RECORDER_NODE, METRICS_NODE], 60.0) == ""
    running = _status(RunStatus.STATE_RUNNING, f"{MONITOR_NODE} to announce itself")
    assert bridge_cut_off(100.0, 900.0, 899.5, running, [MONITOR_NODE], 60.0) == ""
