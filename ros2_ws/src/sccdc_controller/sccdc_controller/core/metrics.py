"""Metrics of a closed-loop run, computed as the run goes, in memory independent of its length.

The simulator (and the bag reader) hand over samples in chunks of arrays; the
accumulator keeps running maxima, sums and counts only. The same class computes the
metrics of an offline run and of a recorded one, so the two documents agree field for
field. Nothing here is ever NaN: a quantity with no sample is ``None``, and samples that
carry no ``z`` (a real-time safe-mode answer) are counted as such.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: a state beyond this many times its constraint has diverged: the run stops there
DIVERGED_FACTOR = 1e3
#: "near a bound": within this fraction of k_ci
NEAR_BOUND = 0.05


def divergence(t_s: float, x: tuple[float, ...] | list[float], k_c: tuple[float, ...]) -> dict[str, Any] | None:
    """``{"t", "state"}`` of the first state beyond ``DIVERGED_FACTOR`` k_ci (or non-finite); None if none is.

    The one criterion of a diverged run, offline and recorded alike, so both name the same
    sample and state.
    """
    for i, (v, k) in enumerate(zip(x, k_c, strict=True)):
        if not abs(v) <= DIVERGED_FACTOR * k:
            return {"t": t_s, "state": f"|x{i + 1}| = {abs(v):.3g} > {DIVERGED_FACTOR:g} k_c{i + 1}"}
    return None


@dataclass
class _Max:
    """Running ``max |v|`` per column (None until a finite sample arrives)."""

    width: int
    value: np.ndarray = field(init=False)
    seen: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.value = np.zeros(self.width)
        self.seen = np.zeros(self.width, dtype=bool)

    def add(self, block: np.ndarray) -> None:
        if not block.size:
            return
        finite = np.isfinite(block)
        has = finite.any(axis=0)
        if has.any():
            vals = np.where(finite, np.abs(block), -np.inf).max(axis=0)
            self.value = np.where(has, np.maximum(np.where(self.seen, self.value, -np.inf), vals), self.value)
            self.seen |= has

    def get(self, i: int) -> float | None:
        return float(self.value[i]) if self.seen[i] else None


class RunMetrics:
    """Accumulates the metrics document of a run (``sccdc simulate --json``)."""

    def __init__(self, *, law: str, k_c: tuple[float, ...], barriers: tuple[float, ...] | None, n_z: int,
                 n_alpha: int, duration_s: float, dt_s: float, u_limit: float | None,
                 du_limit: float | None) -> None:
        self.law = law
        self.k_c = np.asarray(k_c, dtype=float)
        self.n = len(k_c)
        self.barriers = barriers
        self.duration_s = duration_s
        self.dt_s = dt_s
        self.u_limit = u_limit
        self.du_limit = du_limit
        self.steady_from = duration_s / 2.0
        self.samples = 0
        self.e_max = _Max(1)
        self.e_steady_max = _Max(1)
        self.e_sq = 0.0
        self.e_steady_sq = 0.0
        self.steady_samples = 0
        self.x_max = _Max(self.n)
        self.violations = np.zeros(self.n, dtype=np.int64)
        self.near = np.zeros(self.n, dtype=np.int64)
        self.first_violation_t: float | None = None
        self.z_max = _Max(n_z)
        self.z_missing = 0
        self.alpha_max = _Max(n_alpha)
        self.u_max = _Max(1)
        self.u_applied_max = _Max(1)
        self.saturated = 0
        self.gdt_max: float | None = None
        self.gdt_late_max: float | None = None
        self.t_last = 0.0

    def add(self, t: np.ndarray, x: np.ndarray, x1d: np.ndarray, u: np.ndarray, u_applied: np.ndarray,
            z: np.ndarray, alpha: np.ndarray | None = None, gdt: np.ndarray | None = None) -> None:
        """One chunk of samples (rows in time order)."""
        if not len(t):
            return
        self.samples += len(t)
        self.t_last = float(t[-1])
        e = (x[:, 0] - x1d)[:, None]
        steady = t >= self.steady_from - 1e-12
        self.e_max.add(e)
        self.e_steady_max.add(e[steady])
        fin = np.isfinite(e[:, 0])
        self.e_sq += float(np.sum(e[fin, 0] ** 2))
        sfin = fin & steady
        self.e_steady_sq += float(np.sum(e[sfin, 0] ** 2))
        self.steady_samples += int(np.count_nonzero(sfin))
        self.x_max.add(x)
        ratio = np.abs(x) / self.k_c
        over = ratio > 1.0
        self.violations += np.count_nonzero(over, axis=0)
        self.near += np.count_nonzero(ratio >= 1.0 - NEAR_BOUND, axis=0)
        if self.first_violation_t is None and over.any():
            self.first_violation_t = float(t[np.argmax(over.any(axis=1))])
        if z.size:
            missing = ~np.isfinite(z).all(axis=1)
            self.z_missing += int(np.count_nonzero(missing))
            self.z_max.add(z)
        if alpha is not None and alpha.size:
            self.alpha_max.add(alpha)
        self.u_max.add(u[:, None])
        self.u_applied_max.add(u_applied[:, None])
        self.saturated += int(np.count_nonzero(u_applied != u))
        if gdt is not None and gdt.size and np.isfinite(gdt).any():
            m = float(np.nanmax(gdt))
            self.gdt_max = m if self.gdt_max is None else max(self.gdt_max, m)
            late = gdt[t >= self.duration_s / 2.0]
            if late.size and np.isfinite(late).any():
                lm = float(np.nanmax(late))
                self.gdt_late_max = lm if self.gdt_late_max is None else max(self.gdt_late_max, lm)

    # -- results ------------------------------------------------------------------------
    @property
    def violation_total(self) -> int:
        return int(self.violations.sum())

    def min_margins(self) -> list[float | None]:
        """Smallest ``(k_ci - |x_i|) / k_ci`` per state over the run."""
        return [None if (m := self.x_max.get(i)) is None else float((self.k_c[i] - m) / self.k_c[i])
                for i in range(self.n)]

    def state_rows(self) -> list[dict[str, Any]]:
        margins = self.min_margins()
        return [{"name": f"x{i + 1}", "max_abs": self.x_max.get(i), "bound": float(self.k_c[i]),
                 "max_ratio": None if (m := self.x_max.get(i)) is None else m / float(self.k_c[i]),
                 "min_margin": margins[i], "violations": int(self.violations[i]),
                 "near_bound_s": float(self.near[i] * self.dt_s)} for i in range(self.n)]

    def document(self, *, config: str, feasible: bool, barrier_crossed: dict[str, Any] | None,
                 diverged: dict[str, Any] | None, wall_s: float, stopped: str | None = None) -> dict[str, Any]:
        """The metrics document; ``ok`` is False on any violation, crossing or divergence."""
        rms = math.sqrt(self.e_sq / self.samples) if self.samples else None
        rms_steady = math.sqrt(self.e_steady_sq / self.steady_samples) if self.steady_samples else None
        barriers = self.barriers
        z_rows = [{"name": f"z{i + 1}", "max_abs": self.z_max.get(i),
                   "barrier": None if barriers is None else barriers[i]} for i in range(self.z_max.width)]
        ok = (barrier_crossed is None and diverged is None and self.violation_total == 0 and stopped is None)
        return {
            "controller": self.law,
            "config": config,
            "duration_s": self.duration_s,
            "dt_s": self.dt_s,
            "samples": self.samples,
            "tracking_error": {
                "max_abs": self.e_max.get(0),
                "max_abs_steady": self.e_steady_max.get(0),
                "rms": rms,
                "rms_steady": rms_steady,
                "steady_from_s": self.steady_from,
            },
            "states": self.state_rows(),
            "z": z_rows,
            "samples_without_z": self.z_missing,
            "u_max_abs": self.u_max.get(0),
            "u_applied_max_abs": self.u_applied_max.get(0),
            "u_limit": self.u_limit,
            "du_limit": self.du_limit,
            "u_saturated_s": self.saturated * self.dt_s,
            "feasible": feasible,
            "ok": ok,
            "barrier_crossed": barrier_crossed,
            "diverged": diverged,
            "stopped": stopped,
            "wall_s": wall_s,
        }

    def verdict(self, doc: dict[str, Any]) -> str:
        """One line saying whether the run is good and, if not, why (the last line a command prints)."""
        if doc["ok"] and doc["feasible"]:
            return f"{self.law}: ok (no violation, no barrier crossed)"
        why = []
        if not doc["feasible"]:
            why.append("the pre-run checks failed")
        if doc["diverged"] is not None:
            why.append(f"diverged at t = {doc['diverged']['t']:.6g} s ({doc['diverged']['state']})")
        if doc["barrier_crossed"] is not None:
            bc = doc["barrier_crossed"]
            why.append(f"barrier crossed: |z{bc['i']}| reached L{bc['i']} at t = {bc['t']:.6g} s")
        if self.violation_total:
            worst = [f"x{i + 1} in {int(v)} samples" for i, v in enumerate(self.violations) if v]
            when = "" if self.first_violation_t is None else f", first at t = {self.first_violation_t:.6g} s"
            why.append("constraint violated: " + ", ".join(worst) + when)
        if doc["stopped"]:
            why.append(str(doc["stopped"]))
        return f"{self.law}: NOT ok: " + "; ".join(why)


class QuantileSketch:
    """Quantiles of a stream of non-negative values in fixed memory (log-spaced bins).

    Bins are 1 % wide from ``lo`` to ``hi`` (a quantile is reported at its bin's upper edge,
    so within 1 % above the exact one); values below ``lo`` count in the first bin, above
    ``hi`` in the last. For latency and jitter in milliseconds: 1 ns to 100 s.
    """

    def __init__(self, lo: float = 1e-6, hi: float = 1e5, ratio: float = 1.01) -> None:
        self.lo = lo
        self.log_ratio = math.log(ratio)
        self.bins = np.zeros(math.ceil(math.log(hi / lo) / self.log_ratio) + 2, dtype=np.int64)
        self.count = 0
        self.max = 0.0

    def add(self, v: float) -> None:
        if not v >= 0.0 or not math.isfinite(v):
            v = 0.0 if not math.isfinite(v) or v < 0.0 else v
        i = 0 if v <= self.lo else min(len(self.bins) - 1, 1 + int(math.log(v / self.lo) / self.log_ratio))
        self.bins[i] += 1
        self.count += 1
        self.max = max(self.max, v)

    def quantile(self, q: float) -> float:
        """The q-quantile (0 with no data)."""
        if not self.count:
            return 0.0
        target = q * self.count
        i = int(np.searchsorted(np.cumsum(self.bins), target, side="left"))
        return min(self.max, self.lo * math.exp(self.log_ratio * i))
