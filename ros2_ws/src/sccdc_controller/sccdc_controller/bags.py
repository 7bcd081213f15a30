"""Bags of the stack: standard rosbag2 directories, read with ``rosbags``.

A recording is one rosbag2 bag directory whose top-level ``metadata.yaml`` lists every
closed split by relative path, and each split is a complete bag of its own::

    BAG/metadata.yaml            every closed split: 000/000.mcap, 001/001.mcap, ...
    BAG/000/metadata.yaml, BAG/000/000.mcap   (.db3 for sqlite3)
    BAG/001/...
    BAG/recording.json           written at the end: counts, sources, the sequence audit
    BAG/run.json                 the config that produced it (:func:`run_description`)

Splits bound what a killed recorder loses to the split being written. Bags written before
the top-level listing existed (a directory of split directories) and single bags (a
directory holding ``metadata.yaml`` and one storage file) are read too.

Nothing here trusts a bag: counts are taken from the storage, not from
``metadata.yaml``; a message type must be one our packages provide, with the definition
hash of the installed package; damaged files raise :class:`BagError` naming the split.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .core.config import load_yaml, read_text_file
from .core.errors import BagError, ConfigError

SCCDC_TYPES = ("PlantState", "EsoEstimate", "ControlCommand", "ConstraintStatus")
TYPE_OF_TOPIC = {
    "/plant/state": "sccdc_msgs/msg/PlantState",
    "/eso/estimate": "sccdc_msgs/msg/EsoEstimate",
    "/controller/command": "sccdc_msgs/msg/ControlCommand",
    "/controller/status": "sccdc_msgs/msg/ConstraintStatus",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    "/clock": "rosgraph_msgs/msg/Clock",
    "/supervisor/stop": "std_msgs/msg/String",
    "/joint_states": "sensor_msgs/msg/JointState",
    "/effort_controller/commands": "std_msgs/msg/Float64MultiArray",
}
#: every message type a bag of ours may hold; replay publishes these only
KNOWN_TYPES = frozenset(TYPE_OF_TOPIC.values())
LOOP_TOPICS = ("/plant/state", "/eso/estimate", "/controller/command", "/controller/status")
_STORAGE_SUFFIXES = (".mcap", ".db3")
#: the largest metadata.yaml / run.json / recording.json read
_MAX_META_BYTES = 4 << 20


def _share(package: str) -> Path:
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

    try:
        return Path(get_package_share_directory(package))
    except PackageNotFoundError:
        raise BagError(f"{package} is not installed (run bin/bootstrap); cannot handle its messages") from None


def msg_definitions() -> dict[str, str]:
    """``{type name: .msg text}`` of sccdc_msgs, from the installed package share."""
    share = _share("sccdc_msgs")
    return {f"sccdc_msgs/msg/{name}": (share / "msg" / f"{name}.msg").read_text(encoding="utf-8")
            for name in SCCDC_TYPES}


def type_hash(msgtype: str) -> str:
    """The RIHS01 hash rosidl generated for ``msgtype`` (from the installed type description)."""
    pkg, kind, name = msgtype.split("/")
    path = _share(pkg) / kind / f"{name}.json"
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise BagError(f"{path}: the type description of {msgtype} cannot be read: {exc}") from None
    for entry in doc.get("type_hashes", []):
        if entry.get("type_name") == f"{pkg}/{kind}/{name}":
            return str(entry["hash_string"])
    raise BagError(f"{path}: no type hash for {msgtype}")


def writer_typestore() -> Any:
    """A Jazzy typestore with our messages registered (for writing with definitions)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    types: dict[str, Any] = {}
    for name, text in msg_definitions().items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store


# ------------------------------------------------------------------------------------
# layout
# ------------------------------------------------------------------------------------
def read_metadata(path: Path) -> dict[str, Any]:
    """``rosbag2_bagfile_information`` of a ``metadata.yaml``, with a clear error when damaged."""
    try:
        doc = load_yaml(read_text_file(path, "bag metadata file", _MAX_META_BYTES), str(path))
    except ConfigError as exc:
        raise BagError(str(exc)) from None
    info = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
    if not isinstance(info, dict):
        raise BagError(f"{path}: not a rosbag2 metadata file (no rosbag2_bagfile_information)")
    return info


