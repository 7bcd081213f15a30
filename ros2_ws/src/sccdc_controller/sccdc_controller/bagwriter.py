"""Recordings that rosbag2 Jazzy reads as its own: split bags under one listed folder.

``rosbags`` writes each split (mcap or sqlite3); this module adds what rosbag2 Jazzy writes
and ``rosbags`` does not, and the top-level listing that makes the whole recording one bag:

* ``BAG/metadata.yaml`` lists every *closed* split by relative path (``000/000.mcap``,
  ``001/001.mcap``, ...) with the counts, start and duration over all of them; it is
  rewritten atomically (temporary file, then rename) each time a split closes, so a killed
  recorder leaves a bag whose listing names exactly the splits that are complete (the
  open one is lost, as before; ``ros2 bag reindex`` is not needed for the rest);
* each topic's QoS as its publishers offered it (``offered_qos_profiles``, a list in
  version 9), in ``metadata.yaml``, the mcap channels and the sqlite3 ``topics`` table;
* mcap channels carry ``topic_type_hash`` (the RIHS01 hash) as rosbag2's mcap plugin writes;
* message definitions are the installed ``.msg`` files, comments kept, dependencies after
  an 80-character ``=`` line and ``MSG: pkg/msg/Name`` (rosbag2's ``ros2msg`` encoding);
* ``ros_distro: jazzy`` and ``custom_data: ~``, as rosbag2 writes them.

Time base: the caller's log times (the recorder: sim time in lockstep, the receive time in
real time). No rclpy here: QoS comes in as :class:`rosbags.interfaces.Qos`.
"""

from __future__ import annotations

import json
import os
import re
import struct
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import Any, Literal

from rosbags.interfaces import Connection, Qos
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.metadata import dump_qos_v9
from rosbags.rosbag2.storage_mcap import Channel, McapWriter, write_channel, write_string
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer

from . import bags
from .core.errors import BagError

VERSION: Literal[9] = 9
ROS_DISTRO = "jazzy"
_DELIMITER = "=" * 80
_TYPE = re.compile(r"[A-Za-z][A-Za-z0-9_]*(?:/[A-Za-z][A-Za-z0-9_]*){0,2}")
_PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32", "uint32",
               "int64", "uint64", "string", "wstring"}


# ------------------------------------------------------------------------------------
# definitions
# ------------------------------------------------------------------------------------
def _msg_text(msgtype: str) -> str:
    pkg, _, name = msgtype.split("/")
    path = bags._share(pkg) / "msg" / f"{name}.msg"
    try:
        return path.read_text(encoding="utf-8")
    except OSError as exc:
        raise BagError(f"the definition of {msgtype} ({path}) cannot be read: {exc}") from None


def _dependencies(text: str, pkg: str) -> list[str]:
    """The message types a ``.msg`` text's fields use (same-package ones are written unqualified)."""
    out = []
    for line in text.splitlines():
        tokens = line.split("#", 1)[0].split()
        if len(tokens) < 2:
            continue
        base = re.split(r"[\[<]", tokens[0], maxsplit=1)[0]
        if base in _PRIMITIVES or not _TYPE.fullmatch(base):
            continue
        parts = base.split("/")
        out.append(f"{parts[0]}/msg/{parts[-1]}" if len(parts) > 1 else f"{pkg}/msg/{base}")
    return out


def message_definition(msgtype: str) -> str:
    """The complete ``ros2msg`` definition of ``msgtype`` as rosbag2 writes it (see the module docstring)."""
    top = _msg_text(msgtype).rstrip("\n")
    seen = {msgtype}
    parts = [top]
    todo = _dependencies(top, msgtype.split("/", maxsplit=1)[0])
    while todo:
        dep = todo.pop(0)
        if dep in seen:
            continue
        seen.add(dep)
        text = _msg_text(dep).rstrip("\n")
        parts.append(f"{_DELIMITER}\nMSG: {dep}\n{text}")
        todo.extend(_dependencies(text, dep.split("/")[0]))
    return "\n".join(parts) + "\n"


# ------------------------------------------------------------------------------------
# YAML as rosbag2 (yaml-cpp) emits it
# ------------------------------------------------------------------------------------
_PLAIN = re.compile(r"^[A-Za-z0-9_/.][A-Za-z0-9_/.:-]*$")
_SPECIAL = {"true", "false", "null", "yes", "no", "on", "off", "~"}


