"""Every decision the controller node takes, without middleware.

The node turns messages into arrays and hands each matched (state, estimate) sample to
:meth:`ControllerCore.step`, which answers what to send:

``ACT``
    the law's command (or the fallback law's, once the observer diverged);
``SAFE``
    the watchdog's safe command (real time: an input went stale, or recovery is pending);
``FAIL``
    the law cannot be evaluated (a barrier crossed, a math error): send nothing, say why.

Around it: runtime gain changes (validated, tried at the current sample, then swapped
in before the next one), the observer-health latch onto FLC, the recovery check before
leaving safe mode, constraint margins and the BLF value for the status message.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum

from .config import Config
from .errors import LAW_FAILURES, BarrierCrossedError, ConfigError
from .eso import EsoBank
from .laws import GainUpdate, Law, make_controller
from .model import PlantModel
from .watchdog import Mode, Watchdog


def margins(x: Sequence[float], k_c: Sequence[float]) -> list[float]:
    """Constraint margins ``k_ci - |x_i|`` (negative: violated)."""
    return [kc - abs(v) for kc, v in zip(k_c, x, strict=True)]


def blf_value(b: Sequence[float], L: Sequence[float], z: Sequence[float]) -> float:
    """``V_n = sum_i (b_i / 2) log(L_i^2 / (L_i^2 - z_i^2))``; 0 unless every ``|z_i| < L_i``."""
    if len(z) != len(L) or not all(abs(zi) < Li for zi, Li in zip(z, L, strict=True)):
        return 0.0
    return sum(0.5 * bi * math.log(Li * Li / (Li * Li - zi * zi)) for bi, Li, zi in zip(b, L, z, strict=True))


class InnovationCheck:
    """Observer health: the first innovation ``|x_j - xh_j|`` beyond ``eso.innovation_limit``."""

    def __init__(self, bank: EsoBank, limits: Sequence[float]) -> None:
        self.pairs = bank.xh_positions()
        self.limits = tuple(limits)

    def __call__(self, x: Sequence[float], q: Sequence[float]) -> str | None:
        for j, k in self.pairs:
            innovation = abs(x[j] - q[k])
            if not innovation <= self.limits[j]:
                return f"|x{j + 1} - xh{j + 1}| = {innovation:.6g} > {self.limits[j]:.6g}"
        return None


class Kind(Enum):
    ACT = "act"
    SAFE = "safe"
    FAIL = "fail"


@dataclass(frozen=True)
class Answer:
    """What the controller sends for one sample."""

    kind: Kind
    u: float
    z: tuple[float, ...]
    active: str  # the law that answered: sccdc, "flc (fallback)", safe-hold, safe-zero
    reason: str = ""
    note: str = ""  # something to log once (gains in effect, safe mode left, fallback latched)


class ControllerCore:
    """The controller's books: law, fallback, watchdog, pending gains, failure."""

    def __init__(self, cfg: Config, plant: PlantModel, bank: EsoBank, law: Law,
                 watchdog: Watchdog | None = None) -> None:
        self.cfg = cfg
        self.law = law
        self.bank = bank
        self.k_c = cfg.plant.k_c
        self.dt_s = cfg.dt_s
        self.watchdog = watchdog
        self.recover_z_fraction = cfg.watchdog.recover_z_fraction
        self.last_sample = cfg.steps
        self.innovation = InnovationCheck(bank, cfg.eso.innovation_limit)
        self.fallback: Law | None = None
        if law.uses_disturbance_estimate and self.innovation.pairs:
            # FLC: the same model compensation without the observer's disturbance estimate
            self.fallback = make_controller(cfg, plant, bank, "flc")
        self.degraded = ""
        self.failed: str | None = None
        self.pending: GainUpdate | None = None
        self.last: tuple[int, tuple[float, ...], tuple[float, ...]] | None = None  # (seq, x, q) acted on

    @property
    def active(self) -> Law:
        return self.fallback if self.degraded and self.fallback is not None else self.law

    # -- runtime gain changes ------------------------------------------------------------
    def propose(self, cfg: Config) -> str | None:
        """Validate new parameters for the running law; None accepts them (in effect next sample).

        Refused: a change of the law, a non-Hurwitz observer, and gains with which the law
        evaluated at the last sample would cross a barrier or fail.
        """
        if cfg.controller.law != self.law.name:
            return "controller.law cannot change while the loop runs; restart the node"
        findings = self.bank.hurwitz_findings(cfg)
        if findings:
            return "; ".join(findings)
        try:
            update = self.law.propose(cfg)
        except ConfigError as exc:
            return str(exc)
        if self.last is not None:
            seq, x, q = self.last
            t = seq * self.dt_s
            try:
                self.law.trial(update, t, x, q)
            except BarrierCrossedError as exc:
                return (f"infeasible at the current sample (t = {t:.6g} s): with these gains "
                        f"|z{exc.index}| = {abs(exc.z):.6g} would reach L{exc.index} = {exc.L:.6g}")
            except LAW_FAILURES as exc:
                return f"the law cannot be evaluated with these gains: {exc}"
        self.pending = update
        return None

    # -- one sample -----------------------------------------------------------------------
    def step(self, seq: int, x: tuple[float, ...], q: tuple[float, ...], now_s: float | None = None,
             stamp_s: float | None = None) -> Answer:
        """The answer to the matched sample ``seq`` (state ``x``, observer state ``q``)."""
        note = ""
        wd = self.watchdog
        if wd is not None and now_s is not None:
            mode = wd.sample(now_s, seq, stamp_s)
            if mode is Mode.RECOVERING:
                why = self.recovery_check(seq, x, q)
                if why is None:
                    entered = wd.episodes[-1].entered_s
                    wd.recovered(now_s)
                    note = (f"watchdog: fresh data and a feasible state at sample {seq}; the law acts again after "
                            f"{now_s - entered:.3f} s in safe mode")
                else:
                    return self._safe(f"still in safe mode, {why}")
            elif mode is Mode.SAFE:
                return self._safe(wd.reason)
            if seq >= self.last_sample:
                wd.disarm()  # the plant's last sample: it stops now by design, which is no fault
        if self.pending is not None:
            self.law.apply(self.pending)
            self.pending = None
            note = (note + "; " if note else "") + f"new gains in effect from sample {seq}"
        if self.fallback is not None and not self.degraded:
            beyond = self.innovation(x, q)
            if beyond is not None:
                self.degraded = f"observer diverging: {beyond} at sample {seq}; fallback law FLC"
                note = (note + "; " if note else "") + self.degraded
        law = self.active
        t = seq * self.dt_s
        try:
            out = law.compute(t, x, q)
        except BarrierCrossedError as exc:
            return self._fail(str(exc.at(t)), (exc.z,))
        except LAW_FAILURES as exc:
            return self._fail(f"control law failed at t = {t:.6g} s: {exc}", ())
        u = out[0]
        if not -math.inf < u < math.inf:
            return self._fail(f"non-finite input u = {u!r} at t = {t:.6g} s", ())
        law.advance(t, x, self.dt_s)
        if wd is not None:
            wd.acted(u)
        self.last = (seq, x, q)
        active = "flc (fallback)" if law is not self.law else law.name
        return Answer(Kind.ACT, u, tuple(self.law.layout.z(out)) if law is self.law else (), active, note=note)

    def _safe(self, reason: str) -> Answer:
        assert self.watchdog is not None
        return Answer(Kind.SAFE, self.watchdog.safe_command(), (), f"safe-{self.watchdog.p.safe_mode}", reason)

    def _fail(self, why: str, z: tuple[float, ...]) -> Answer:
        self.failed = why
        return Answer(Kind.FAIL, math.nan, z, self.active.name, why)

    def fail(self, why: str) -> None:
        """An outside reason to stop acting (the supervisor's stop)."""
        if self.failed is None:
            self.failed = why

    def recovery_check(self, seq: int, x: Sequence[float], q: Sequence[float]) -> str | None:
        """The check before leaving safe mode: constraints, observer and barriers at this sample."""
        for i, (xi, kc) in enumerate(zip(x, self.k_c, strict=True)):
            if not abs(xi) < kc:
                return f"|x{i + 1}| = {abs(xi):.6g} is not inside k_c{i + 1} = {kc:.6g}"
        beyond = self.innovation(x, q)
        if beyond is not None:
            return beyond
        t = seq * self.dt_s
        law = self.active
        try:
            out = law.compute(t, x, q)
        except BarrierCrossedError as exc:
            return str(exc.at(t))
        except LAW_FAILURES as exc:
            return f"the law cannot be evaluated: {exc}"
        if not -math.inf < out[0] < math.inf:
            return f"the law gives u = {out[0]!r}"
        barriers = law.barriers
        if barriers:
            # near a barrier the BLF gain 1/(L^2 - z^2) is large and the sampled loop can go
            # unstable: resuming at |z1| close to L1 after a 1 s stale spell (dt 5 ms) sent
            # Example 2 to |x|/k_c = 1669; resume only well inside the barriers
            frac = self.recover_z_fraction
            for i, (zi, Li) in enumerate(zip(law.layout.z(out), barriers, strict=True)):
                if abs(zi) > frac * Li:
                    return f"|z{i + 1}| = {abs(zi):.6g} > {frac:g} L{i + 1} = {frac * Li:.6g}"
        return None

    def status(self, x: Sequence[float], z: Sequence[float], acted: bool) -> tuple[list[float], float, bool, bool]:
        """``(margins, blf, violation, feasible)`` of a sample for the status message."""
        m = margins(x, self.k_c)
        law = self.law
        blf = 0.0
        if acted and law.barriers is not None and law.blf_weights is not None and not self.degraded:
            blf = blf_value(law.blf_weights, law.barriers, z)
        violation = any(v < 0.0 for v in m)
        return m, blf, violation, acted and not violation