def splits(path: str | Path) -> list[Path]:
    """The split directories of a recording, in order (each a complete rosbag2 bag)."""
    p = Path(path)
    if not p.exists():
        raise BagError(f"{p}: no such bag")
    if not p.is_dir():
        raise BagError(f"{p}: not a bag directory (a rosbag2 bag is a directory holding metadata.yaml)")
    top = p / "metadata.yaml"
    if top.exists():
        files = read_metadata(top).get("relative_file_paths")
        if not isinstance(files, list) or not all(isinstance(f, str) for f in files):
            raise BagError(f"{top}: relative_file_paths is not a list of paths")
        nested = [f for f in files if "/" in f]
        if not nested:
            return [p]  # a single rosbag2 bag
        out = []
        for f in files:
            rel = Path(f)
            if rel.is_absolute() or ".." in rel.parts or len(rel.parts) != 2:
                raise BagError(f"{top}: {f!r} is not a split of this bag (expected NNN/NNN.mcap)")
            split = p / rel.parts[0]
            if not (split / "metadata.yaml").exists():
                raise BagError(f"{top} lists {f}, but {split} has no metadata.yaml")
            out.append(split)
        return out
    found = sorted(d for d in p.iterdir() if d.is_dir() and (d / "metadata.yaml").exists())
    if not found:
        raise BagError(f"{p}: no rosbag2 split found (no metadata.yaml in it or its subdirectories)")
    return found


def _open(split: Path) -> Any:
    from rosbags.highlevel import AnyReader

    read_metadata(split / "metadata.yaml")  # our own checks first, with their messages
    try:
        reader = AnyReader([split])
        reader.open()
    except Exception as exc:  # rosbags raises many kinds on damaged files
        raise BagError(f"{split}: cannot open bag: {type(exc).__name__}: {str(exc)[:300]}") from None
    return reader


def _iterate(path: str | Path, topics: tuple[str, ...] | None, decode: bool) -> Iterator[tuple[str, str, int, Any]]:
    for split in splits(path):
        reader = _open(split)
        try:
            conns = [c for c in reader.connections if topics is None or c.topic in topics]
            for conn, ts, raw in reader.messages(connections=conns):
                # a damaged sqlite3 file hands back whatever its cells hold (bytes for a timestamp
                # was seen; an integer for the data would be taken as a length by bytes())
                if type(ts) is not int or not isinstance(raw, (bytes, bytearray, memoryview)):
                    raise BagError(f"{split}: damaged bag: a message of {conn.topic} with a timestamp of type "
                                   f"{type(ts).__name__} and data of type {type(raw).__name__}")
                yield conn.topic, conn.msgtype, ts, reader.deserialize(raw, conn.msgtype) if decode else bytes(raw)
        except BagError:
            raise
        except Exception as exc:
            raise BagError(f"{split}: damaged bag: {type(exc).__name__}: {str(exc)[:300]}") from None
        finally:
            reader.close()


def messages(path: str | Path, topics: tuple[str, ...] | None = None) -> Iterator[tuple[str, int, Any]]:
    """``(topic, timestamp_ns, message)`` over every split, decoded with the embedded definitions."""
    for topic, _, ts, msg in _iterate(path, topics, decode=True):
        yield topic, ts, msg


def raw_messages(path: str | Path,
                 topics: tuple[str, ...] | None = None) -> Iterator[tuple[str, str, int, bytes]]:
    """``(topic, msgtype, timestamp_ns, serialized bytes)`` over every split."""
    yield from _iterate(path, topics, decode=False)


def connections(path: str | Path) -> dict[str, dict[str, Any]]:
    """Per topic: its type, the definition hash and the count ``metadata.yaml`` claims."""
    out: dict[str, dict[str, Any]] = {}
    for split in splits(path):
        reader = _open(split)
        try:
            for conn in reader.connections:
                entry = out.setdefault(conn.topic, {"type": conn.msgtype, "hash": conn.digest, "claimed": 0})
                if entry["type"] != conn.msgtype:
                    raise BagError(f"{split}: topic {conn.topic} is {conn.msgtype} here and {entry['type']} before")
                entry["claimed"] += conn.msgcount
        finally:
            reader.close()
    return out


