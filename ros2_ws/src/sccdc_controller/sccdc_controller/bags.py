"""Bags of the stack: standard rosbag2 directories written and read with ``rosbags``.

A recording is a directory of splits, each a complete rosbag2 bag (``metadata.yaml`` plus
one ``.mcap`` or ``.db3`` file) that ``ros2 bag info``/``play`` read elsewhere::

    BAG/000/metadata.yaml, BAG/000/000_0.mcap
    BAG/001/...
    BAG/recording.json     written at the end: counts and the sequence-number check

Splits bound what a killed recorder loses to the split being written (``rosbags`` keeps
a split's data in memory until it is closed). Every connection embeds its message
definition, so any rosbag2 reader decodes our messages without our build. A path that
holds ``metadata.yaml`` itself is read as a single bag.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

SCCDC_TYPES = ("PlantState", "EsoEstimate", "ControlCommand", "ConstraintStatus")
TYPE_OF_TOPIC = {
    "/plant/state": "sccdc_msgs/msg/PlantState",
    "/eso/estimate": "sccdc_msgs/msg/EsoEstimate",
    "/controller/command": "sccdc_msgs/msg/ControlCommand",
    "/controller/status": "sccdc_msgs/msg/ConstraintStatus",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    "/clock": "rosgraph_msgs/msg/Clock",
}


class BagError(ValueError):
    """A bag cannot be read; the message names the file."""


def msg_definitions() -> dict[str, str]:
    """``{type name: .msg text}`` of sccdc_msgs, from the installed package share."""
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

    try:
        share = Path(get_package_share_directory("sccdc_msgs"))
    except PackageNotFoundError:
        raise BagError("sccdc_msgs is not installed (run bin/bootstrap); cannot write bags") from None
    return {f"sccdc_msgs/msg/{name}": (share / "msg" / f"{name}.msg").read_text(encoding="utf-8")
            for name in SCCDC_TYPES}


def writer_typestore() -> Any:
    """A Jazzy typestore with our messages registered (for writing with definitions)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    types: dict[str, Any] = {}
    for name, text in msg_definitions().items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store


def splits(path: str | Path) -> list[Path]:
    """The rosbag2 directories of a recording, in order."""
    p = Path(path)
    if not p.exists():
        raise BagError(f"{p}: no such bag")
    if (p / "metadata.yaml").exists():
        return [p]
    found = sorted(d for d in p.iterdir() if d.is_dir() and (d / "metadata.yaml").exists())
    if not found:
        raise BagError(f"{p}: no rosbag2 split found (no metadata.yaml in it or its subdirectories)")
    return found


def _open(split: Path) -> Any:
    from rosbags.highlevel import AnyReader

    try:
        reader = AnyReader([split])
        reader.open()
    except Exception as exc:  # rosbags raises many kinds on damaged files
        raise BagError(f"{split}: cannot open bag: {exc}") from None
    return reader


def messages(path: str | Path, topics: tuple[str, ...] | None = None) -> Iterator[tuple[str, int, Any]]:
    """``(topic, timestamp_ns, message)`` over every split, decoded with the embedded types."""
    for split in splits(path):
        reader = _open(split)
        try:
            conns = [c for c in reader.connections if topics is None or c.topic in topics]
            for conn, ts, raw in reader.messages(connections=conns):
                yield conn.topic, ts, reader.deserialize(raw, conn.msgtype)
        except BagError:
            raise
        except Exception as exc:
            raise BagError(f"{split}: damaged bag: {type(exc).__name__}: {exc}") from None
        finally:
            reader.close()


def raw_messages(path: str | Path,
                 topics: tuple[str, ...] | None = None) -> Iterator[tuple[str, str, int, bytes]]:
    """``(topic, msgtype, timestamp_ns, serialized bytes)`` over every split."""
    for split in splits(path):
        reader = _open(split)
        try:
            conns = [c for c in reader.connections if topics is None or c.topic in topics]
            for conn, ts, raw in reader.messages(connections=conns):
                yield conn.topic, conn.msgtype, ts, bytes(raw)
        except Exception as exc:
            raise BagError(f"{split}: damaged bag: {type(exc).__name__}: {exc}") from None
        finally:
            reader.close()