def _scalar(v: Any) -> str:
    if v is None:
        return "~"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    s = str(v)
    if _PLAIN.match(s) and s.lower() not in _SPECIAL and not re.fullmatch(r"[-+0-9.eE]+", s):
        return s
    return json.dumps(s)  # a YAML double-quoted scalar


def emit_yaml(obj: Any, indent: int = 0) -> str:
    """Block-style YAML of dicts, lists and scalars, two spaces per level (yaml-cpp's layout)."""
    pad = " " * indent
    lines: list[str] = []
    if isinstance(obj, Mapping):
        for k, v in obj.items():
            if isinstance(v, (Mapping, list)) and v:
                lines.append(f"{pad}{k}:")
                lines.append(emit_yaml(v, indent + 2))
            elif isinstance(v, (Mapping, list)):
                lines.append(f"{pad}{k}: {'[]' if isinstance(v, list) else '{}'}")
            else:
                lines.append(f"{pad}{k}: {_scalar(v)}")
    elif isinstance(obj, list):
        for item in obj:
            if isinstance(item, (Mapping, list)) and item:
                body = emit_yaml(item, indent + 2)
                lines.append(f"{pad}- {body[indent + 2:]}")
            else:
                lines.append(f"{pad}- {_scalar(item)}")
    else:
        lines.append(pad + _scalar(obj))
    return "\n".join(lines)


def _jazzy(info: dict[str, Any]) -> dict[str, Any]:
    info = dict(info)
    info["custom_data"] = None
    info["ros_distro"] = ROS_DISTRO
    return info


def _fix_text(metadata: str) -> str:
    """``rosbags``' serialized metadata with rosbag2's ros_distro and custom_data."""
    import yaml

    doc = yaml.safe_load(metadata)
    if isinstance(doc, dict) and "rosbag2_bagfile_information" in doc:
        return emit_yaml({"rosbag2_bagfile_information": _jazzy(doc["rosbag2_bagfile_information"])}) + "\n"
    return emit_yaml(_jazzy(doc)) + "\n"


# ------------------------------------------------------------------------------------
# one split
# ------------------------------------------------------------------------------------
#: an MCAP Message record's head: opcode 0x05, record length, channel, sequence, log and publish time
_MCAP_MESSAGE = struct.Struct("<BQHIQQ")


#: the most a bag writer hands the kernel in one write(2)
WRITE_PIECE_BYTES = 1 << 16


class _SlicedFile:
    """rosbags' MCAP file (it calls ``write``, ``tell``, ``close``), its large writes handed to the kernel in pieces.

    rosbags writes a closed chunk, up to 1 MiB, in one ``write(2)``. This VM's kernel does
    not preempt a task inside a system call (``PREEMPT_NONE``), so a SCHED_FIFO loop thread
    woken on the CPU the recorder's writer was on waited for the whole copy into the page
    cache: ``bench/trace_rt.py`` found the 1 kHz row's state reaching the control process
    0.7-0.8 ms late once a split (2026-12-23), and with one split for the run, once a chunk.
    A return to user space between pieces is where the kernel hands the CPU over.
    """

    def __init__(self, f: Any) -> None:
        self.f = f

    def write(self, data: Any) -> int:
        with memoryview(data) as whole, whole.cast("B") as view:
            if len(view) <= WRITE_PIECE_BYTES:
                return int(self.f.write(view))
            for i in range(0, len(view), WRITE_PIECE_BYTES):
                self.f.write(view[i:i + WRITE_PIECE_BYTES])  # larger than the buffer: one write(2) each
            return len(view)

    def tell(self) -> int:
        return int(self.f.tell())

    def close(self) -> None:
        self.f.close()


