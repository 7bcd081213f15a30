"""Which of the messages a lockstep recorder has taken it may write now: a sample-time watermark.

A lockstep bag is split by the samples' sim time, each message going into the split open
when it is written. The recorder of its own process takes what its subscriptions hold every
``bag.take_period_s``. One reliable stream can reach it late: under load the plant's and the
ESO's samples were seen 0.1-0.3 s behind the controller's commands, their writers repairing
them in a burst. Written in the order received, the commands opened the next splits, so a
split closed without a hundred of its states, and those came into a later split.

So in lockstep the recorder writes, in sample order, only what every loop topic it takes has
reached (:meth:`SamplePacer.mark`) and holds the rest for a later take. A topic that has sent
nothing for ``hold_s`` of wall time (the loop stopped at a failure, a node is gone) holds
nobody back; the end of the run writes everything.
"""

from __future__ import annotations

from collections.abc import Iterable


class SamplePacer:
    """Each paced topic's latest sample time and when it came, for :meth:`mark`."""

    def __init__(self, topics: Iterable[str], hold_s: float) -> None:
        if not hold_s > 0.0:
            raise ValueError(f"hold_s = {hold_s!r}: valid: > 0 s")
        self.hold_s = hold_s
        #: topic -> (latest sample time [ns], wall time of its last message [s]); None: nothing yet
        self.reached: dict[str, tuple[int, float] | None] = dict.fromkeys(topics)

    def seen(self, topic: str, stamp_ns: int, now_s: float) -> None:
        """A message of ``topic`` stamped ``stamp_ns`` was taken at ``now_s`` (other topics are not paced)."""
        if topic not in self.reached:
            return
        last = self.reached[topic]
        self.reached[topic] = (stamp_ns if last is None else max(last[0], stamp_ns), now_s)

    def mark(self, now_s: float) -> int | None:
        """The latest sample time every active paced topic has reached; None: no limit.

        A topic is active from its first message until ``hold_s`` passes without one; one not
        heard from yet holds nobody back.
        """
        active = [r[0] for r in self.reached.values() if r is not None and now_s - r[1] < self.hold_s]
        return min(active) if active else None