def info(path: str | Path) -> dict[str, Any]:
    """What ``ros2 bag info`` says, over all splits: topics, types, counts, duration."""
    topics: dict[str, dict[str, Any]] = {}
    start: int | None = None
    end: int | None = None
    storage: set[str] = set()
    parts = splits(path)
    for split in parts:
        reader = _open(split)
        try:
            for conn in reader.connections:
                entry = topics.setdefault(conn.topic, {"type": conn.msgtype, "count": 0})
                entry["count"] += conn.msgcount
            if reader.message_count:
                start = reader.start_time if start is None else min(start, reader.start_time)
                end = reader.end_time if end is None else max(end, reader.end_time)
            storage.update(f.suffix for f in split.iterdir() if f.suffix in (".mcap", ".db3"))
        finally:
            reader.close()
    return {
        "path": str(path),
        "splits": len(parts),
        "storage": sorted(s.lstrip(".") for s in storage),
        "start_ns": start,
        "end_ns": end,
        "duration_s": (end - start) / 1e9 if start is not None and end is not None else 0.0,
        "messages": sum(t["count"] for t in topics.values()),
        "topics": dict(sorted(topics.items())),
    }


def info_text(doc: dict[str, Any]) -> str:
    lines = [
        f"Files:             {doc['path']} ({doc['splits']} split(s), {', '.join(doc['storage'])})",
        f"Duration:          {doc['duration_s']:.6f} s",
        f"Messages:          {doc['messages']}",
        "Topic information:",
    ]
    for topic, t in doc["topics"].items():
        lines.append(f"  Topic: {topic} | Type: {t['type']} | Count: {t['count']} | "
                     "Serialization Format: cdr")
    return "\n".join(lines)


@dataclass
class RecordedRun:
    """The loop signals of a recorded run, aligned by sample number."""

    seq: np.ndarray
    x: np.ndarray
    delta: np.ndarray
    q: np.ndarray
    xe_hat: np.ndarray
    u: np.ndarray
    z: np.ndarray
    failure: str
    stamps_ns: np.ndarray


def load_run(path: str | Path) -> RecordedRun:
    """Samples of a recorded run: states, estimates, commands and status, by sample number.

    A sample counts when the command for it exists (the last one of a run that failed
    has none); repeated messages (lockstep retransmissions) are read once.
    """
    states: dict[int, Any] = {}
    est: dict[int, Any] = {}
    cmd: dict[int, Any] = {}
    status: dict[int, Any] = {}
    failure = ""
    for topic, _, msg in messages(path, ("/plant/state", "/eso/estimate", "/controller/command",
                                         "/controller/status")):
        if topic == "/plant/state":
            states.setdefault(int(msg.seq), msg)
        elif topic == "/eso/estimate":
            est.setdefault(int(msg.state_seq), msg)
        elif topic == "/controller/command":
            cmd.setdefault(int(msg.state_seq), msg)
        else:
            status.setdefault(int(msg.state_seq), msg)
            if msg.failure and not failure:
                failure = str(msg.failure)
    seqs = sorted(s for s in cmd if s in states and s in est)
    if not seqs:
        raise BagError(f"{path}: no complete sample (state, estimate and command) in the bag")
    if seqs != list(range(seqs[0], seqs[0] + len(seqs))):
        missing = sorted(set(range(seqs[0], seqs[-1] + 1)) - set(seqs))
        raise BagError(f"{path}: samples missing from the recording: {missing[:10]}")
    nz = max(len(status[s].z) for s in seqs if s in status) if status else 0
    return RecordedRun(
        seq=np.array(seqs),
        x=np.array([list(states[s].x) for s in seqs], dtype=float),
        delta=np.array([list(states[s].delta) for s in seqs], dtype=float),
        q=np.array([list(est[s].q) for s in seqs], dtype=float).reshape(len(seqs), -1),
        xe_hat=np.array([list(est[s].xe_hat) for s in seqs], dtype=float),
        u=np.array([cmd[s].u for s in seqs], dtype=float),
        # a safe-mode status (real time) has no z: NaN, as for a sample without status
        z=np.array([list(status[s].z) if s in status and len(status[s].z) == nz else [np.nan] * nz
                    for s in seqs],
                   dtype=float).reshape(len(seqs), nz),
        failure=failure,
        stamps_ns=np.array([states[s].header.stamp.sec * 10**9 + states[s].header.stamp.nanosec
                            for s in seqs], dtype=np.int64),
    )