def info(path: str | Path) -> dict[str, Any]:
    """What ``ros2 bag info`` says, over all splits, counted from the storage itself.

    ``mismatches`` lists every topic whose ``metadata.yaml`` count differs from what the
    storage holds.
    """
    parts = splits(path)
    conns = connections(path)
    counts = dict.fromkeys(conns, 0)
    start: int | None = None
    end: int | None = None
    for topic, _, ts, _ in raw_messages(path):
        counts[topic] = counts.get(topic, 0) + 1
        start = ts if start is None else min(start, ts)
        end = ts if end is None else max(end, ts)
    storage = sorted({f.suffix.lstrip(".") for s in parts for f in s.iterdir() if f.suffix in _STORAGE_SUFFIXES})
    topics = {t: {"type": c["type"], "count": counts.get(t, 0), "metadata_count": c["claimed"]}
              for t, c in sorted(conns.items())}
    mismatches = [f"{t}: metadata.yaml says {e['metadata_count']} messages, the storage holds {e['count']}"
                  for t, e in topics.items() if e["count"] != e["metadata_count"]]
    return {
        "path": str(path),
        "splits": len(parts),
        "storage": storage,
        "start_ns": start,
        "end_ns": end,
        "duration_s": (end - start) / 1e9 if start is not None and end is not None else 0.0,
        "messages": sum(counts.values()),
        "topics": topics,
        "mismatches": mismatches,
    }


def info_text(doc: dict[str, Any]) -> str:
    lines = [
        f"Files:             {doc['path']} ({doc['splits']} split(s), {', '.join(doc['storage'])})",
        f"Duration:          {doc['duration_s']:.6f} s",
        f"Messages:          {doc['messages']} (counted in the storage)",
        "Topic information:",
    ]
    for topic, t in doc["topics"].items():
        lines.append(f"  Topic: {topic} | Type: {t['type']} | Count: {t['count']} | Serialization Format: cdr")
    lines += [f"MISMATCH: {m}" for m in doc["mismatches"]]
    return "\n".join(lines)


def check_types(path: str | Path) -> dict[str, str]:
    """``{topic: msgtype}``, every type one our packages provide with the installed definition.

    A type we do not provide, or one whose definition hash differs from the installed
    one (an edited bag, or one from another version of our messages), is refused by name.
    """
    out = {}
    for topic, c in connections(path).items():
        msgtype = c["type"]
        if msgtype not in KNOWN_TYPES:
            raise BagError(f"{path}: topic {topic} has type {msgtype!r}, which this tool does not publish; known "
                           f"types: {', '.join(sorted(KNOWN_TYPES))}")
        ours = type_hash(msgtype)
        if c["hash"] and c["hash"] != ours:
            raise BagError(f"{path}: topic {topic} claims {msgtype} with definition hash {c['hash']}, but the "
                           f"installed {msgtype} has {ours}: the bag was edited or comes from another version")
        out[topic] = msgtype
    return out


def set_text(name: str, value: Any) -> str:
    """``NAME=VALUE`` that ``--set`` parses back to ``value`` exactly (JSON is YAML flow)."""
    return f"{name}={json.dumps(list(value) if isinstance(value, tuple) else value)}"


def run_description(params_file: str, cfg: Any, ended: str, namespace: str = "/") -> dict[str, Any]:
    """``run.json``: what produced a recording, so ``sccdc report`` rebuilds the same config.

    ``config_text`` is the params file as written; ``sets`` every parameter the recording
    node had that differs from it (the overrides of ``sccdc run`` or of a launch file),
    so ``from_text(config_text, sets)`` is exactly the recording's config. The recorder
    writes it whichever way the stack was started.
    """
    from .core import config as cfgmod

    text = read_text_file(params_file, "params file") if params_file else ""
    base = cfgmod.from_text(text, params_file).params if text else {}
    sets = [set_text(k, v) for k, v in cfg.params.items()
            if v is not None and base.get(k) != v and k not in ("bag.path", "lockstep.recorder")]
    return {"config": params_file, "config_text": text, "sets": sets, "controller": cfg.controller.law,
            "duration_s": cfg.duration_s, "dt_s": cfg.dt_s, "steps": cfg.steps, "ended": ended,
            "namespace": namespace}


def read_json(path: Path, what: str) -> dict[str, Any]:
    """A JSON document of a bag (``run.json``, ``recording.json``), bounded and checked."""
    try:
        doc = json.loads(read_text_file(path, what, _MAX_META_BYTES))
    except ConfigError as exc:
        raise BagError(str(exc)) from None
    except (ValueError, RecursionError) as exc:
        raise BagError(f"{path}: not valid JSON: {str(exc)[:200]}") from None
    if not isinstance(doc, dict):
        raise BagError(f"{path}: expected a JSON object")
    return doc


# ------------------------------------------------------------------------------------
# the loop's samples, joined by sample number, streamed
# ------------------------------------------------------------------------------------
@dataclass
class Sample:
    """One sample of the loop as recorded: the plant's state, the estimate, the answer."""

    seq: int
    stamp_ns: int
    x: tuple[float, ...]
    x_true: tuple[float, ...]
    delta: tuple[float, ...]
    u_applied_before: float  # the input applied over the period that ended at this sample
    q: tuple[float, ...] | None = None
    xe_hat: tuple[float, ...] | None = None
    u: float | None = None  # the command answering it
    z: tuple[float, ...] | None = None
    margin: tuple[float, ...] | None = None
    controller: str = ""
    failure: str = ""

    @property
    def answered(self) -> bool:
        return self.q is not None and self.u is not None


