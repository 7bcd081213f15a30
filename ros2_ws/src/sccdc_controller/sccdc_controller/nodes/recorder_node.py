"""Recorder node: every stack topic into split rosbag2 bags, with a sequence-number audit.

Subscribes reliable + keep-all to the stack's topics (relative names: a namespace moves
the recorder with its stack), takes the serialized bytes and writes them unchanged,
reading only the stamp and sequence numbers from the CDR (:mod:`.cdr`). A retransmitted
sample (same topic, same sequence number) is written once.

It takes what arrived every ``bag.take_period_s`` of wall time, not at each message: the
recorder is off the loop's path, and a wake-up per message cost it half of its CPU,
which the loop's processes share (:meth:`RecorderNode.take`). Those subscriptions belong
to a second node no executor spins (``recorder_intake``), so the middleware queues what
arrives until the take.

Time base: a lockstep bag is in sim time (a message's log time is its header stamp, the
sample's time; ``clock`` is recorded); a real-time bag in system time (the log time is
the receive time, as rosbag2 writes it; every stamp is the plant's wall clock).

It also audits the sources: each topic's publisher count (one publisher per loop topic;
on ``supervisor/stop`` one when a supervisor is configured, else none), and every stop,
with whether it was honoured. At the end it writes ``recording.json``: per topic recorded
against published (the publisher's sequence numbers run 0, 1, 2, ...), the stops, the
untrusted sources. With ``bag.expect_samples = N`` it stops by itself once the N-th plant
sample and what answers it are recorded, once a status reports a failure of the law,
once an honoured stop is recorded, or once a true state has diverged (beyond
``DIVERGED_FACTOR`` k_ci, where the offline run ends too): in lockstep a diverged plant
soon gives states the input gates refuse, and the loop would wait for answers forever.
"""

from __future__ import annotations

import bisect
import functools
import json
import sys
import time
from pathlib import Path
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rclpy.utilities import ok
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Empty, Float64MultiArray, String

from sccdc_msgs.msg import ConstraintStatus, ControlCommand, EsoEstimate, PlantState

from .. import bags, bagwriter
from ..core.errors import ConfigError
from ..core.expr import compile_box_check
from ..core.gate import SequenceAudit, stop_verdict
from ..core.metrics import DIVERGED_FACTOR, divergence
from ..core.pacing import SamplePacer
from . import cdr, common, topics

_CLASSES: dict[str, Any] = {
    topics.STATE: PlantState, topics.ESTIMATE: EsoEstimate, topics.COMMAND: ControlCommand,
    topics.STATUS: ConstraintStatus, topics.DIAGNOSTICS: DiagnosticArray, topics.CLOCK: Clock, topics.STOP: String,
    topics.JOINT_STATES: JointState, topics.EFFORT_COMMANDS: Float64MultiArray,
}


#: how often each topic's publishers are counted (wall seconds)
AUDIT_EVERY_S = 0.02
#: how long before a take the messages it records were received at the latest (RecorderNode.take)
TAKE_MARGIN_NS = 1_000_000
#: lockstep: a loop topic silent this long (wall time) no longer holds the others back (s)
PACER_HOLD_S = 0.5
#: lockstep: the most taken messages held back for a topic that lags (then written anyway)
HELD_MAX = 50_000
#: how often the recorder looks whether each of its readers has matched a publisher, until all have (s)
READY_CHECK_S = 0.005
#: how long until it says which have not, and looks less often from then on (s)
READY_WARN_S = 2.0
READY_SLOW_S = 0.1
#: real time: silence after the run's expected end that ends a recording whose last samples were lost
QUIET_S = 2.0


