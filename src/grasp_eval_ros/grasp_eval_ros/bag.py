"""Reading (and repairing) grasp_eval bags: rosbag2 directories with MCAP storage.

A bag is what `grasp_eval.recorder --bag <dir>` writes: `<dir>/<dir>.mcap` (rosbags names
the file after its directory), `metadata.yaml` (rosbag2 version 9), `run.json` (the run's
parameters and seed, given by `--metadata-json`) and `recorder_stats.json`. In a run the
recorder writes such a bag per (re)start into `bags/<run>/.segment_<k>/`, and run_bag.py
merges it into the run directory, itself a bag: `<run>_<k>.mcap` files listed in one
`metadata.yaml`, beside the run's `run.json`; the segment's stats go to
`logs/recorder_stats_<k>.json` (dropped when the run has no `logs/`).

The typestore knows Jazzy's standard messages plus the interface packages of this
workspace (grasp_eval_msgs, tf2_msgs), read from their `.msg` files, so every recorded
topic decodes without the ROS message packages being importable. rclpy is imported only by
`read_ros_messages`, the helper that builds real message objects for replay.
"""
from __future__ import annotations

import functools
import json
import os
import re
import shutil
import struct
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

from grasp_eval_core.errors import InputError

# The run's parameters: a custom_data key of metadata.yaml, a topic and a file beside the MCAP.
RUN_INFO_KEY = "grasp_eval.run_info"
RUN_INFO_TOPIC = "/grasp_eval/run_info"
RUN_INFO_FILE = "run.json"
STATS_FILE = "recorder_stats.json"

_REPO_ROOT = Path(__file__).resolve().parents[3]
# Our own interface packages, found in the colcon install space or (fresh clone, nothing
# built yet) in the sources: the .msg text is the same.
_OWN_PACKAGES = ("grasp_eval_msgs", "tf2_msgs")
_SOURCE_MSG_DIRS = {"grasp_eval_msgs": _REPO_ROOT / "src" / "grasp_eval_msgs" / "msg"}
_TYPE_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_]*/msg/[A-Za-z][A-Za-z0-9_]*$")


def _share_dirs() -> list[Path]:
    """`share/` directories of the ament prefixes, the workspace's install space first."""
    dirs = [_REPO_ROOT / "ros2_ws" / "install" / "share"]
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            dirs.append(Path(prefix) / "share")
    seen: list[Path] = []
    for d in dirs:
        if d not in seen and d.is_dir():
            seen.append(d)
    return seen


def find_msg_file(msgtype: str) -> Path | None:
    """The `.msg` file of `pkg/msg/Name` on the ament prefixes (or our sources), if any."""
    if not _TYPE_RE.match(msgtype):
        return None
    pkg, _, name = msgtype.split("/")
    for share in _share_dirs():
        path = share / pkg / "msg" / f"{name}.msg"
        if path.is_file():
            return path
    src = _SOURCE_MSG_DIRS.get(pkg)
    if src is not None and (src / f"{name}.msg").is_file():
        return src / f"{name}.msg"
    return None


def _register_msg_files(typestore: Any, msgtypes: Iterable[str]) -> None:
    """Register `msgtypes` (and, recursively, the types they use) from their .msg files."""
    from rosbags.typesys import get_types_from_msg

    pending = [t for t in msgtypes if t not in typestore.fielddefs]
    types: dict[str, Any] = {}
    while pending:
        msgtype = pending.pop()
        if msgtype in types or msgtype in typestore.fielddefs:
            continue
        path = find_msg_file(msgtype)
        if path is None:
            raise InputError(f"no .msg definition found for message type {msgtype!r} "
                             "(searched the ament prefixes and the workspace)")
        parsed = get_types_from_msg(path.read_text(encoding="utf-8"), msgtype)
        types.update(parsed)
        # Field types of other packages, or of the same package, that are not known yet.
        for _, (_, fields) in parsed.items():
            for _, fdesc in fields:
                pending.extend(_nested_names(fdesc))
    typestore.register(types)


def _nested_names(fdesc: Any) -> list[str]:
    """Message type names referenced by one rosbags field description."""
    from rosbags.typesys.base import Nodetype

    kind, detail = fdesc
    if kind == Nodetype.NAME:
        return [detail]
    if kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
        return _nested_names(detail[0])
    return []