def _floats(v: Any) -> tuple[float, ...]:
    return tuple(float(a) for a in v)


#: a sample still incomplete this many samples after the newest state is yielded as it is
JOIN_WINDOW = 256


def loop_names(path: str | Path) -> dict[str, str]:
    """``{"/plant/state": "/r1/plant/state", ...}``: the loop topics as a namespaced stack recorded them."""
    topics = connections(path)
    state = [t for t in topics if t == "/plant/state" or t.endswith("/plant/state")]
    if len(state) != 1:
        raise BagError(f"{path}: {'no' if not state else 'more than one'} plant/state topic in the bag "
                       f"({', '.join(state) or ', '.join(sorted(topics)) or 'no topics'})")
    prefix = state[0][: -len("/plant/state")]
    return {t: prefix + t for t in LOOP_TOPICS}


def samples(path: str | Path, pending_limit: int = 100_000) -> Iterator[Sample]:
    """The loop's samples in sample order, each joined with its estimate, command and status.

    Memory is bounded by how far out of order the topics are (``pending_limit``). Repeated
    messages (lockstep retransmissions) are read once. A sample is yielded, in order, once
    it has its estimate, command and status (the command is the one the status reports), or
    once it is :data:`JOIN_WINDOW` samples
    older than the newest state, or at the end; an unanswered one (a real-time plant's
    sample the controller did not see) has ``answered`` False.
    """
    names = loop_names(path)
    canonical = {v: k for k, v in names.items()}
    pending: dict[int, Sample] = {}
    early: dict[str, dict[int, Any]] = {t: {} for t in LOOP_TOPICS[1:]}
    newest = -1
    last_yielded = -1

    def attach(s: Sample, topic: str, msg: Any) -> None:
        if topic == "/eso/estimate":
            if s.q is None:
                s.q, s.xe_hat = _floats(msg.q), _floats(msg.xe_hat)
        elif topic == "/controller/command":
            if s.u is None and not s.controller:
                s.u = float(msg.u)
        elif not s.controller:
            s.z, s.margin = _floats(msg.z), _floats(msg.margin)
            s.controller, s.failure = str(msg.controller), str(msg.failure)
            # the controller's own word on what it sent (NaN: nothing): a command topic may hold
            # another publisher's messages (a forged source), and a float64_multi_array
            # controller sends no ControlCommand at all
            s.u = float(msg.u) if math.isfinite(msg.u) else None

    def complete(s: Sample) -> bool:
        return s.answered and bool(s.controller)

    for name, _, msg in messages(path, tuple(names.values())):
        topic = canonical[name]
        if topic == "/plant/state":
            seq = int(msg.seq)
            if seq in pending or seq <= last_yielded:
                continue
            x = _floats(msg.x)
            true = getattr(msg, "x_true", ())
            s = Sample(seq, int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec), x,
                       _floats(true) if len(true) else x, _floats(msg.delta), float(msg.u_applied))
            for t, store in early.items():
                if seq in store:
                    attach(s, t, store.pop(seq))
            pending[seq] = s
            newest = max(newest, seq)
        else:
            seq = int(msg.state_seq)
            target = pending.get(seq)
            if target is not None:
                attach(target, topic, msg)
            elif seq > last_yielded:
                early[topic].setdefault(seq, msg)
        while pending:
            first = min(pending)
            if not (complete(pending[first]) or first < newest - JOIN_WINDOW):
                break
            last_yielded = first
            yield pending.pop(first)
        if len(pending) + sum(len(v) for v in early.values()) > pending_limit:
            raise BagError(f"{path}: more than {pending_limit} messages wait for their sample; the topics are too "
                           "far out of order (or samples are missing) to join them")
    for seq in sorted(pending):
        yield pending.pop(seq)


def check_finite(s: Sample, path: str | Path) -> None:
    for name, values in (("x", s.x), ("x_true", s.x_true), ("q", s.q or ()), ("u", (s.u,) if s.u is not None else ())):
        if not all(math.isfinite(v) for v in values):
            raise BagError(f"{path}: sample {s.seq} has a non-finite {name} ({values}); a bag with NaN or inf "
                           "states is no record of a feasible run")