class RecorderNode(common.StackNode):
    ROLE = "recorder"

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("recorder", **kwargs)
        cfg = self.cfg
        path = cfg.bag.path
        if not path:
            raise ConfigError("bag.path: the recorder needs the directory of the bag to write")
        self.path = Path(path)
        if self.path.exists() or self.path.is_symlink():
            raise ConfigError(f"bag.path = {path!r} exists already; the recorder never overwrites")
        self.split_ns = round(cfg.bag.split_s * 1e9)
        self.expect = cfg.bag.expect_samples
        self.realtime = cfg.timing.mode == "realtime"
        self.recorded = topics.recorded(cfg.interface.state, cfg.interface.command)
        self.loop = topics.loop(cfg.interface.command)
        self.audits = {t: SequenceAudit() for t in self.loop}
        self.counts = {t: 0 for t in self.recorded}
        self.answered: dict[str, int] = {t: -1 for t in self.loop}
        self.failure = ""
        # offline the run ends where a true state leaves DIVERGED_FACTOR k_ci; so does the recording
        self.inside = compile_box_check(tuple(DIVERGED_FACTOR * k for k in cfg.plant.k_c))
        self.diverged: dict[str, Any] | None = None
        self.last_joint_states = b""
        self.stops: list[dict[str, Any]] = []
        self.untrusted: dict[str, dict[str, Any]] = {}
        self.next_audit: dict[str, float] = {}
        self.finished = False
        self.completed = False
        #: real time: samples at the run's end that never reached the recorder (it ended on the loop's silence)
        self.tail_lost = 0
        self.draining = False
        self.last_t_s = 0.0
        self.wall_first: float | None = None
        self.wall_last = 0.0
        #: receive times of the first and the last plant sample (system ns): the loop's own time
        self.recv_first_ns = self.recv_last_ns = 0
        self.last_report = time.monotonic()
        self.started_wall = time.monotonic()
        self.path.mkdir(parents=True)
        self.subs: dict[str, Any] = {}
        take_s = cfg.params["bag.take_period_s"]
        #: subscriptions taken from by :meth:`take`: (topic, rcl handle, message class)
        self.taken: list[tuple[str, Any, Any]] = []
        #: taken, ``(order_ns, rank, topic, bytes, received_ns)``, not recorded yet (:meth:`take`)
        self.held: list[tuple[int, int, str, bytes, int]] = []
        # lockstep: what it takes is written in sample order, up to what every loop topic has reached
        self.pacer = None if self.realtime else SamplePacer(
            [t for t in self.loop if t not in (self.tap.recorded if self.tap is not None else ())], PACER_HOLD_S)
        # no executor knows this node, so nothing wakes for its subscriptions' messages
        # (nor does it serve parameters or log: the recorder does)
        self.intake = Node("recorder_intake", namespace=self.get_namespace(), start_parameter_services=False,
                           enable_rosout=False) if take_s > 0 else None
        tapped = self.tap.recorded if self.tap is not None else frozenset()
        for topic in self.recorded:
            if topic in tapped:  # handed over by its publisher in this process (common.Tap)
                self.subs[topic] = common.GraphWatch(self, topic)
                continue
            if topic == topics.STOP or self.intake is None:  # a stop acts at once (it is rare)
                qos = common.STOP_QOS if topic == topics.STOP else common.recorder_qos(cfg)
                self.subs[topic] = self.create_subscription(_CLASSES[topic], topic, self._make_cb(topic), qos,
                                                            raw=True)
                continue
            # the recorder's own remaps resolve the name; the intake subscribes to the result
            sub = self.intake.create_subscription(_CLASSES[topic], self.resolve_topic_name(topic), _never,
                                                  common.recorder_qos(cfg), raw=True)
            self.subs[topic] = sub
            self.taken.append((topic, sub.handle, _CLASSES[topic]))
        if self.intake is not None:
            self.create_timer(take_s, self.take)
        if self.tap is not None:
            # built first (nodes/composed.py), so each sample is recorded before the loop's readers here act on it
            for topic in tapped:
                self.tap.add_reader(topic, functools.partial(self.on_handed, topic))
        self.names = {t: sub.topic_name for t, sub in self.subs.items()}  # resolved: namespace and remaps
        self.qos_cache: dict[str, list[Qos]] = {}
        self.create_timer(1.0, self.refresh_qos)
        if self.realtime and self.expect:
            # best effort can lose the run's last samples, and with them the end it waits for
            self.create_timer(0.5, self.on_quiet_check)
        recording = bagwriter.Recording(
            self.path, cfg.bag.storage, self.split_ns,
            [bagwriter.TopicSpec(self.names[t], bags.TYPE_OF_TOPIC["/" + t]) for t in self.recorded],
            qos_of=self.offered_qos)
        # real time: writes and split rotation on a thread of their own, never inside a period;
        # lockstep has no deadline, and there the thread's share of the GIL cost a composed
        # loop a third of its rate (2 400 -> 1 600 cycles/s), so the loop's thread writes
        self.recording: bagwriter.Recording | bagwriter.BackgroundRecording = (
            bagwriter.BackgroundRecording(recording) if self.realtime else recording)
        self.expected_publishers = {t: 1 for t in self.recorded
                                    if t not in (topics.DIAGNOSTICS, topics.CLOCK, topics.STOP)}
        if not self.realtime:
            self.expected_publishers[topics.CLOCK] = 1
        self.expected_publishers[topics.STOP] = 1 if cfg.supervisor.enabled else 0
        # the start-up handshake: the plant starts the loop once this is latched (common.MatchGate)
        self.ready_pub = self.create_publisher(Empty, topics.RECORDER_READY, common.LATCHED_QOS)
        self.ready_told = False
        self.ready_timer = self.create_timer(READY_CHECK_S, self.check_ready)
        self.get_logger().info(f"recording to {self.path} ({cfg.bag.storage}, splits of {cfg.bag.split_s:g} s, "
                               f"{'system' if self.realtime else 'sim'} time)")

    def check_ready(self) -> None:
        """Latch :data:`~.topics.RECORDER_READY` once each reader has matched a publisher, as the reader counts.

        A writer that counts this reader matched may still be unknown to it, and what it
        sends until then is dropped (best effort in real time: lost).

        The supervisor's stop is latched, yet its reader waits too (where a supervisor is
        configured): a trip 3 ms into a run reached the plant and the controller but not a
        recorder that matched the supervisor later, and the recorder, ending on the
        controller's failure status first, wrote the run as failed, not stopped (CI,
        2026-12-20).
        """
        short = [f"{self.names[t]} {n}/{want}" for t, want in self.expected_publishers.items()
                 if (n := self.subs[t].get_publisher_count()) < want]
        if short:
            if not self.ready_told and time.monotonic() - self.started_wall > READY_WARN_S:
                self.ready_told = True
                self.get_logger().warning(f"not ready after {READY_WARN_S:g} s: readers without their publisher: "
                                          + ", ".join(short) + "; the plant waits for this recorder")
                # a publisher that never comes (a robot without plant/state) costs a look each 0.1 s
                self.destroy_timer(self.ready_timer)
                self.ready_timer = self.create_timer(READY_SLOW_S, self.check_ready)
            return
        self.ready_timer.cancel()
        self.ready_pub.publish(Empty())
        self.get_logger().info(f"every reader matched its publisher: {self.ready_pub.topic_name} latched")

    def _make_cb(self, topic: str) -> Any:
        def cb(data: bytes) -> None:
            self._arrived(topic, data)
        return cb

    def _arrived(self, topic: str, data: bytes) -> None:
        """A message called back by its subscription: received now."""
        self.on_message(topic, data, time.time_ns())

    def on_handed(self, topic: str, data: bytes, msg: Any) -> None:
        """A message handed over by its publisher here (:class:`~.common.Tap`): received now.

        ``msg`` is the object ``data`` encodes: its stamp, sequence numbers, failure and true
        state are read from its fields, not parsed from the bytes again (:meth:`on_message`).
        """
        if self.finished:
            return
        recv_ns = time.time_ns()
        stamp_ns, seq, state_seq, failure = handed_fields(topic, msg, topic in self.audits)
        truth = tuple(msg.x_true or msg.x) if topic == topics.STATE and self.diverged is None else None
        self._record(topic, data, recv_ns, stamp_ns, seq, state_seq, failure, truth)

    def take(self, everything: bool = False) -> None:
        """Record, in order, what reached the intake's subscriptions; ``everything``: all of it (the end).

        Each topic is taken in turn while the loop runs on, so a topic taken later holds
        samples the earlier ones do not have yet; recorded as they come, those later samples
        opened bag splits ahead of the others (a test saw a split of commands alone).

        - Real time: a take records only what was received before it began (the middleware's
          receive stamps, system time, which a real-time bag logs) and keeps the rest for the
          next. The cut lies ``TAKE_MARGIN_NS`` before the take: a message is stamped as
          received a moment before its reader holds it.
        - Lockstep: in sample order (the stamps, sim time, which a lockstep bag logs), up to the
          sample every loop topic taken has reached (:class:`~..core.pacing.SamplePacer`): the
          receive stamps of one stream were seen lagging another's by hundreds of samples.
          At most ``HELD_MAX`` messages wait.
        """
        pacer = self.pacer
        wall_s = time.monotonic()
        batch = self.held
        for rank, (topic, handle, cls) in enumerate(self.taken):
            stamped = topic in _STAMPED
            while (got := handle.take_message(cls, True)) is not None:
                data, info = got
                received_ns = info["received_timestamp"]
                if pacer is None:
                    batch.append((received_ns, rank, topic, data, received_ns))
                    continue
                order_ns = _sample_ns(topic, data) if stamped else -1  # no stamp: written at once
                pacer.seen(topic, order_ns, wall_s)
                batch.append((order_ns, rank, topic, data, received_ns))
        batch.sort(key=_order)
        if everything:
            upto = len(batch)
        elif pacer is None:
            upto = bisect.bisect_right(batch, time.time_ns() - TAKE_MARGIN_NS, key=_order_ns)
        else:
            mark = pacer.mark(wall_s)
            upto = len(batch) if mark is None else bisect.bisect_right(batch, mark, key=_order_ns)
            upto = max(upto, len(batch) - HELD_MAX)
        self.held = batch[upto:]
        for i in range(upto):
            if self.finished:  # complete: the drain records the rest (a dropped one would read as lost)
                self.held[:0] = batch[i:upto]
                return
            _, _, topic, data, received_ns = batch[i]
            self.on_message(topic, data, received_ns)

    def offered_qos(self, name: str) -> list[Qos]:
        """The QoS each publisher of ``name`` offers, as rosbag2 records it (for replay to offer the same).

        Read by the bag writer's thread as each split opens; the graph is queried on the
        node's own thread (:meth:`refresh_qos`), at the first message and once a second.
        """
        return self.qos_cache.get(name, [])

    def refresh_qos(self) -> None:
        for name in self.names.values():
            self.qos_cache[name] = [_qos(info.qos_profile) for info in self.get_publishers_info_by_topic(name)]

    def _audit_source(self, topic: str) -> None:
        want = self.expected_publishers.get(topic)
        if want is None or self.cfg.sources.expected_publishers == 0:
            return
        # a graph query per message was the recorder's next cost; a second publisher is
        # still seen within AUDIT_EVERY_S of its first message (the nodes' own gates guard the loop)
        now = time.monotonic()
        if now < self.next_audit.get(topic, 0.0):
            return
        self.next_audit[topic] = now + AUDIT_EVERY_S
        count = self.subs[topic].get_publisher_count()
        if count != want and topic != topics.STOP:
            entry = self.untrusted.setdefault(topic, {"topic": self.names[topic], "publishers": count,
                                                      "expected": want, "node": "recorder",
                                                      "first_t_s": self.last_t_s})
            entry["publishers"] = max(entry["publishers"], count)
            entry["last_t_s"] = self.last_t_s
            if "told" not in entry:
                entry["told"] = True
                self.get_logger().error(f"untrusted source: {self.names[topic]} has {count} publishers "
                                        f"(expected {want})")

    def on_message(self, topic: str, data: bytes, recv_ns: int) -> None:
        """Audit and record one message; ``recv_ns``: when it was received (system time, ns)."""
        if self.finished:
            return
        truth: tuple[float, ...] | None = None
        try:
            stamp_ns, seq, state_seq, failure = read_fields(topic, data, topic in self.audits)
        except cdr.CdrError as exc:
            self.get_logger().error(f"{self.names[topic]}: not recorded: {exc}", throttle_duration_sec=1.0)
            return
        if topic == topics.STATE and self.diverged is None:
            try:
                truth = cdr.plant_truth(data)
            except cdr.CdrError as exc:  # recorded all the same: its stamp and number are readable
                self.get_logger().error(f"{self.names[topic]}: state unreadable: {exc}", throttle_duration_sec=1.0)
        self._record(topic, data, recv_ns, stamp_ns, seq, state_seq, failure, truth)

    def _record(self, topic: str, data: bytes, recv_ns: int, stamp_ns: int, seq: int, state_seq: int, failure: str,
                truth: tuple[float, ...] | None) -> None:
        """Audit and write one message read; ``truth``: a sample's true state, while no divergence is in."""
        self._audit_source(topic)
        if topic in self.audits:
            if not self.audits[topic].add(seq):
                return  # a retransmission, recorded once
            answered = seq if topic == topics.STATE else state_seq
            if truth is not None:
                self._watch_divergence(seq, truth)
            self.answered[topic] = max(self.answered[topic], answered)
            if failure:
                self.failure = failure
        elif topic == topics.STOP:
            self.on_stop(data)
        elif topic == topics.JOINT_STATES and not self.realtime:
            # no sequence number in a JointState: in lockstep its sim-time stamp makes each
            # sample's bytes unique, so the same bytes again are the plant's retransmission
            if data == self.last_joint_states:
                return
            self.last_joint_states = data
        # one time base per bag: sim time in lockstep (a message's log time is its sample's time;
        # /clock is recorded), the receive time in real time, as rosbag2 records
        log_ns = recv_ns if self.realtime else (stamp_ns if stamp_ns >= 0 else round(self.last_t_s * 1e9))
        if not self.qos_cache:
            self.refresh_qos()  # every publisher is matched before the first sample goes out
        self.recording.write(self.names[topic], log_ns, data)
        self.counts[topic] += 1
        if topic == topics.STATE:
            self.last_t_s = stamp_ns / 1e9 if not self.realtime else self.last_t_s + self.cfg.dt_s
            now = time.monotonic()
            self.wall_last = now
            self.recv_last_ns = recv_ns
            if self.wall_first is None:
                self.wall_first = now
                self.recv_first_ns = recv_ns
            if now - self.last_report > 0.5:
                self.last_report = now
                print(f"SCCDC_PROGRESS {self.last_t_s:.6f}", flush=True)
        # the end can come only with this topic's last answer, or once a stop, a failure or a divergence is in
        if self.expect and not self.draining and (self.answered.get(topic, -1) >= self.expect - 1 or self.failure
                                                  or self.stops or self.diverged is not None) and self._complete():
            self.finished = self.completed = True

    def _watch_divergence(self, seq: int, truth: tuple[float, ...]) -> None:
        if len(truth) != len(self.cfg.plant.k_c) or self.inside(truth):
            return  # inside, or a state of another length: the input gates name that one
        gone = divergence(seq * self.cfg.dt_s, truth, self.cfg.plant.k_c)
        if gone is None:
            return
        self.diverged = {"sample": seq, **gone}
        self.get_logger().error(f"diverged at sample {seq} (t = {gone['t']:g} s, {gone['state']}): the run ends "
                                "here, as offline")

    def on_stop(self, data: bytes) -> None:
        msg = deserialize_message(data, String)
        verdict = stop_verdict(self.cfg.supervisor.enabled, self.subs[topics.STOP].get_publisher_count())
        self.stops.append({"reason": str(msg.data)[:1000], "verdict": verdict, "t_s": self.last_t_s})
        (self.get_logger().warning if verdict == "honoured" else self.get_logger().error)(
            f"stop on {self.names[topics.STOP]} ({verdict}): {str(msg.data)[:300]}")

    def on_quiet_check(self) -> None:
        """Real time: end the recording when the loop has gone quiet after the run's expected end.

        A recorder starved of CPU (the loop's threads at SCHED_FIFO on every CPU) lost the
        last samples of a 1 kHz run on 2026-12-18; it then waited for them until the
        runner's stall detector gave up. The lost tail is counted as missing.
        """
        if self.finished or self.draining or self.wall_first is None:
            return
        now = time.monotonic()
        if now - self.wall_last < QUIET_S or now < self.wall_first + self.expect * self.cfg.dt_s + QUIET_S:
            return
        last = self.answered[topics.STATE]
        self.tail_lost = max(0, self.expect - 1 - last)
        self.get_logger().error(
            f"the loop went quiet after sample {last} of {self.expect - 1} ({QUIET_S:g} s without a sample, past the "
            f"run's expected end): the last {self.tail_lost} samples never reached the recorder (best effort, "
            "realtime.recorder_depth); the bag ends there")
        self.finished = True

    def _complete(self) -> bool:
        if any(s["verdict"] == "honoured" for s in self.stops) or self.diverged is not None:
            return True  # the drain that follows records the answers still in flight
        if self.failure:
            return self.answered[topics.STATUS] >= self.answered[topics.STATE] >= 0
        last = self.expect - 1
        return all(self.answered[t] >= last for t in self.loop)

    def drain(self, spin: Any, seconds: float = 0.3) -> None:
        """Keep recording what is still in flight (clock, diagnostics, a failure status) for a moment."""
        self.finished = False
        self.draining = True
        end = time.monotonic() + seconds
        while ok() and time.monotonic() < end:
            spin()
        self.take(everything=True)
        self.finished = True

    def audit(self) -> dict[str, Any]:
        """Recorded against published per topic, from the publishers' sequence numbers."""
        doc_topics: dict[str, Any] = {}
        ok = True
        for topic in self.recorded:
            entry: dict[str, Any] = {"recorded": self.counts[topic]}
            a = self.audits.get(topic)
            if a is not None:
                entry.update(published=a.published, missing=a.missing, duplicates=a.duplicates)
                ok = ok and a.missing == 0
            if topic == topics.STATE and self.tail_lost:
                entry["tail_lost"] = self.tail_lost
                ok = False
            doc_topics["/" + topic] = entry
        splits = self.recording.splits
        backlog = getattr(self.recording, "max_backlog", 0)
        return {"recorded_equals_published": ok, "topics": doc_topics, "splits": splits,
                "writer_max_backlog": backlog,
                "failure": self.failure or None, "diverged": self.diverged, "storage": self.cfg.bag.storage,
                "time_base": "system" if self.realtime else "sim",
                "namespace": self.get_namespace(),
                "stopped": next((s["reason"] for s in self.stops if s["verdict"] == "honoured"), None),
                "stops": self.stops,
                "untrusted_sources": [{k: v for k, v in e.items() if k != "told"} for e in self.untrusted.values()],
                "wall_s": time.monotonic() - self.started_wall,
                # first to last plant sample seen: the loop's own time, start-up excluded
                "loop_wall_s": (self.recv_last_ns - self.recv_first_ns) / 1e9}

    def exit_code(self) -> int:
        """1 when a message is missing, a source was untrusted or a stop came from elsewhere."""
        doc = self.audit()
        bad = not doc["recorded_equals_published"] or doc["untrusted_sources"] or any(
            s["verdict"] != "honoured" for s in doc["stops"])
        return 1 if bad else 0

    def close(self) -> None:
        self.take(everything=True)  # what arrived since the last take (a run ended by a signal, too)
        self.recording.close()
        doc = self.audit()
        (self.path / "recording.json").write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
        ended = ("stopped" if doc["stopped"] else "failed" if self.failure else "diverged" if self.diverged else
                 "complete" if self.completed else "interrupted")
        files = common.params_files(sys.argv)
        run = bags.run_description(files[0] if files else "", self.cfg, ended, self.get_namespace())
        (self.path / "run.json").write_text(json.dumps(run, indent=2) + "\n", encoding="utf-8")
        verdict = "recorded == published on every topic" if doc["recorded_equals_published"] else "MESSAGES MISSING"
        lines = [f"{t}: {e['recorded']} recorded" + (f" of {e['published']} published" if "published" in e else "")
                 for t, e in doc["topics"].items()]
        self.get_logger().info(f"bag closed ({doc['splits']} splits): {verdict}; " + "; ".join(lines))

    def destroy_node(self) -> None:
        if self.intake is not None:
            self.intake.destroy_node()
        super().destroy_node()


