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
