"""A run directory is one rosbag2 bag: ``bags/<run>/metadata.yaml`` + ``<run>_<k>.mcap``.

The recorder writes each (re)start of a run into a segment directory of its own
(``bags/<run>/.segment_<k>/``). When it stops, the segment's MCAP file moves up into the run
directory and ``metadata.yaml`` is rewritten to list every segment (rosbag2's split-bag
layout), so ``bags/<run>/`` opens in rosbags, ``ros2 bag info`` and Foxglove as one bag
beside the run's other files (trials.csv, report/, logs/, ...). A segment left behind by a
recorder that was killed is repaired (read up to its last complete chunk) and merged the same
way the next time the run starts or ends.
"""
from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import yaml

METADATA = "metadata.yaml"
SEGMENT_PREFIX = ".segment_"


def next_segment(run_dir: Path) -> Path:
    """Directory for the recorder of this (re)start."""
    k = len(mcap_files(run_dir)) + len(list(run_dir.glob(f"{SEGMENT_PREFIX}*")))
    while (run_dir / f"{SEGMENT_PREFIX}{k}").exists() or (run_dir / f"{run_dir.name}_{k}.mcap").exists():
        k += 1
    return run_dir / f"{SEGMENT_PREFIX}{k}"


def mcap_files(run_dir: Path) -> list[Path]:
    return sorted(run_dir.glob(f"{run_dir.name}_*.mcap"), key=lambda p: int(p.stem.rpartition("_")[2]))


def _info(bag_dir: Path) -> dict[str, Any]:
    return yaml.safe_load((bag_dir / METADATA).read_text())["rosbag2_bagfile_information"]


def merge_segments(run_dir: Path) -> list[str]:
    """Move every finished (or repaired) segment into the run's bag; returns what was done."""
    from grasp_eval_ros.bag import repair

    done = []
    for seg in sorted(run_dir.glob(f"{SEGMENT_PREFIX}*"), key=lambda p: int(p.name[len(SEGMENT_PREFIX):])):
        if not (seg / METADATA).exists():
            if not list(seg.glob("*.mcap")):
                shutil.rmtree(seg)
                continue
            summary = repair(seg)
            done.append(f"repaired {seg.name} (the recorder was cut off): {sum(summary.get('topics', {}).values())} messages kept")
        _absorb(run_dir, seg)
        done.append(f"merged {seg.name}")
    return done


def _absorb(run_dir: Path, seg: Path) -> None:
    """Move one segment into the run's bag. Each step can be cut off (the run script killed)
    and the whole is simply done again next time: a moved file is not moved twice, a listed
    file not listed twice."""
    seg_info = _info(seg)
    k = int(seg.name[len(SEGMENT_PREFIX):])
    name = f"{run_dir.name}_{k}.mcap"
    (src,) = [seg / Path(p).name for p in seg_info["relative_file_paths"]]
    if src.exists() or not (run_dir / name).exists():
        src.rename(run_dir / name)
    for f in seg_info.get("files") or []:
        f["path"] = name
    seg_info["relative_file_paths"] = [name]
    listed = (run_dir / METADATA).exists() and name in _info(run_dir)["relative_file_paths"]
    if not listed:
        if (run_dir / METADATA).exists():
            seg_info = _combine(_info(run_dir), seg_info)
        tmp = run_dir / f".{METADATA}.tmp"
        tmp.write_text(yaml.safe_dump({"rosbag2_bagfile_information": seg_info}, sort_keys=False))
        tmp.replace(run_dir / METADATA)
    stats = seg / "recorder_stats.json"
    if stats.exists():
        stats.replace(run_dir / "logs" / f"recorder_stats_{k}.json") if (run_dir / "logs").is_dir() \
            else stats.unlink()
    shutil.rmtree(seg)


def _combine(a: dict[str, Any], b: dict[str, Any]) -> dict[str, Any]:
    """Metadata of two consecutive segments as one split bag."""
    start = min(a["starting_time"]["nanoseconds_since_epoch"], b["starting_time"]["nanoseconds_since_epoch"])
    end = max(a["starting_time"]["nanoseconds_since_epoch"] + a["duration"]["nanoseconds"],
              b["starting_time"]["nanoseconds_since_epoch"] + b["duration"]["nanoseconds"])
    topics: dict[str, dict[str, Any]] = {}
    for entry in (a.get("topics_with_message_count") or []) + (b.get("topics_with_message_count") or []):
        name = entry["topic_metadata"]["name"]
        if name in topics:
            topics[name]["message_count"] += entry["message_count"]
        else:
            topics[name] = json.loads(json.dumps(entry))
    out = dict(a)
    out["starting_time"] = {"nanoseconds_since_epoch": start}
    out["duration"] = {"nanoseconds": end - start}
    out["message_count"] = a["message_count"] + b["message_count"]
    out["relative_file_paths"] = list(a["relative_file_paths"]) + list(b["relative_file_paths"])
    out["files"] = list(a.get("files") or []) + list(b.get("files") or [])
    out["topics_with_message_count"] = list(topics.values())
    return out
