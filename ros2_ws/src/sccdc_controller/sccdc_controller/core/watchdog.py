"""Watchdog of the real-time loop: stale inputs, a defined safe mode, and a checked recovery.

A sampled controller acting on an old state acts on a plant that is no longer there. The
watchdog decides, from what arrives and when, whether the law may act:

``NOMINAL``
    Fresh samples arrive; the law acts, and its command is remembered as the last safe one.
``SAFE``
    An input went stale: a deadline was missed (no sample within
    ``watchdog.deadline_periods``), a publisher lost liveliness, or a sample arrived older
    than ``watchdog.max_age_periods``. The controller sends the safe command (``hold``:
    the last command computed from fresh data; ``zero``: ``u = 0``) every period.
``RECOVERING``
    Fresh samples are back. After ``watchdog.recover_samples`` fresh samples with no stale
    event among them (lost samples in between are allowed) the caller runs the
    feasibility check at the current sample (barriers, constraints, observer innovation);
    only when it passes does the law act again. A stale
    event while recovering goes back to ``SAFE`` and restarts the count.

The node feeds the events (QoS callbacks, sample arrivals, and a timer that asks
:meth:`Watchdog.expired`, so that staleness is caught even if a QoS event callback is
lost) with wall-clock times; this module only keeps the books, so it is tested without
middleware.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

from .config import Config, SafeMode


class Mode(Enum):
    NOMINAL = "nominal"
    SAFE = "safe"
    RECOVERING = "recovering"


@dataclass(frozen=True)
class WatchdogParams:
    """Validated watchdog settings, in seconds (periods times ``dt_s``)."""

    deadline_s: float
    max_age_s: float  # 0: the age check is off
    lease_s: float
    recover_samples: int
    safe_mode: SafeMode

    @classmethod
    def from_config(cls, cfg: Config) -> WatchdogParams:
        w = cfg.watchdog
        return cls(deadline_s=w.deadline_s, max_age_s=w.max_age_s, lease_s=w.lease_s,
                   recover_samples=w.recover_samples, safe_mode=w.safe_mode)


@dataclass
class Episode:
    """One stay in safe mode, for diagnostics and the fault-injection figures."""

    reason: str
    entered_s: float
    last_fresh_s: float | None  # arrival of the last fresh sample before it
    recovered_s: float | None = None


class Watchdog:
    """The books of one controller's watchdog (see the module docstring)."""

    def __init__(self, params: WatchdogParams) -> None:
        self.p = params
        self.mode = Mode.NOMINAL
        self.last_safe_u = 0.0
        self.last_fresh_s: float | None = None
        self.last_seq: int | None = None
        self.run = 0  # fresh samples since the last stale event
        self.episodes: list[Episode] = []
        self.disarmed = False

    def disarm(self) -> None:
        """The run is over (the plant's last sample): silence from now on is expected."""
        self.disarmed = True

    @property
    def reason(self) -> str:
        return self.episodes[-1].reason if self.mode is not Mode.NOMINAL and self.episodes else ""

    def safe_command(self) -> float:
        return self.last_safe_u if self.p.safe_mode == "hold" else 0.0

    def acted(self, u: float) -> None:
        """The law acted on fresh data with ``u``: the command ``hold`` falls back to."""
        self.last_safe_u = u

    def stale(self, now_s: float, reason: str) -> bool:
        """An input went stale; returns True when this enters safe mode (not already in it).

        Armed by the first fresh sample: before it nothing is stale, the loop has not
        started (and nothing is commanded either); :meth:`disarm` ends the watch.
        """
        if self.last_fresh_s is None or self.disarmed:
            return False
        self.run = 0
        if self.mode is Mode.SAFE:
            return False
        if self.mode is Mode.RECOVERING:
            self.mode = Mode.SAFE
            self.episodes[-1].reason = reason
            return False
        self.mode = Mode.SAFE
        self.episodes.append(Episode(reason, now_s, self.last_fresh_s))
        return True

    def expired(self, now_s: float) -> bool:
        """No fresh sample for longer than the deadline (the timer's check, beside the QoS event)."""
        return (self.mode is Mode.NOMINAL and not self.disarmed and self.last_fresh_s is not None
                and now_s - self.last_fresh_s > self.p.deadline_s)

    def sample(self, now_s: float, seq: int, stamp_s: float | None) -> Mode:
        """A gated, new sample arrived at ``now_s``; returns the mode to act in.

        ``stamp_s`` is when the plant took the sample on the same clock as ``now_s`` (None
        skips the age check). A sample older than ``max_age_s`` is a stale event itself.
        Returns ``RECOVERING`` once ``recover_samples`` fresh samples are in a row: the
        caller then checks feasibility and calls :meth:`recovered` or :meth:`stale`.
        """
        armed = self.last_fresh_s is not None
        if armed and self.p.max_age_s > 0.0 and stamp_s is not None and now_s - stamp_s > self.p.max_age_s:
            self.stale(now_s, f"state sample {seq} is {1e3 * (now_s - stamp_s):.3g} ms old "
                              f"(> {1e3 * self.p.max_age_s:.3g} ms)")
            self.last_seq = seq
            return Mode.SAFE
        # gaps in seq are allowed: under loss the samples that do arrive are fresh, and a
        # gap long enough to matter is a missed deadline, which restarts the count
        self.run += 1
        self.last_seq = seq
        self.last_fresh_s = now_s
        if self.mode is Mode.SAFE:
            self.mode = Mode.RECOVERING
        if self.mode is Mode.RECOVERING and self.run < self.p.recover_samples:
            return Mode.SAFE
        return self.mode

    def recovered(self, now_s: float) -> None:
        """The feasibility check passed at a fresh sample: the law acts again."""
        self.mode = Mode.NOMINAL
        self.episodes[-1].recovered_s = now_s