def _never(_: Any) -> None:
    """The intake's subscriptions are taken from (RecorderNode.take), never called back."""


def _order(item: tuple[int, int, str, bytes, int]) -> tuple[int, int]:
    return item[0], item[1]


def _order_ns(item: tuple[int, int, str, bytes, int]) -> int:
    return item[0]


#: the recorded topics whose messages start with a std_msgs/Header (or are a Clock)
_STAMPED = frozenset({topics.STATE, topics.ESTIMATE, topics.COMMAND, topics.STATUS, topics.DIAGNOSTICS,
                      topics.CLOCK, topics.JOINT_STATES})


def read_fields(topic: str, data: bytes, audited: bool) -> tuple[int, int, int, str]:
    """``(stamp_ns, seq, state_seq, failure)`` the recorder reads of a message's bytes; -1 and "" where none.

    Read from the CDR: deserializing each status was an eighth of the recorder's time.
    ``audited``: a loop topic, whose header carries our sequence numbers. Raises
    :class:`~.cdr.CdrError` on bytes of another layout.
    """
    if topic == topics.CLOCK:
        return cdr.clock_ns(data), -1, -1, ""
    if not audited:
        return -1, -1, -1, ""
    stamp_ns, seq, state_seq = cdr.stamp_and_seqs(data)
    if topic == topics.STATE:
        return stamp_ns, seq, -1, ""  # no state_seq in a PlantState
    return stamp_ns, seq, state_seq, cdr.status_failure(data) if topic == topics.STATUS else ""


