"""Metrics and figures of a recorded run, computed exactly as for an offline run.

A bag's ``run.json`` names the config that produced it, but a bag is input like any other:
:func:`result_from_bag` checks the description against the recorded data before any metric
is computed from it. The commands recorded for the law must be what the law of that
config computes at the recorded state and estimate, the estimates what its observers
compute from the recorded states, the margins those of its ``plant.k_c``, the status
messages must name its controller, the stamps must follow its ``dt_s``, and a complete
run must hold ``duration_s / dt_s + 1`` samples. A mismatch, or a non-finite value the stack
answered, is a :class:`~.core.errors.BagError`. A run whose true state diverged ends at that
sample, as offline (the recorder stops there too).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from . import bags
from .core.errors import LAW_FAILURES, BagError, BarrierCrossedError
from .core.metrics import DIVERGED_FACTOR, RunMetrics, divergence
from .core.plant import Actuator
from .core.simulate import DEFAULT_MAX_SAMPLES, Loop, SimResult, _assemble, _Chunks

#: relative agreement the recomputed commands and estimates must reach (lockstep: bitwise)
VERIFY_RTOL = 1e-9
_FALLBACK_LABELS = ("flc (fallback)", "safe-hold", "safe-zero")


def _close(a: float, b: float) -> bool:
    return abs(a - b) <= VERIFY_RTOL * max(1.0, abs(a), abs(b))


class _Verifier:
    """Recomputes what the recorded loop must have computed, sample by sample."""

    def __init__(self, loop: Loop, path: str | Path, lockstep: bool) -> None:
        self.loop = loop
        self.path = path
        self.lockstep = lockstep
        self.k_c = loop.cfg.plant.k_c
        self.law = loop.law
        self.law.reset()
        self.prev: bags.Sample | None = None
        self.prev_applied = 0.0
        self.gaps = 0
        self.stamp_errors = 0
        self.periods: list[float] = []

    def fail(self, s: bags.Sample, what: str) -> BagError:
        return BagError(f"{self.path}: {what} at sample {s.seq}; run.json does not describe this recording "
                        "(edited, or from another config)")

    def sample(self, s: bags.Sample) -> None:
        cfg = self.loop.cfg
        bags.check_finite(s, self.path)
        t = s.seq * cfg.dt_s
        if self.lockstep and abs(s.stamp_ns - round(t * 1e9)) > 1000:
            raise self.fail(s, f"the stamp {s.stamp_ns} ns is not the sample time {t:.9g} s of dt_s = {cfg.dt_s:g}")
        if s.margin:
            if len(s.margin) != len(self.k_c):
                raise self.fail(s, f"{len(s.margin)} margins for a plant of order {len(self.k_c)}")
            for i, (m, x, kc) in enumerate(zip(s.margin, s.x, self.k_c, strict=True)):
                if not _close(m + abs(x), kc):
                    raise self.fail(s, f"the recorded margin of x{i + 1} gives k_c{i + 1} = {m + abs(x):.9g}, the "
                                       f"config says {kc:g}")
        if s.controller and s.controller != self.law.name and s.controller not in _FALLBACK_LABELS:
            raise self.fail(s, f"the status names the controller {s.controller!r}, the config {self.law.name!r}")
        prev = self.prev
        if prev is not None and prev.q is not None and s.q is not None:
            gap = s.seq - prev.seq
            if gap == 1:
                q = self.loop.observers.step(prev.x, s.x, (s.u_applied_before,), prev.q, self.loop.observers.constants)
                if not all(_close(a, b) for a, b in zip(q, s.q, strict=True)):
                    raise self.fail(s, "the recorded estimate is not what the config's observers compute from the "
                                       "recorded states")
            else:
                self.gaps += 1
            if not self.lockstep and gap > 0:
                self.periods.append((s.stamp_ns - prev.stamp_ns) / 1e9 / gap)
        if s.answered and s.controller == self.law.name:
            assert s.q is not None and s.u is not None
            try:
                u = self.law.compute(t, s.x, s.q)[0]
            except (BarrierCrossedError, *LAW_FAILURES):
                raise self.fail(s, "the law of the config cannot be evaluated where the recorded one acted") from None
            if not _close(u, s.u):
                raise self.fail(s, f"the recorded command u = {s.u:.12g} is not what the config's law computes "
                                   f"there ({u:.12g})")
            # as the node does: a stateful law (PI) advances on the samples it acted on
            self.law.advance(t, s.x, cfg.dt_s)
        self.prev = s

    def finish(self) -> None:
        if self.periods:
            med = float(np.median(self.periods))
            if not 0.9 * self.loop.cfg.dt_s <= med <= 1.1 * self.loop.cfg.dt_s:
                raise BagError(f"{self.path}: the recorded samples are {med:.6g} s apart, the config's dt_s is "
                               f"{self.loop.cfg.dt_s:g}; run.json does not describe this recording")


def _rows(loop: Loop, path: str | Path, verify: bool, lockstep: bool,
          failure: list[bags.Sample], diverged: list[dict[str, Any]]) -> Iterator[tuple[float, ...]]:
    """The recorded samples as the simulator's rows: ``(t, x_true, x, q, out, u_applied)``.

    As offline, the run ends at the first sample whose true state has diverged
    (:func:`~.core.metrics.divergence`, non-finite included): it is kept if it was answered,
    what follows is the aftermath of a bad run, not a record to verify. A non-finite state
    that was answered is a :class:`BagError`: the stack's gates never answer one.
    """
    cfg = loop.cfg
    lay = loop.law.layout
    n_rest = lay.width - 1 - lay.n_z
    actuator = Actuator(cfg.plant.u_max, cfg.plant.du_max, cfg.dt_s)
    verifier = _Verifier(loop, path, lockstep) if verify else None
    held: bags.Sample | None = None
    n = len(cfg.plant.k_c)
    for s in bags.samples(path):
        if len(s.x) != n or len(s.x_true) != n:
            raise BagError(f"{path}: sample {s.seq} holds {len(s.x)} states ({len(s.x_true)} true ones), the "
                           f"config's plant has {n}; run.json does not describe this recording")
        gone = divergence(s.seq * cfg.dt_s, s.x_true, cfg.plant.k_c)
        if gone is not None:
            diverged[:] = [gone]
            finite = all(math.isfinite(v) for v in (*s.x, *s.x_true))
            kept = s.answered and finite
            if verifier is not None and (kept or s.q is not None or s.u is not None):
                # the gates of the ESO and the controller refuse a non-finite state: an
                # answer to one is no record of this stack (check_finite says so)
                verifier.sample(s)
            if held is not None:
                yield _row(cfg.dt_s, held, lay.n_z, n_rest, s.u_applied_before)
            held = s if kept else None
            break
        if verifier is not None:
            verifier.sample(s)
        if not s.answered:
            if s.q is not None and s.u is None:
                failure[:] = [s]  # a sample the law did not answer: the last one of a failed run
            continue
        if held is not None:
            yield _row(cfg.dt_s, held, lay.n_z, n_rest, s.u_applied_before)
        held = s
    if held is not None:
        assert held.u is not None
        yield _row(cfg.dt_s, held, lay.n_z, n_rest, actuator.apply(held.u, held.u_applied_before))
    if verifier is not None:
        verifier.finish()


def _row(dt: float, s: bags.Sample, n_z: int, n_rest: int, applied: float) -> tuple[float, ...]:
    assert s.q is not None and s.u is not None
    z = s.z if s.z is not None and len(s.z) == n_z else (math.nan,) * n_z
    return (s.seq * dt, *s.x_true, *s.x, *s.q, s.u, *z, *(math.nan,) * n_rest, applied)


def result_from_bag(loop: Loop, path: str | Path, wall_s: float, *, verify: bool = True,
                    run: dict[str, Any] | None = None, max_samples: int = DEFAULT_MAX_SAMPLES) -> SimResult:
    """A :class:`SimResult` from a recorded run (t = sample number x dt, as the loop uses).

    ``run`` is the bag's ``run.json``: a run it calls complete must hold every sample. A
    barrier crossing is reconstructed by evaluating the law at the recorded state and
    estimate of the sample that failed, which gives the same i, z and L the loop saw.
    """
    cfg = loop.cfg
    duration = cfg.duration_s
    m = RunMetrics(law=loop.law.name, k_c=cfg.plant.k_c, barriers=loop.law.barriers, n_z=loop.law.layout.n_z,
                   n_alpha=loop.law.layout.n_alpha, duration_s=duration, dt_s=cfg.dt_s, u_limit=cfg.plant.u_max,
                   du_limit=cfg.plant.du_max)
    expected = cfg.steps + 1
    chunks = _Chunks(loop, m, max(1, math.ceil(expected / max(1, max_samples))), len(loop.observers.q0))
    failed: list[bags.Sample] = []
    diverged: list[dict[str, Any]] = []
    rows: list[tuple[float, ...]] = []
    lockstep = cfg.timing.mode == "lockstep"
    count = 0
    for row in _rows(loop, path, verify, lockstep, failed, diverged):
        rows.append(row)
        count += 1
        if len(rows) >= 8192:
            chunks.flush(rows, last=False)
    chunks.flush(rows, last=True)
    if count == 0:
        raise BagError(f"{path}: no complete sample (state, estimate and command) in the bag")
    if verify and run is not None and run.get("ended") == "complete" and lockstep and count != expected \
            and not diverged:
        raise BagError(f"{path}: run.json calls the run complete, {duration:g} s at dt_s = {cfg.dt_s:g} "
                       f"({expected} samples), but the bag holds {count}")
    if verify and run is not None and run.get("ended") == "diverged" and not diverged:
        raise BagError(f"{path}: run.json says the run ended where a state diverged, but no recorded true state is "
                       f"beyond {DIVERGED_FACTOR:g} k_ci")
    crossed: BarrierCrossedError | None = None
    if failed:
        s = failed[0]
        assert s.q is not None
        ts = s.seq * cfg.dt_s
        try:
            loop.law.compute(ts, s.x, s.q)
        except BarrierCrossedError as exc:
            crossed = exc.at(ts)
        except LAW_FAILURES:
            pass
    res = _assemble(loop, chunks.series(), m, crossed, diverged[0] if diverged else None, None, wall_s, count - 1,
                    chunks.stride)
    res.extra["samples"] = count
    return res


def realtime_section(path: str | Path, dt_s: float) -> dict[str, Any]:
    """The ``realtime`` metrics of a real-time run's bag (None where a quantity was not measured).

    Period jitter, state-to-command latency and late commands are the plant's own books
    (its last diagnostics: it stamps each sample and sees each command arrive); safe-mode
    entries and unanswered samples come from the controller's statuses.
    """
    names = bags.loop_names(path)
    diag = names["/plant/state"][: -len("/plant/state")] + "/diagnostics"
    values: dict[str, float] = {}
    for _, _, msg in bags.messages(path, (diag,)):
        for status in msg.status:
            if status.name.rsplit("/", 1)[-1] == "plant_sim":
                for kv in status.values:
                    try:
                        values[str(kv.key)] = float(kv.value)
                    except ValueError:
                        continue
    entries = unanswered = 0
    safe = False
    for s in bags.samples(path):
        now = s.controller.startswith("safe")
        entries += now and not safe
        safe = now
        unanswered += not s.controller

    def get(key: str) -> float | None:
        v = values.get(key)
        return v if v is not None and math.isfinite(v) else None

    cycles = get("cycles")
    late = get("late")
    return {"rate_hz": 1.0 / dt_s, "cycles": int(cycles) if cycles is not None else None,
            "late": int(late) if late is not None else None,
            "jitter_p50_ms": get("jitter_p50_ms"), "jitter_p99_ms": get("jitter_p99_ms"),
            "latency_p50_ms": get("latency_p50_ms"), "latency_p99_ms": get("latency_p99_ms"),
            "safe_mode_entries": entries, "samples_without_status": unanswered}


def recording_summary(path: str | Path) -> dict[str, Any] | None:
    f = Path(path) / "recording.json"
    return bags.read_json(f, "recording summary") if f.exists() else None
