"""Load: a burst of live estimates at a real live graph, and the recorder at 1 kHz.

Reduced versions of ``grasp-eval bench live-burst`` and ``grasp-eval bench recorder``
(grasp_eval.bench_load), with real processes:

* 5000 PoseStamped published as fast as publish() returns on three estimate topics at a
  ``grasp-eval run --live`` graph (recorder, metrics node, one simulator worker, the live
  bridge) playing a 4-frame demo dataset. Every estimate is accounted for exactly once:
  the bridge's counts by reason are exactly the kinds injected, the valid ones are
  evaluated (one trial each in trials.csv), the run ends by itself, the bag holds the
  whole burst, and the bridge's peak RSS stays far below 1.5 GiB.
* A publisher process at 1 kHz for 10 s against the real recorder process: nothing lost,
  nothing duplicated, counted from both ends (publish() calls, the seq numbers read back
  from the closed bag, the recorder's own count).
"""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from grasp_eval.bench_load import live_burst_once, recorder_once

pytestmark = pytest.mark.ros

RSS_LIMIT_MIB = 1536  # loose: the benchmark reports the real figure (about 130 MiB)


def test_burst_of_live_estimates_is_accounted_for_exactly(tmp_path: Path) -> None:
    n = 5000
    res = live_burst_once(tmp_path, n, timeout_s=150)
    assert "error" not in res, res
    assert res["run_code"] == 0 and res["publisher_code"] == 0, res["logs"]
    # The bridge's timers kept playing the camera on time during the burst (4 fps: 250 ms apart).
    assert res["frames_seen"] == res["frames_total"] == 4
    assert 0 <= res["frame_lag_max_s"] < 1.0
    assert res["published"] == res["received"] == n
    assert res["unaccounted"] == 0
    # Each injected kind got the reason it must get, in exactly the injected numbers.
    assert res["as_expected"], (res["expected"], res["rejected"], res["paired"])
    # The 1-scene demo dataset has partly hidden objects and objects in no frame: all kinds.
    assert set(res["expected"]) == {"paired", "duplicate", "unknown_stamp", "malformed",
                                    "unknown_object", "below_min_visib"}
    # The valid ones were evaluated: one trial per pose pair (one gripper), and the run ended.
    assert res["finished"] and res["paired"] == res["pose_pairs_done"] == res["trials_ok"] >= 4
    assert res["recorded_burst"] == n                       # the bag holds the whole burst
    assert 0 < res["bridge_peak_rss_mib"] < RSS_LIMIT_MIB
    # A flood costs counters: at most a few example details per reason are kept.
    stats = json.loads((Path(res["run_dir"]) / "live_stats.json").read_text())
    assert stats["estimates_received"] == stats["paired"] + stats["rejected_total"] == n
    examples = stats["rejected_examples"]
    assert set(examples) == set(res["rejected"])
    assert all(1 <= len(v) <= 3 for v in examples.values())
    assert any("frame_id 'not_the_camera'" in d for d in examples["malformed"])


def test_recorder_keeps_up_with_1khz_counted_from_both_ends(tmp_path: Path) -> None:
    res = recorder_once(tmp_path, seconds=10.0, rate=1000.0)
    assert "error" not in res, res
    assert res["recorder_code"] == 0 and res["all_acked"]
    assert res["sent"] == 10000
    assert res["lost"] == 0 and res["duplicates"] == 0 and res["foreign"] == 0
    assert res["recorded"] == res["in_bag"] == res["recorder_count"] == res["sent"]
    assert res["in_order"]
    assert res["rate_hz"] > 950
    assert 0 < res["recorder_peak_rss_mib"] < RSS_LIMIT_MIB
