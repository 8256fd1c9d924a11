"""The interface packages: documented fields, and tf2_msgs identical to upstream's."""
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
                                     PoseEstimate, TrialMetrics)

    assert EvalSummary().rows == []


def test_tf2_msgs_type_hash_is_built_from_the_real_geometry_msgs() -> None:
    """Our TFMessage has upstream's definition; its RIHS01 hash embeds the wheel's
    geometry_msgs/TransformStamped description, so both must agree."""
    from ament_index_python.packages import get_package_share_directory

    ours = json.loads((Path(get_package_share_directory("tf2_msgs")) / "msg" / "TFMessage.json").read_text())
    geo = json.loads((Path(get_package_share_directory("geometry_msgs")) / "msg" /
                      "TransformStamped.json").read_text())
    ours_hashes = {h["type_name"]: h["hash_string"] for h in ours["type_hashes"]}
    geo_hashes = {h["type_name"]: h["hash_string"] for h in geo["type_hashes"]}
    assert ours_hashes["geometry_msgs/msg/TransformStamped"] == geo_hashes["geometry_msgs/msg/TransformStamped"]
    assert ours["type_description_msg"]["type_description"]["fields"][0]["name"] == "transforms"
    # The hash of tf2_msgs/msg/TFMessage in ROS 2 Jazzy.
    assert ours_hashes["tf2_msgs/msg/TFMessage"].startswith("RIHS01_")