def handed_fields(topic: str, msg: Any, audited: bool) -> tuple[int, int, int, str]:
    """What :func:`read_fields` reads of the bytes, from the message object they encode (:class:`~.common.Tap`)."""
    if topic == topics.CLOCK:
        clock = msg.clock
        return clock.sec * 1_000_000_000 + clock.nanosec, -1, -1, ""
    if not audited:
        return -1, -1, -1, ""
    stamp_ns = common.stamp_ns(msg)
    if topic == topics.STATE:
        return stamp_ns, msg.seq, -1, ""
    return stamp_ns, msg.seq, msg.state_seq, msg.failure if topic == topics.STATUS else ""


def _sample_ns(topic: str, data: bytes) -> int:
    """A lockstep message's sample time, to order a take by; -1 (at once) where unreadable (on_message says why)."""
    try:
        return cdr.clock_ns(data) if topic == topics.CLOCK else cdr.stamp_ns(data)
    except cdr.CdrError:
        return -1


def _qos(q: Any) -> Qos:
    """An rclpy QoS profile as rosbags' (rosbag2's) record of it."""
    def t(d: Any) -> QosTime:
        sec, nsec = divmod(int(d.nanoseconds), 1_000_000_000)
        return QosTime(sec, nsec)

    return Qos(QosHistory(int(q.history)), int(q.depth), QosReliability(int(q.reliability)),
               QosDurability(int(q.durability)), t(q.deadline), t(q.lifespan), QosLiveliness(int(q.liveliness)),
               t(q.liveliness_lease_duration), bool(q.avoid_ros_namespace_conventions))


def main(args: list[str] | None = None) -> int:
    return common.spin_nodes([RecorderNode], args, finished=lambda nodes: bool(nodes and nodes[0].finished))


if __name__ == "__main__":
    raise SystemExit(main())