class _McapStorage(McapWriter):
    def __init__(self, path: Path, compression: Any) -> None:
        super().__init__(path, compression)
        self.bio = _SlicedFile(self.bio)  # type: ignore[assignment]

    def write(self, connection: Connection, timestamp: int, data: bytes | memoryview) -> None:
        """rosbags' ``McapWriter.write``, its bytes, in one pack.

        rosbags builds each record in a BytesIO of its own, five writes of ``to_bytes``: the
        recorder's next cost in a composed loop, five messages a cycle.
        """
        chunk = self.chunk
        self.message_start_time = min(self.message_start_time, timestamp)
        self.message_end_time = max(self.message_end_time, timestamp)
        chunk.message_start_time = min(chunk.message_start_time, timestamp)
        chunk.message_end_time = max(chunk.message_end_time, timestamp)
        cid = connection.id
        self.channel_stats[cid] += 1
        bio = chunk.bio
        chunk.msgs[cid].append((timestamp, bio.tell()))
        bio.write(_MCAP_MESSAGE.pack(0x05, 22 + len(data), cid, 0, timestamp, timestamp))
        bio.write(data)
        if bio.tell() > 2**20:
            self.close_chunk()

    def add_connection(self, connection: Any, offered_qos_profiles: str) -> None:
        # rosbags' channel, with the metadata keys rosbag2's mcap plugin writes
        meta = BytesIO()
        write_string(meta, "offered_qos_profiles")
        write_string(meta, offered_qos_profiles)
        write_string(meta, "topic_type_hash")
        write_string(meta, connection.digest)
        self.channels.append(Channel(connection.id, connection.msgtype, connection.topic,
                                     connection.ext.serialization_format, meta.getvalue()))
        self.channel_stats[connection.id] = 0
        write_channel(self.chunk.bio, self.channels[-1], self.schemas)

    def close(self, version: int, metadata: str) -> None:
        super().close(version, _fix_text(metadata))


class _SqliteStorage(Sqlite3Writer):
    def close(self, version: int, metadata: str) -> None:
        super().close(version, _fix_text(metadata))


class _SplitWriter(Writer):
    STORAGE_PLUGINS: Mapping[StoragePlugin, Any] = {
        StoragePlugin.SQLITE3: _SqliteStorage, StoragePlugin.MCAP: _McapStorage}

    def write(self, connection: Connection, timestamp: int, data: bytes | memoryview) -> None:
        """rosbags' ``Writer.write`` without its search of the connection list.

        That check compares the connection with each of the split's, a dataclass compared
        field by field, for every message. :class:`Recording` writes only connections it
        added to this writer; no compression is set here (:meth:`Recording._open`).
        """
        self.storage.write(connection, timestamp, data)  # type: ignore[union-attr]
        self.counts[connection.id] += 1
        self.min_timestamp = min(self.min_timestamp, timestamp)
        self.max_timestamp = max(self.max_timestamp, timestamp)

    def close(self) -> None:
        super().close()
        import yaml

        doc = yaml.safe_load(self.metapath.read_text(encoding="utf-8"))
        doc["rosbag2_bagfile_information"] = _jazzy(doc["rosbag2_bagfile_information"])
        _replace(self.metapath, emit_yaml(doc) + "\n")