def _own_msgtypes() -> list[str]:
    """Every message type of our interface packages (grasp_eval_msgs, tf2_msgs)."""
    names: set[str] = set()
    for pkg in _OWN_PACKAGES:
        dirs = [share / pkg / "msg" for share in _share_dirs()]
        if pkg in _SOURCE_MSG_DIRS:
            dirs.append(_SOURCE_MSG_DIRS[pkg])
        for d in dirs:
            if d.is_dir():
                names.update(f"{pkg}/msg/{p.stem}" for p in d.glob("*.msg"))
    return sorted(names)


@functools.lru_cache(maxsize=1)
def open_typestore() -> Any:
    """Jazzy's standard types plus grasp_eval_msgs and tf2_msgs, built once per process."""
    from rosbags.typesys import Stores, get_typestore

    typestore = get_typestore(Stores.ROS2_JAZZY)
    _register_msg_files(typestore, _own_msgtypes())
    return typestore


def ensure_type(msgtype: str, typestore: Any | None = None) -> Any:
    """Make sure `msgtype` is in the typestore (reading its .msg file if needed)."""
    typestore = open_typestore() if typestore is None else typestore
    if msgtype not in typestore.fielddefs:
        _register_msg_files(typestore, [msgtype])
    return typestore


def schema_text(msgtype: str, typestore: Any | None = None) -> str:
    """ros2msg schema text: the type's definition with its dependencies appended."""
    typestore = ensure_type(msgtype, typestore)
    text, _ = typestore.generate_msgdef(msgtype, ros_version=2)
    return text


def _check_bag_dir(bag_dir: Path | str) -> Path:
    path = Path(bag_dir)
    if not (path / "metadata.yaml").is_file():
        hint = " (a recorder killed mid-run? try grasp_eval_ros.bag.repair)" if any(
            path.glob("*.mcap")) else ""
        raise InputError(f"not a rosbag2 directory: no metadata.yaml{hint}", source=str(path))
    return path


def _register_bag_types(reader: Any, typestore: Any) -> None:
    """Types of a bag that our typestore lacks, taken from the schemas stored in the bag."""
    from rosbags.typesys import get_types_from_msg

    types: dict[str, Any] = {}
    for conn in reader.connections:
        if conn.msgtype not in typestore.fielddefs and conn.msgdef.data:
            types.update(get_types_from_msg(conn.msgdef.data, conn.msgtype))
    if types:
        typestore.register(types)


def read_messages(bag_dir: Path | str, topics: Iterable[str] | None = None
                  ) -> Iterator[tuple[str, str, int, Any]]:
    """Yield (topic, msgtype, log_time_ns, message) in log-time order.

    Messages are rosbags' plain dataclasses (fields as attributes, arrays as numpy).
    """
    from rosbags.highlevel import AnyReader

    path = _check_bag_dir(bag_dir)
    typestore = open_typestore()
    wanted = None if topics is None else set(topics)
    with AnyReader([path], default_typestore=typestore) as reader:
        _register_bag_types(reader, typestore)
        conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
        for conn, log_time, raw in reader.messages(connections=conns):
            yield conn.topic, conn.msgtype, log_time, typestore.deserialize_cdr(raw, conn.msgtype)


def read_raw(bag_dir: Path | str, topics: Iterable[str] | None = None
             ) -> Iterator[tuple[str, str, int, bytes]]:
    """Yield (topic, msgtype, log_time_ns, CDR bytes) in log-time order."""
    from rosbags.highlevel import AnyReader

    path = _check_bag_dir(bag_dir)
    wanted = None if topics is None else set(topics)
    with AnyReader([path], default_typestore=open_typestore()) as reader:
        conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
        for conn, log_time, raw in reader.messages(connections=conns):
            yield conn.topic, conn.msgtype, log_time, bytes(raw)


def ros_message_class(msgtype: str) -> type:
    """The rclpy message class of `pkg/msg/Name` (needs the ROS packages importable)."""
    import importlib

    if not _TYPE_RE.match(msgtype):
        raise InputError(f"not a ROS 2 message type name: {msgtype!r}")
    pkg, _, name = msgtype.split("/")
    try:
        return getattr(importlib.import_module(f"{pkg}.msg"), name)
    except (ImportError, AttributeError) as exc:
        raise InputError(f"message type {msgtype!r} is not importable here ({exc})") from None


