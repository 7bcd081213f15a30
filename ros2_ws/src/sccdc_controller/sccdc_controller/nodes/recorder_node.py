"""Recorder node: every stack topic into split rosbag2 bags, with a sequence-number audit.

Subscribes reliable + keep-all, takes the serialized bytes as they arrive (no decode and
re-encode), reads only the sequence number and stamp of each message, and writes it at its
header stamp (sim time in lockstep) into the current split (see :mod:`..bags`). A
retransmitted sample (same topic, same sequence number) is written once. At the end it
prints, per topic, recorded against published (the publisher's sequence numbers run
0, 1, 2, ...) and writes ``recording.json``.

With ``bag.expect_samples = N`` it stops by itself once the N-th plant sample and the
estimate, command and status answering it are recorded, or once a status reports a
failure of the law.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock

from sccdc_msgs.msg import ConstraintStatus, ControlCommand, EsoEstimate, PlantState

from .. import bags
from ..core.errors import ConfigError
from . import common

_TOPICS: tuple[tuple[str, Any], ...] = (
    ("/plant/state", PlantState),
    ("/eso/estimate", EsoEstimate),
    ("/controller/command", ControlCommand),
    ("/controller/status", ConstraintStatus),
    ("/diagnostics", DiagnosticArray),
    ("/clock", Clock),
)
_LOOP = ("/plant/state", "/eso/estimate", "/controller/command", "/controller/status")


class RecorderNode(common.ConfiguredNode):
    def __init__(self, **kwargs: object) -> None:
        super().__init__("recorder", **kwargs)
        path = str(self.cfg["bag.path"])
        if not path:
            raise ConfigError("bag.path: the recorder needs the directory of the bag to write")
        self.path = Path(path)
        if self.path.exists():
            raise ConfigError(f"bag.path = {path!r} exists already; the recorder never overwrites")
        from rosbags.rosbag2 import StoragePlugin, Writer

        self._writer_cls = Writer
        self._plugin = StoragePlugin.MCAP if self.cfg["bag.storage"] == "mcap" else StoragePlugin.SQLITE3
        self.typestore = bags.writer_typestore()
        self.split_ns = round(float(self.cfg["bag.split_s"]) * 1e9)
        self.expect = int(self.cfg["bag.expect_samples"])
        self.writer: Any = None
        self.conns: dict[str, Any] = {}
        self.split_index = -1
        self.split_start_ns = 0
        self.seen: dict[str, set[int]] = {t: set() for t in _LOOP}
        self.counts = {t: 0 for t, _ in _TOPICS}
        self.duplicates = {t: 0 for t, _ in _TOPICS}
        self.answered: dict[str, int] = {t: -1 for t in _LOOP}
        self.failure = ""
        self.finished = False
        self.draining = False
        self.last_t_s = 0.0
        self.wall_first: float | None = None
        self.wall_last = 0.0
        self.last_report = time.monotonic()
        self.started_wall = time.monotonic()
        self.path.mkdir(parents=True)
        for topic, cls in _TOPICS:
            self.create_subscription(cls, topic, self._make_cb(topic, cls), common.STACK_QOS, raw=True)
        self.get_logger().info(f"recording to {self.path} ({self.cfg['bag.storage']}, splits of "
                               f"{self.cfg['bag.split_s']:g} s)")

    def _make_cb(self, topic: str, cls: Any) -> Any:
        def cb(data: bytes) -> None:
            self.on_message(topic, cls, data)
        return cb

    def _open_split(self, stamp_ns: int) -> None:
        if self.writer is not None:
            self.writer.close()
        self.split_index += 1
        self.split_start_ns = stamp_ns - (stamp_ns % self.split_ns) if self.split_ns else stamp_ns
        writer = self._writer_cls(self.path / f"{self.split_index:03d}", version=9,
                                  storage_plugin=self._plugin)
        writer.open()
        self.conns = {t: writer.add_connection(t, bags.TYPE_OF_TOPIC[t], typestore=self.typestore)
                      for t, _ in _TOPICS}
        self.writer = writer

    def on_message(self, topic: str, cls: Any, data: bytes) -> None:
        if self.finished:
            return
        msg = deserialize_message(data, cls)
        st = msg.clock if topic == "/clock" else msg.header.stamp
        stamp_ns = st.sec * 1_000_000_000 + st.nanosec
        if topic in self.seen:
            seq = int(msg.seq)
            if seq in self.seen[topic]:
                self.duplicates[topic] += 1
                return
            self.seen[topic].add(seq)
            answered = int(msg.seq if topic == "/plant/state" else msg.state_seq)
            self.answered[topic] = max(self.answered[topic], answered)
            if topic == "/controller/status" and msg.failure:
                self.failure = str(msg.failure)
        if self.writer is None or stamp_ns >= self.split_start_ns + self.split_ns:
            self._open_split(stamp_ns)
        self.writer.write(self.conns[topic], stamp_ns, data)
        self.counts[topic] += 1
        if topic == "/plant/state":
            self.last_t_s = stamp_ns / 1e9
            self.wall_last = time.monotonic()
            if self.wall_first is None:
                self.wall_first = self.wall_last
            now = time.monotonic()
            if now - self.last_report > 0.5:
                self.last_report = now
                print(f"SCCDC_PROGRESS {self.last_t_s:.6f}", flush=True)
        if self.expect and not self.draining and self._complete():
            self.finished = True

    def _complete(self) -> bool:
        if self.failure:
            return self.answered["/controller/status"] >= self.answered["/plant/state"] >= 0
        last = self.expect - 1
        return all(self.answered[t] >= last for t in _LOOP)

    def drain(self, spin: Any, seconds: float = 0.3) -> None:
        """Keep recording what is still in flight (clock, diagnostics) for a moment."""
        self.finished = False
        self.draining = True
        end = time.monotonic() + seconds
        while rclpy.ok() and time.monotonic() < end:
            spin()
        self.finished = True

    def audit(self) -> dict[str, Any]:
        """Recorded against published per topic, from the publishers' sequence numbers."""
        topics: dict[str, Any] = {}
        ok = True
        for topic, _ in _TOPICS:
            entry: dict[str, Any] = {"recorded": self.counts[topic], "duplicates": self.duplicates[topic]}
            if topic in self.seen:
                seqs = self.seen[topic]
                published = (max(seqs) + 1) if seqs else 0
                missing = published - len(seqs)
                entry.update(published=published, missing=missing)
                ok = ok and missing == 0
            topics[topic] = entry
        return {"recorded_equals_published": ok, "topics": topics, "splits": self.split_index + 1,
                "failure": self.failure or None, "storage": self.cfg["bag.storage"],
                "wall_s": time.monotonic() - self.started_wall,
                # first to last plant sample seen: the loop's own time, start-up excluded
                "loop_wall_s": (self.wall_last - self.wall_first) if self.wall_first is not None else 0.0}

    def exit_code(self) -> int:
        """3 when the sequence audit found messages missing."""
        return 0 if self.audit()["recorded_equals_published"] else 3

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
            self.writer = None
        doc = self.audit()
        (self.path / "recording.json").write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
        verdict = "recorded == published on every topic" if doc["recorded_equals_published"] else \
            "MESSAGES MISSING"
        lines = [f"{t}: {e['recorded']} recorded" + (f" of {e['published']} published" if "published" in e
                                                      else "") for t, e in doc["topics"].items()]
        self.get_logger().info(f"bag closed ({doc['splits']} splits): {verdict}; " + "; ".join(lines))


def main(args: list[str] | None = None) -> int:
    return common.spin_nodes([RecorderNode], args, finished=lambda nodes: bool(nodes and nodes[0].finished))


if __name__ == "__main__":
    raise SystemExit(main())