def _replace(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically: a reader sees the old file or the new one, whole."""
    tmp = path.with_name(f".{path.name}.tmp")
    with tmp.open("w", encoding="utf-8") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


# ------------------------------------------------------------------------------------
# the recording
# ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TopicSpec:
    """A recorded topic: its resolved name, type, and the QoS its publishers offer."""

    name: str
    msgtype: str
    qos: tuple[Qos, ...] = ()


@dataclass
class _Closed:
    path: str
    start_ns: int
    end_ns: int
    counts: dict[str, int] = field(default_factory=dict)


class Recording:
    """Splits of ``split_ns`` under ``path``, with the top-level listing kept current."""

    def __init__(self, path: Path, storage: str, split_ns: int, topics: Sequence[TopicSpec],
                 qos_of: Callable[[str], Sequence[Qos]] | None = None) -> None:
        self.path = path
        self.plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        self.storage = storage
        self.suffix = ".mcap" if storage == "mcap" else ".db3"
        self.split_ns = split_ns
        self.topics = {t.name: t for t in topics}
        self.defs = {t.msgtype: (message_definition(t.msgtype), bags.type_hash(t.msgtype)) for t in topics}
        self.writer: Any = None
        self.conns: dict[str, Any] = {}
        self.index = -1
        self.start_ns = 0
        self.counts: dict[str, int] = {}
        self.first_ns: int | None = None
        self.last_ns = 0
        self.closed: list[_Closed] = []
        #: the offered QoS of a topic's publishers, asked as each split opens (they come and go)
        self.qos_of = qos_of
        path.mkdir(parents=True, exist_ok=True)

    def write(self, name: str, log_ns: int, data: bytes) -> None:
        if self.writer is None or log_ns >= self.start_ns + self.split_ns:
            self._open(log_ns)
        self.writer.write(self.conns[name], log_ns, data)
        self.counts[name] = self.counts.get(name, 0) + 1
        self.first_ns = log_ns if self.first_ns is None else min(self.first_ns, log_ns)
        self.last_ns = max(self.last_ns, log_ns)

    def _open(self, log_ns: int) -> None:
        self._close_split()
        self.index += 1
        self.start_ns = log_ns - (log_ns % self.split_ns) if self.split_ns else log_ns
        writer = _SplitWriter(self.path / f"{self.index:03d}", version=VERSION, storage_plugin=self.plugin)
        writer.open()
        self.conns = {}
        if self.qos_of is not None:
            self.topics = {n: TopicSpec(t.name, t.msgtype, tuple(self.qos_of(n))) for n, t in self.topics.items()}
        for t in self.topics.values():
            msgdef, digest = self.defs[t.msgtype]
            self.conns[t.name] = writer.add_connection(t.name, t.msgtype, msgdef=msgdef, rihs01=digest,
                                                       offered_qos_profiles=list(t.qos))
        self.writer = writer
        self.counts = {}
        self.first_ns = None
        self.last_ns = 0

    def _close_split(self) -> None:
        if self.writer is None:
            return
        self.writer.close()
        self.writer = None
        rel = f"{self.index:03d}/{self.index:03d}{self.suffix}"
        start = self.first_ns if self.first_ns is not None else self.start_ns
        self.closed.append(_Closed(rel, start, max(self.last_ns, start), dict(self.counts)))
        self._write_listing()

    def _write_listing(self) -> None:
        if not self.closed:
            return
        start = min(c.start_ns for c in self.closed)
        end = max(c.end_ns for c in self.closed)
        total = {name: sum(c.counts.get(name, 0) for c in self.closed) for name in self.topics}
        info = {
            "version": VERSION,
            "storage_identifier": self.storage,
            "duration": {"nanoseconds": end - start},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": sum(total.values()),
            "topics_with_message_count": [
                {"topic_metadata": {"name": t.name, "type": t.msgtype, "serialization_format": "cdr",
                                    "offered_qos_profiles": dump_qos_v9(list(t.qos)),
                                    "type_description_hash": self.defs[t.msgtype][1]},
                 "message_count": total[t.name]}
                for t in self.topics.values()],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [c.path for c in self.closed],
            "files": [{"path": c.path, "starting_time": {"nanoseconds_since_epoch": c.start_ns},
                       "duration": {"nanoseconds": c.end_ns - c.start_ns},
                       "message_count": sum(c.counts.values())} for c in self.closed],
            "custom_data": None,
            "ros_distro": ROS_DISTRO,
        }
        _replace(self.path / "metadata.yaml", emit_yaml({"rosbag2_bagfile_information": info}) + "\n")

    @property
    def splits(self) -> int:
        return self.index + 1

    def close(self) -> None:
        self._close_split()


class BackgroundRecording:
    """A :class:`Recording` written by a thread of its own: the loop's thread only enqueues.

    Chunk compression, split rotation, the fsync of the listing: none of it may stall a
    control period (a split rotation took 10-20 ms on the loop's thread). The queue holds
    what the writer has not taken yet; ``max_backlog`` says how far it fell behind. An
    error in the writer is raised again by the next :meth:`write` or by :meth:`close`.
    """

    def __init__(self, recording: Recording) -> None:
        import queue
        import threading

        self.recording = recording
        self.queue: queue.SimpleQueue[tuple[str, int, bytes] | None] = queue.SimpleQueue()
        self.error: BaseException | None = None
        self.max_backlog = 0
        self.thread = threading.Thread(target=self._run, name="bag-writer", daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while True:
            item = self.queue.get()
            if item is None:
                return
            if self.error is None:
                try:
                    self.recording.write(*item)
                except BaseException as exc:  # kept for the loop's thread to raise
                    self.error = exc

    def write(self, name: str, log_ns: int, data: bytes) -> None:
        if self.error is not None:
            raise BagError(f"{self.recording.path}: the bag writer failed: {self.error}") from self.error
        self.queue.put((name, log_ns, data))
        backlog = self.queue.qsize()
        self.max_backlog = max(self.max_backlog, backlog)

    @property
    def splits(self) -> int:
        return self.recording.splits

    def close(self) -> None:
        self.queue.put(None)
        self.thread.join()
        if self.error is None:
            self.recording.close()
        if self.error is not None:
            raise BagError(f"{self.recording.path}: the bag writer failed: {self.error}") from self.error