def read_ros_messages(bag_dir: Path | str, topics: Iterable[str] | None = None
                      ) -> Iterator[tuple[str, str, int, Any]]:
    """Like `read_messages`, but as real rclpy message objects (for replay into a graph)."""
    from rclpy.serialization import deserialize_message

    classes: dict[str, type] = {}
    for topic, msgtype, log_time, raw in read_raw(bag_dir, topics):
        cls = classes.get(msgtype) or classes.setdefault(msgtype, ros_message_class(msgtype))
        yield topic, msgtype, log_time, deserialize_message(raw, cls)


def topic_counts(bag_dir: Path | str) -> dict[str, int]:
    """Messages per topic, from metadata.yaml."""
    import yaml

    path = _check_bag_dir(bag_dir)
    info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counts: dict[str, int] = {}
    for entry in info.get("topics_with_message_count") or []:
        name = entry["topic_metadata"]["name"]
        counts[name] = counts.get(name, 0) + int(entry["message_count"])
    return counts


def run_info(bag_dir: Path | str) -> dict:
    """The run parameters stored in the bag: run.json, else metadata.yaml's custom_data,
    else the /grasp_eval/run_info topic; {} if the bag holds none."""
    import yaml

    path = Path(bag_dir)
    if (path / RUN_INFO_FILE).is_file():
        try:
            return json.loads((path / RUN_INFO_FILE).read_text())
        except json.JSONDecodeError as exc:
            raise InputError(f"run info is not valid JSON: {exc.msg}", source=str(path / RUN_INFO_FILE),
                             line=exc.lineno) from None
    path = _check_bag_dir(path)
    info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    custom = info.get("custom_data") or {}
    if RUN_INFO_KEY in custom:
        return json.loads(custom[RUN_INFO_KEY])
    for _, _, _, msg in read_messages(path, [RUN_INFO_TOPIC]):
        return json.loads(msg.data)
    return {}


# --- repair ------------------------------------------------------------------------------

def _salvage_mcap(mcap_path: Path, stopped: dict[str, str]) -> Iterator[Any]:
    """Yield every complete Schema, Channel and Message record of a (possibly truncated)
    MCAP file, in file order; `stopped[file name]` says why reading ended."""
    from mcap.exceptions import McapError
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader

    stopped[mcap_path.name] = "end of file"
    with open(mcap_path, "rb") as f:
        reader = StreamReader(f, skip_magic=False, emit_chunks=False)
        try:
            for record in reader.records:
                if isinstance(record, (Schema, Channel, Message)):
                    yield record
        except (McapError, EOFError, ValueError, struct.error, OSError) as exc:
            # A truncated chunk or record: everything before it was kept.
            stopped[mcap_path.name] = f"{type(exc).__name__}: {exc}"


def _qos_of(channel: Any) -> list:
    """The offered QoS profiles stored in a rosbag2 MCAP channel's metadata."""
    from rosbags.rosbag2.storage_mcap import get_qos

    text = channel.metadata.get("offered_qos_profiles", "")
    if not text:
        return []
    from io import BytesIO

    from rosbags.rosbag2.storage_mcap import write_string

    buf = BytesIO()
    write_string(buf, "offered_qos_profiles")
    write_string(buf, text)
    try:
        return get_qos(buf.getvalue())
    except Exception:  # an unreadable QoS string is not worth losing the bag over
        return []


