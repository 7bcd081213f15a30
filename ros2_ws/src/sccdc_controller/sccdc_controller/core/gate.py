"""Input gate: every incoming message is checked before any of it reaches the math.

Checks, in this order: array lengths, finiteness and magnitude of every value (before any
clamp: a NaN passes through ``min``/``max`` unchanged), the sequence number (repeats,
reordering, gaps) and the stamp (going backwards). A rejected message is counted by
reason and never used. A repeat with identical content is a lockstep retransmission,
answered from the receiver's cache; a repeat with different content is rejected.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from enum import Enum


class Verdict(Enum):
    NEW = "new"
    REPEAT = "repeat"
    REJECT = "reject"


@dataclass
class GateCounters:
    accepted: int = 0
    repeats: int = 0
    gaps: int = 0
    rejected: dict[str, int] = field(default_factory=dict)

    @property
    def rejected_total(self) -> int:
        return sum(self.rejected.values())

    def as_dict(self) -> dict[str, int]:
        out = {"accepted": self.accepted, "repeats": self.repeats, "gaps": self.gaps,
               "rejected": self.rejected_total}
        out.update({f"rejected_{k}": v for k, v in sorted(self.rejected.items())})
        return out


class InputGate:
    """The gate of one input stream.

    Parameters
    ----------
    stream
        Name for messages (``plant/state``).
    lengths
        ``{field: allowed lengths}``.
    max_abs
        Largest magnitude accepted for any value (finite values beyond it are as useless
        to the control law as infinities, e.g. ``1e308``).
    """

    def __init__(self, stream: str, lengths: Mapping[str, tuple[int, ...]], max_abs: float) -> None:
        self.stream = stream
        self.lengths = dict(lengths)
        self.max_abs = max_abs
        self.counters = GateCounters()
        self.last_seq: int | None = None
        self.last_stamp_ns: int | None = None
        self.last_content: tuple[tuple[float, ...], ...] | None = None
        self.last_reason = ""

    def snapshot(self) -> tuple[int | None, int | None, tuple[tuple[float, ...], ...] | None]:
        """The sequence state, to return to when later messages prove untrustworthy."""
        return self.last_seq, self.last_stamp_ns, self.last_content

    def restore(self, snap: tuple[int | None, int | None, tuple[tuple[float, ...], ...] | None]) -> None:
        self.last_seq, self.last_stamp_ns, self.last_content = snap

    def reject(self, reason: str, detail: str) -> Verdict:
        """Count a message refused before its fields could be read (an unreadable JointState)."""
        return self._reject(reason, detail)

    def _reject(self, reason: str, detail: str) -> Verdict:
        self.counters.rejected[reason] = self.counters.rejected.get(reason, 0) + 1
        self.last_reason = f"{self.stream}: {detail}"
        return Verdict.REJECT

    def check(self, seq: int, stamp_ns: int, fields: Mapping[str, Sequence[float]]) -> Verdict:
        """Classify one message; only ``NEW`` messages may reach the math."""
        content = []
        for name, allowed in self.lengths.items():
            values = fields[name]
            if len(values) not in allowed:
                return self._reject("length", f"{name} has {len(values)} values, expected {allowed}")
            for v in values:
                if not math.isfinite(v):
                    return self._reject("non_finite", f"{name} contains {v!r}")
                if abs(v) > self.max_abs:
                    return self._reject("magnitude", f"{name} contains {v!r} beyond {self.max_abs:g}")
            content.append(tuple(values))
        frozen = tuple(content)
        if self.last_seq is not None:
            if seq == self.last_seq:
                if frozen == self.last_content and stamp_ns == self.last_stamp_ns:
                    self.counters.repeats += 1
                    return Verdict.REPEAT
                return self._reject("repeated_seq", f"sequence number {seq} repeated with other content")
            if seq < self.last_seq:
                return self._reject("reordered", f"sequence number {seq} after {self.last_seq}")
            if self.last_stamp_ns is not None and stamp_ns < self.last_stamp_ns:
                return self._reject("stamp_backwards", f"stamp {stamp_ns} ns after {self.last_stamp_ns} ns")
            if seq > self.last_seq + 1:
                self.counters.gaps += 1
        self.last_seq, self.last_stamp_ns, self.last_content = seq, stamp_ns, frozen
        self.counters.accepted += 1
        return Verdict.NEW


@dataclass
class SourceEpisode:
    """One spell of an input topic with an unexpected number of publishers."""

    topic: str
    count: int
    expected: int
    first_s: float
    last_s: float


class SourceCheck:
    """The publisher gate of a node: act on an input only while its publisher count is expected.

    These ROS 2 wheels have no SROS2, so nothing authenticates a publisher; a second
    publisher on an input topic is a forged (or stray) source, and anything computed from
    the stream could follow it. ``expected`` maps each gated input topic to its count
    (``sources.expected_publishers``, 0 there disables the gate); ``match_lag_s`` is
    ``sources.match_lag_s`` (:meth:`matching`). :meth:`check` returns the
    reason the sources are untrusted, or None; the node acts on nothing meanwhile (the
    plant applies its safe command) and reports the reason at ERROR. Episodes are kept
    for ``recording.json`` and the exit code.
    """

    def __init__(self, expected: Mapping[str, int], match_lag_s: float, enabled: bool = True) -> None:
        self.expected = dict(expected)
        self.match_lag_s = match_lag_s
        self.enabled = enabled
        self.reason = ""
        self.episodes: list[SourceEpisode] = []
        self.withheld = 0
        self._open: dict[str, SourceEpisode] = {}
        #: per topic, the first and the last message of a spell that came at a count of 0
        self._lag: dict[str, tuple[float, float]] = {}

    def _off(self, counts: Mapping[str, int]) -> dict[str, int]:
        """The gated topics of ``counts`` off their expected count, with their count."""
        return {t: c for t, c in counts.items() if c != self.expected.get(t, c)}

    def check(self, counts: Mapping[str, int], now_s: float) -> str | None:
        """``counts``: the current publisher count of each gated topic."""
        if not self.enabled:
            return None
        bad = self._off(counts)
        for topic in list(self._open):
            if topic not in bad:
                del self._open[topic]
        for topic, count in bad.items():
            ep = self._open.get(topic)
            if ep is None or ep.count != count:
                ep = SourceEpisode(topic, count, self.expected[topic], now_s, now_s)
                self._open[topic] = ep
                self.episodes.append(ep)
            ep.last_s = now_s
        if not bad:
            self.reason = ""
            return None
        text = ", ".join(f"{t} has {c} publishers (expected {self.expected[t]})" for t, c in sorted(bad.items()))
        self.reason = f"untrusted source: {text}; a second publisher is a forged or stray source"
        self.withheld += 1
        return self.reason

    def matching(self, counts: Mapping[str, int], arrived: Sequence[str], now_s: float) -> bool:
        """Whether messages in hand on ``arrived`` came before their reader counted their publisher.

        A message proves it has a publisher, so a count of 0 on the topic it came on is the
        reader's bookkeeping behind the delivery (Fast DDS matches on its discovery thread and
        delivers on its receive thread), not a missing or a second source. True where every
        topic off its expected count is such a topic and its spell of such messages began at
        most ``match_lag_s`` ago: the node then withholds them, as from a publisher not yet
        matched, and no episode opens (``withheld`` counts them). A spell ends at a gap of more
        than ``match_lag_s`` between its messages; past it :meth:`check` decides as for
        any count. A second publisher (a count above the expected one) is never such a case;
        with ``match_lag_s`` 0 nothing is.
        """
        if not self.enabled or self.match_lag_s == 0.0:
            return False
        bad = self._off(counts)
        if not bad or any(c != 0 or t not in arrived for t, c in bad.items()):
            return False
        young = True
        for topic in bad:
            first, last = self._lag.get(topic, (now_s, now_s))
            if now_s - last > self.match_lag_s:
                first = now_s
            self._lag[topic] = (first, now_s)
            young = young and now_s - first <= self.match_lag_s
        if young:
            self.withheld += 1
        return young

    @property
    def changed(self) -> bool:
        """Whether the last check opened an episode (log once per episode, not per sample)."""
        return any(ep.first_s == ep.last_s for ep in self._open.values())

    def summary(self) -> list[dict[str, object]]:
        return [{"topic": e.topic, "publishers": e.count, "expected": e.expected, "first_s": e.first_s,
                 "last_s": e.last_s} for e in self.episodes]


def stop_verdict(enabled: bool, publishers: int) -> str:
    """Whether a stop on ``supervisor/stop`` is honoured (``"honoured"``, else why it is ignored).

    A stop counts only where a supervisor is configured and from exactly one publisher:
    without authentication (no SROS2 here) anyone could publish one, and an unexpected stop
    must not silently end a run. It is reported at ERROR and the run's verdict is bad.
    """
    if not enabled:
        return "ignored: no supervisor is configured (supervisor.enabled is false)"
    if publishers != 1:
        return f"ignored: supervisor/stop has {publishers} publishers, expected exactly the supervisor"
    return "honoured"


class SequenceAudit:
    """Which sequence numbers of one publisher arrived, in memory bounded by their disorder.

    A publisher numbers its messages 0, 1, 2, ...; ``published`` is the highest seen + 1 and
    ``missing`` the numbers below it that never came. Only numbers above the contiguous
    prefix are kept, so a run of any length costs a few integers.
    """

    def __init__(self) -> None:
        self.prefix = 0  # every number below this arrived
        self.ahead: set[int] = set()
        self.received = 0
        self.duplicates = 0
        self.highest = -1

    def add(self, seq: int) -> bool:
        """Record ``seq``; False when it is a repeat (written once)."""
        if seq < self.prefix or seq in self.ahead:
            self.duplicates += 1
            return False
        self.received += 1
        self.highest = max(self.highest, seq)
        if seq == self.prefix:
            self.prefix += 1
            while self.prefix in self.ahead:
                self.ahead.discard(self.prefix)
                self.prefix += 1
        else:
            self.ahead.add(seq)
        return True

    @property
    def published(self) -> int:
        return self.highest + 1

    @property
    def missing(self) -> int:
        return self.published - self.received
