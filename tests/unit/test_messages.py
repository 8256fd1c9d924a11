"""The interface packages: documented fields, and tf2_msgs with upstream Jazzy's type hash."""
from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from conftest import REPO_ROOT

MSG_DIR = REPO_ROOT / "src" / "grasp_eval_msgs" / "msg"
FIELD = re.compile(r"^\s*([A-Za-z0-9_/\[\]<=]+)\s+([A-Za-z][A-Za-z0-9_]*)\s*(=\s*\S+)?\s*(#.*)?$")


@pytest.mark.parametrize("msg_file", sorted(MSG_DIR.glob("*.msg")), ids=lambda p: p.stem)
def test_every_field_is_commented(msg_file: Path) -> None:
    fields = 0
    for n, line in enumerate(msg_file.read_text().splitlines(), 1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        m = FIELD.match(line)
        assert m, f"{msg_file.name}:{n}: not a field line: {line!r}"
        assert m.group(4) and len(m.group(4)) > 2, f"{msg_file.name}:{n}: field without a comment"
        fields += 1
    assert fields > 0


def test_required_messages_exist() -> None:
    from grasp_eval_msgs.msg import (EvalSummary, EvalSummaryRow, GraspTrialResult,  # noqa: F401
                                     PoseEstimate, TrialMetrics, TrialsRecorded)

    assert EvalSummary().rows == []
    assert TrialsRecorded().pose_pair_ids == [] and TrialsRecorded().errored == []


def test_every_message_file_is_built() -> None:
    """Each .msg file is listed in the package's CMakeLists (else a fresh build lacks it)."""
    cmake = (MSG_DIR.parent / "CMakeLists.txt").read_text()
    assert {p.name for p in MSG_DIR.glob("*.msg")} == set(re.findall(r'"msg/([A-Za-z0-9]+\.msg)"', cmake))


# RIHS01 hash of upstream ROS 2 Jazzy's tf2_msgs/msg/TFMessage. The test also has rosbags'
# Jazzy type store (upstream's definitions, independent of our package and of rosidl)
# compute it, so a wrong constant fails as well.
JAZZY_TFMESSAGE_RIHS01 = "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"


def test_tf2_msgs_type_hash_is_upstream_jazzys() -> None:
    """Our built TFMessage has upstream Jazzy's type hash (so /tf from other ROS 2 nodes and
    tools matches it), and embeds the wheel's geometry_msgs/TransformStamped hash."""
    from ament_index_python.packages import get_package_share_directory
    from rosbags.typesys import Stores, get_typestore

    ours = json.loads((Path(get_package_share_directory("tf2_msgs")) / "msg" / "TFMessage.json").read_text())
    geo = json.loads((Path(get_package_share_directory("geometry_msgs")) / "msg" /
                      "TransformStamped.json").read_text())
    ours_hashes = {h["type_name"]: h["hash_string"] for h in ours["type_hashes"]}
    geo_hashes = {h["type_name"]: h["hash_string"] for h in geo["type_hashes"]}
    assert ours_hashes["geometry_msgs/msg/TransformStamped"] == geo_hashes["geometry_msgs/msg/TransformStamped"]
    assert ours["type_description_msg"]["type_description"]["fields"][0]["name"] == "transforms"
    assert get_typestore(Stores.ROS2_JAZZY).hash_rihs01("tf2_msgs/msg/TFMessage") == JAZZY_TFMESSAGE_RIHS01
    assert ours_hashes["tf2_msgs/msg/TFMessage"] == JAZZY_TFMESSAGE_RIHS01
