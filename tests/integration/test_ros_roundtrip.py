"""Two real processes over real DDS (loopback, this session's domain): one publishes
PoseEstimates, the other answers each with a GraspTrialResult. Every message must arrive
exactly once and unchanged, field by field."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

PROCS = Path(__file__).parent / "procs"
N = 200

pytestmark = pytest.mark.ros


def test_pose_estimates_and_trial_results_arrive_once_field_by_field(tmp_path: Path) -> None:
    pub_out, resp_out = tmp_path / "publisher.json", tmp_path / "responder.json"
    responder = subprocess.Popen([sys.executable, str(PROCS / "trial_responder.py"), str(N), str(resp_out)])
    publisher = subprocess.Popen([sys.executable, str(PROCS / "estimate_publisher.py"), str(N), str(pub_out)])
    assert publisher.wait(timeout=120) == 0
    assert responder.wait(timeout=120) == 0

    sent = json.loads(pub_out.read_text())["sent"]
    results = json.loads(pub_out.read_text())["results"]
    received = json.loads(resp_out.read_text())["received"]

    # Every estimate arrived once, unchanged (all fields, nested ones included).
    assert len(received) == N
    assert sorted(m["seq"] for m in received) == list(range(N))
    by_seq = {m["seq"]: m for m in received}
    for msg in sent:
        assert by_seq[msg["seq"]] == msg
    # Every reply arrived once, and carries the ids and values of its estimate.
    assert len(results) == N
    assert sorted(r["seq"] for r in results) == list(range(N))
    for r in results:
        est = sent[r["seq"]]
        assert r["pose_pair_id"] == est["pose_pair_id"]
        assert r["trial_id"] == est["pose_pair_id"] + "/parallel"
        assert (r["scene_id"], r["im_id"], r["obj_id"], r["gt_id"]) == (
            est["scene_id"], est["im_id"], est["obj_id"], est["gt_id"])
        assert r["header"]["stamp"] == est["header"]["stamp"]
        assert r["success"] == (est["seq"] % 2 == 0)
        assert r["fail_stage"] == ("" if r["success"] else "slipped_on_lift")
        assert r["final_deviation"] == est["estimate"]["position"]["x"]
        assert r["planned_hand_pose"] == est["estimate"]
        assert r["final_object_pose"] == est["ground_truth"]