def repair(bag_dir: Path | str, out_dir: Path | str | None = None) -> dict:
    """Make a readable bag out of one whose recorder died (no metadata.yaml, truncated MCAP).

    Every complete message of the MCAP file(s) is rewritten into a fresh bag with a new
    metadata.yaml; run.json and the run info are carried over. With `out_dir` the repaired
    bag goes there; without it the broken files are moved to `<bag_dir>/broken/` and the
    repaired bag replaces them in place. Returns a summary (messages kept per topic, why
    reading stopped).
    """
    from mcap.records import Channel, Schema
    from rosbags.rosbag2 import StoragePlugin, Writer

    src = Path(bag_dir)
    broken = src / "broken"
    in_place = out_dir is None
    if in_place and sorted(broken.glob("*.mcap")):
        # Repaired before: start again from the original files, replace the last repair.
        mcaps = sorted(broken.glob("*.mcap"))
        for p in [*src.glob("*.mcap"), src / "metadata.yaml"]:
            p.unlink(missing_ok=True)
    else:
        mcaps = sorted(src.glob("*.mcap"))
        if not mcaps:
            raise InputError("no .mcap file to repair", source=str(src))
        if in_place:
            broken.mkdir(exist_ok=True)
            for p in [*mcaps, src / "metadata.yaml"]:
                if p.exists():
                    p.replace(broken / p.name)
            mcaps = [broken / p.name for p in mcaps]
    if in_place:
        # rosbags names the MCAP after its directory: build the bag in .repair/<name>/.
        if (src / ".repair").exists():
            shutil.rmtree(src / ".repair")
        dst = src / ".repair" / src.name
        dst.parent.mkdir()
    else:
        dst = Path(out_dir)
        if dst.exists():
            raise InputError("output directory exists already; not overwriting", source=str(dst))

    typestore = open_typestore()
    info = run_info_from_dir(src)
    summary: dict[str, Any] = {"topics": {}, "stopped": {}}
    writer = Writer(dst, version=9, storage_plugin=StoragePlugin.MCAP)
    if info:
        writer.set_custom_data(RUN_INFO_KEY, json.dumps(info, sort_keys=True))
    with writer:
        conns: dict[tuple[str, str], Any] = {}
        for mcap_path in mcaps:
            schemas: dict[int, Any] = {}
            by_channel: dict[int, Any] = {}
            for record in _salvage_mcap(mcap_path, summary["stopped"]):
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    conn = _repair_connection(writer, typestore, conns, record,
                                              schemas.get(record.schema_id))
                    if conn is not None:
                        by_channel[record.id] = conn
                    else:
                        summary.setdefault("skipped", []).append(record.topic)
                else:  # Message (its channel record comes first in a valid MCAP)
                    conn = by_channel.get(record.channel_id)
                    if conn is not None:
                        writer.write(conn, record.log_time, bytes(record.data))
                        summary["topics"][conn.topic] = summary["topics"].get(conn.topic, 0) + 1
    if in_place:
        for p in dst.iterdir():
            p.replace(src / p.name)
        shutil.rmtree(src / ".repair")
    else:
        for name in (RUN_INFO_FILE,):
            if (src / name).is_file():
                shutil.copy2(src / name, dst / name)
    return summary


def _repair_connection(writer: Any, typestore: Any, conns: dict, channel: Any,
                       schema: Any) -> Any:
    """The repaired bag's connection for an MCAP channel (None if its type is unusable)."""
    from rosbags.typesys import get_types_from_msg

    msgtype = schema.name if schema is not None else ""
    key = (channel.topic, msgtype)
    if key in conns:
        return conns[key]
    msgdef = schema.data.decode() if schema is not None else ""
    try:
        if msgtype not in typestore.fielddefs and msgdef:
            typestore.register(get_types_from_msg(msgdef, msgtype))
        rihs01 = typestore.hash_rihs01(msgtype)
    except Exception:  # rosbags raises assorted errors for unparsable definitions
        return None
    conns[key] = writer.add_connection(channel.topic, msgtype, typestore=typestore,
                                       msgdef=msgdef or None, rihs01=rihs01,
                                       offered_qos_profiles=_qos_of(channel))
    return conns[key]


def run_info_from_dir(bag_dir: Path) -> dict:
    """run.json of a bag directory, or {} (used where metadata.yaml may be missing)."""
    path = Path(bag_dir) / RUN_INFO_FILE
    if path.is_file():
        try:
            return json.loads(path.read_text())
        except json.JSONDecodeError:
            return {}
    return {}


def main(argv: list[str] | None = None) -> int:
    """`python -m grasp_eval_ros.bag info DIR` | `python -m grasp_eval_ros.bag repair DIR [--out OUT]`."""
    import argparse
    import sys

    parser = argparse.ArgumentParser(prog="python -m grasp_eval_ros.bag", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="action", required=True)
    info_p = sub.add_parser("info", help="messages per topic and the stored run info")
    info_p.add_argument("bag", type=Path)
    rep_p = sub.add_parser("repair", help="make a bag of a recorder killed mid-run readable")
    rep_p.add_argument("bag", type=Path)
    rep_p.add_argument("--out", type=Path, help="write the repaired bag here (default: in place)")
    args = parser.parse_args(argv)
    try:
        if args.action == "info":
            for topic, n in sorted(topic_counts(args.bag).items()):
                print(f"{topic}  {n}")
            print(json.dumps(run_info(args.bag), indent=2, sort_keys=True))
        else:
            summary = repair(args.bag, args.out)
            for topic, n in sorted(summary["topics"].items()):
                print(f"{topic}  {n}")
            for name, why in summary["stopped"].items():
                print(f"{name}: read until {why}")
    except InputError as exc:
        print(f"grasp_eval_ros.bag: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
