"""Feasibility of a configuration before (and over) a run: Theorem 1, Assumption 2, sampling.

Errors make ``sccdc check`` exit 1; warnings are printed and do not. Each finding names
the condition, the numbers, the real cause and what to change, and every change it
suggests lies inside the valid region (``0 < L1 <= k_c1 - rho0``, ``L_i <= k_ci``,
``omega dt <= 0.5``, ``dt_s`` within its range).

* **Initial state**: ``|x_i(0)| <= k_ci`` (error naming ``plant.x0[i]``).
* **Reference / Assumption 2**: ``|x1d(t)| <= rho0 <= k_c1 - L1``. ``rho0`` is an interval
  bound over all ``t >= 0`` where the expression allows one (``0.5 sin t``: 0.5), else the
  maximum over the run's horizon, and the message says which.
* **Input gains**: eq. (1) needs ``|mu_i|`` bounded away from 0 over the constraint set;
  checked with an interval enclosure over the box ``|x_j| <= k_cj`` where it is conclusive,
  else on a dense grid (error naming the channel and a state where ``mu_i`` vanishes).
* **Hurwitz**: the observer polynomials ``s^2 + l1 s + l2`` / ``s^3 + l1 s^2 + mu l2 s + mu l3``.
* **Sampling**: the observers are discretized exactly (see :mod:`.eso`) and stay stable
  for any ``omega dt``; above ``omega dt = 0.5`` the linear interpolation of the measured
  state between samples is a poor model of the motion (warning). The input is held, so the
  innermost loop ``z_n' = -g z_n`` with the exact loop gain ``g = -mu_n du/dx_n`` becomes
  the map ``z -> (1 - g dt) z``, unstable for ``g dt >= 2``: an error when that holds in
  the second half of the run, a warning when it only holds transiently; the term of ``u``
  that makes ``du/dx_n`` large is named.
* **Condition (2)**: ``|z_i(0)| < L_i`` (error), with ``u(0)`` and, for ``i > 1``,
  ``alpha_{i-1}(0)`` broken into their terms so the dominant one points at its gain.
* **Unobserved disturbance**: ``plant.delta[i]`` not 0 on a channel without observer (warning).
* **Condition (1)**: ``k_c(i+1) >= max |alpha_i| + L_(i+1)`` over a simulated run. It is
  sufficient, not necessary, so a failure is a warning; the run's own outcome (barrier
  crossed, constraint violated, diverged, with the actuator limits applied) is an error for
  SCCDC, whose promise it breaks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from . import symbols
from .errors import LAW_FAILURES, BarrierCrossedError, ConfigError, SimulationError
from .expr import compile_function
from .interval import enclose
from .laws import LAW_SPECS, U_TERMS
from .simulate import Loop, SimResult, simulate

OMEGA_DT_WARN = 0.5
LOOP_GAIN_DT_LIMIT = 2.0
DT_MIN_S = 1e-7  # the lower end of dt_s's range
#: grid points of the input-gain check, at most
GRID_POINTS = 400_000
#: a gain whose |mu| over the box falls below this fraction of its largest |mu| vanishes there
MU_VANISH = 1e-6

Level = Literal["error", "warning", "ok"]

#: which parameter each term of alpha_i points at, for the advice of condition (2)
_TERM_ADVICE = {
    "feedback": "lower sccdc.k[{j}] or start nearer the reference",
    "model compensation": "the plant's own drift G at x(0): start nearer the reference",
    "disturbance compensation": "the initial disturbance estimate eso.xe0[{j}]",
    "alpha_dot": "the reference moves at t = 0 while the plant starts at x(0): reference.fade_s starts it "
                 "smoothly",
    "BLF damping": "lower sccdc.b[{j}] (the term b omega^2 z / (2 D) grows with b and omega)",
    "observer damping": "lower sccdc.b[{j}] (the term b (omega_k d alpha/d x_k)^2 z / (2 D)) or eso.omega",
    "coupling": "the coupling term mu b_{{i-1}} z_{{i-1}} D_i / (b_i D_{{i-1}}) grows with sccdc.b[{jm}] / "
                "sccdc.b[{j}] and with mu of the channel before: raise sccdc.b[{j}]",
}


@dataclass(frozen=True)
class Finding:
    level: Level
    condition: str
    message: str


@dataclass
class Report:
    law: str
    findings: list[Finding] = field(default_factory=list)
    run: SimResult | None = None
    #: alpha_i(0) (alpha_n = u(0)) broken into its terms, for backstepping laws
    breakdown: list[dict[str, float]] | None = None
    #: max |x1d| (Assumption 2's rho0) and over what it was taken
    rho0: float | None = None

    @property
    def feasible(self) -> bool:
        return not any(f.level == "error" for f in self.findings)

    def add(self, level: Level, condition: str, message: str) -> None:
        self.findings.append(Finding(level, condition, message))

    def errors(self) -> list[Finding]:
        return [f for f in self.findings if f.level == "error"]

    def text(self) -> str:
        tag = {"error": "ERROR", "warning": "WARN ", "ok": "ok   "}
        lines = [f"{tag[f.level]} {f.condition}: {f.message}" for f in self.findings]
        if self.breakdown:
            u_terms = self.breakdown[-1]
            total = sum(u_terms.values())
            lines.append(f"      u(0) = {total:.6g}, by term:")
            for name in U_TERMS:
                v = u_terms[name] + 0.0  # no "-0"
                share = abs(v) / max(sum(abs(w) for w in u_terms.values()), 1e-300)
                lines.append(f"        {name:<26} {v:>14.6g}  ({100 * share:5.1f} % of sum |term|)")
        verdict = "feasible" if self.feasible else "NOT feasible"
        lines.append(f"{self.law}: {verdict} ({len(self.errors())} errors, "
                     f"{sum(f.level == 'warning' for f in self.findings)} warnings)")
        return "\n".join(lines)


def _g(v: float) -> str:
    return f"{v:.6g}"


def reference_bound(loop: Loop, duration_s: float) -> tuple[float, str]:
    """``(rho0, scope)``: max |x1d| for all t >= 0 if bounded analytically, else over the horizon."""
    cfg = loop.cfg
    box = {c: (v, v) for c, v in zip(loop.plant.constant_vars, loop.constants, strict=True)}
    box[symbols.TIME] = (0.0, math.inf)
    lo, hi = enclose(loop.plant.graph, loop.plant.x1d, box)
    if math.isfinite(lo) and math.isfinite(hi):
        return max(abs(lo), abs(hi)), "for all t >= 0, an interval bound of reference.x1d"
    points = min(round(duration_s / cfg.dt_s) + 1, 2_000_000)
    rho = 0.0
    for chunk in np.array_split(np.linspace(0.0, duration_s, points), max(1, points // 200_000)):
        v = np.broadcast_to(np.asarray(loop.funcs.x1d_vec((chunk,), loop.constants)[0], dtype=float), chunk.shape)
        if not np.all(np.isfinite(v)):
            return math.inf, f"over the run's horizon [0, {duration_s:g}] s"
        rho = max(rho, float(np.max(np.abs(v))))
    return rho, f"over the run's horizon [0, {duration_s:g}] s only (x1d has no analytic bound)"


def input_gain_checks(loop: Loop, report: Report) -> None:
    """|mu_i| bounded away from 0 over the constraint box (interval enclosure, else a grid)."""
    plant, cfg = loop.plant, loop.cfg
    g = plant.graph
    k_c = cfg.plant.k_c
    consts = dict(zip(plant.constant_vars, loop.constants, strict=True))
    for i, mu in enumerate(plant.mu, start=1):
        names = sorted(g.free_vars([mu]) - set(plant.constant_vars))
        states = [nm for nm in plant.state_vars if nm in names]
        box = {nm: (-k_c[j], k_c[j]) for j, nm in enumerate(plant.state_vars)}
        box.update({c: (v, v) for c, v in consts.items()})
        lo, hi = enclose(g, mu, box)
        if lo > 0.0 or hi < 0.0:
            low = min(abs(lo), abs(hi))
            report.add("ok", "input gain", f"|mu_{i}| >= {_g(low)} over the constraint box (interval bound)")
            continue
        # inconclusive: a dense grid over the box of the states mu_i depends on
        per = max(3, int(GRID_POINTS ** (1.0 / max(1, len(states)))))
        axes = [np.linspace(-k_c[plant.state_vars.index(nm)], k_c[plant.state_vars.index(nm)], per | 1)
                for nm in states]
        fn = compile_function(g, [mu], (tuple(states), plant.constant_vars), name="mu_grid", vectorized=True)
        mesh = list(np.meshgrid(*axes, indexing="ij")) if states else []
        size = mesh[0].size if mesh else 1
        vals = np.broadcast_to(np.asarray(fn(tuple(m.ravel() for m in mesh), loop.constants)[0], dtype=float), size)
        finite = np.isfinite(vals)
        mag = np.where(finite, np.abs(vals), 0.0)
        worst = int(np.argmin(mag))
        scale = float(np.max(mag)) if mag.size else 0.0
        signs = np.sign(vals[finite])
        where = ", ".join(f"{nm} = {float(m.ravel()[worst]):.6g}" for nm, m in zip(states, mesh, strict=True))
        crosses = bool(signs.size and signs.min() < 0 < signs.max())
        if not finite.all() or crosses or mag[worst] <= MU_VANISH * max(scale, 1e-300):
            report.add("error", "input gain",
                       f"plant.mu[{i - 1}] = {cfg.plant.mu[i - 1]!r} vanishes inside the constraint box: "
                       f"|mu_{i}| = {mag[worst]:.3g} at {where or 'every state'} (largest |mu_{i}| "
                       f"{_g(scale)}); eq. (1) needs |mu_{i}| bounded away from 0 where the state may go, else "
                       "alpha_i and u divide by ~0. Restrict plant.k_c so the box excludes the zero, or "
                       "reformulate the plant")
        else:
            report.add("ok", "input gain", f"|mu_{i}| >= {_g(float(mag[worst]))} on a {per}-point-per-axis grid "
                                           "of the constraint box (the interval bound was inconclusive)")


def _advice(name: str, j: int) -> str:
    return _TERM_ADVICE[name].format(j=j, jm=max(j - 1, 0))


def _dominant(terms: dict[str, float]) -> str:
    return max(terms, key=lambda k: abs(terms[k]))


def static_checks(loop: Loop, report: Report, duration_s: float) -> None:
    """Checks that need no run."""
    cfg = loop.cfg
    law = loop.law
    spec = LAW_SPECS[law.name]
    try:
        spec.check_gains(cfg)
    except ConfigError as exc:
        report.add("error", "gains", str(exc))
    for msg in loop.observers.bank.hurwitz_findings(cfg):
        report.add("error", "Hurwitz", msg)
    if not any(f.condition == "Hurwitz" for f in report.findings) and loop.observers.bank.channels:
        report.add("ok", "Hurwitz", "every observer polynomial is Hurwitz")

    k_c = cfg.plant.k_c
    outside = False
    for i, (x0, kc) in enumerate(zip(cfg.plant.x0, k_c, strict=True), start=1):
        if abs(x0) > kc:
            outside = True
            report.add("error", "initial state",
                       f"|x{i}(0)| = {_g(abs(x0))} > k_c{i} = {_g(kc)}: the plant starts outside its constraint; "
                       f"move plant.x0[{i - 1}] into [{_g(-kc)}, {_g(kc)}]")
    if not outside:
        report.add("ok", "initial state", "x(0) inside every constraint")

    rho0, scope = reference_bound(loop, duration_s)
    report.rho0 = rho0
    kc1 = k_c[0]
    if not math.isfinite(rho0):
        report.add("error", "reference", f"reference.x1d is not finite {scope}")
        return
    if rho0 >= kc1:
        report.add("error", "reference",
                   f"max|x1d| = {_g(rho0)} {scope} is not below k_c1 = {_g(kc1)}: the reference itself leaves the "
                   "constraint on x1, so no L1 > 0 satisfies Assumption 2; scale reference.x1d below k_c1")
    elif law.barriers is not None:
        L1 = law.barriers[0]
        # a few ulps of slack: L1 = k_c1 - rho0 is what eq. (8) prescribes, and 1 - 0.8 < 0.2
        if rho0 <= kc1 - L1 + 4 * math.ulp(kc1):
            report.add("ok", "Assumption 2", f"rho0 = max|x1d| = {_g(rho0)} <= k_c1 - L1 = {_g(kc1 - L1)} ({scope})")
        else:
            report.add("error", "Assumption 2",
                       f"rho0 = max|x1d| = {_g(rho0)} ({scope}) > k_c1 - L1 = {_g(kc1)} - {_g(L1)} = "
                       f"{_g(kc1 - L1)}; choose sccdc.L[0] in (0, {_g(kc1 - rho0)}] (L1 = k_c1 - rho0 as eq. (8) "
                       "prescribes)")

    for ch in loop.observers.bank.channels:
        w = float(cfg.eso.omega[ch.index - 1])
        wdt = w * cfg.dt_s
        if wdt > OMEGA_DT_WARN:
            report.add("warning", "sampling",
                       f"omega_{ch.index} dt = {_g(w)} * {cfg.dt_s:.3g} = {wdt:.3g} > {OMEGA_DT_WARN}: the observer "
                       "stays stable (exact discretization) but follows the state poorly between samples; use "
                       f"dt_s <= {OMEGA_DT_WARN / w:.3g} or eso.omega[{ch.index - 1}] <= "
                       f"{_g(OMEGA_DT_WARN / cfg.dt_s)}")
        else:
            report.add("ok", "sampling", f"omega_{ch.index} dt = {wdt:.3g} <= {OMEGA_DT_WARN}")

    input_gain_checks(loop, report)
    if law.uses_disturbance_estimate:
        g = loop.plant.graph
        for i, node in enumerate(loop.plant.delta, start=1):
            if node != g.zero and loop.observers.bank.channel(i) is None:
                report.add("warning", "unobserved disturbance",
                           f"plant.delta[{i - 1}] = {cfg.plant.delta[i - 1]!r} is not 0, but channel {i} has no "
                           f"observer (eso.kind[{i - 1}] = none): {law.name} cannot compensate it, and the tracking "
                           f"error grows with it; give channel {i} an observer (eso2, or eso3 when x{i - 1} is "
                           "measured only) if the disturbance is real")

    if outside:
        return
    _condition_2(loop, report)


def initial_checks(loop: Loop, report: Report) -> None:
    """What depends on the initial state only: inside the constraints, and condition (2).

    A sweep runs the full static checks once for its config and these per drawn x(0).
    """
    for i, (x0, kc) in enumerate(zip(loop.x0, loop.cfg.plant.k_c, strict=True), start=1):
        if abs(x0) > kc:
            report.add("error", "initial state", f"|x{i}(0)| = {_g(abs(x0))} > k_c{i} = {_g(kc)}")
            return
    _condition_2(loop, report)


def _condition_2(loop: Loop, report: Report) -> None:
    law = loop.law
    x0, q0 = loop.x0, loop.q0
    try:
        report.breakdown = law.terms(0.0, x0, q0)
    except LAW_FAILURES:
        report.breakdown = None
    try:
        out = law.compute(0.0, x0, q0)
    except BarrierCrossedError as exc:
        i = exc.index
        report.add("error", "condition (2)", _condition_2_text(loop, report, i, abs(exc.z), exc.L))
        return
    except LAW_FAILURES as exc:
        report.add("error", "initial state", f"the control law cannot be evaluated at t = 0: {exc}")
        return
    if law.barriers is not None:
        zs = ", ".join(f"|z{i + 1}(0)| = {abs(z):.4g} < L{i + 1} = {L:.4g}"
                       for i, (z, L) in enumerate(zip(law.layout.z(out), law.barriers, strict=True)))
        report.add("ok", "condition (2)", zs)


def _condition_2_text(loop: Loop, report: Report, i: int, z0: float, L: float) -> str:
    cfg = loop.cfg
    k_c = cfg.plant.k_c
    if i == 1:
        head = f"|z1(0)| = |x1(0) - x1d(0)| = {_g(z0)} is not < L1 = {_g(L)}"
        # L1 may not exceed k_c1 - rho0 (Assumption 2); whether it can reach |z1(0)| decides the advice
        limit = k_c[0] - (report.rho0 or 0.0)
        if z0 < limit:
            return f"{head}; raise sccdc.L[0] into ({_g(z0)}, {_g(limit)}] (at most k_c1 - rho0)"
        return (f"{head}, and L1 cannot exceed k_c1 - rho0 = {_g(limit)}: the initial state is too far from "
                f"the reference; start nearer x1d(0) (plant.x0[0]), within {_g(limit)} of it")
    head = f"|z{i}(0)| = |x{i}(0) - alpha{i - 1}(0)| = {_g(z0)} is not < L{i} = {_g(L)}"
    if z0 < k_c[i - 1]:
        advice = (f"raise sccdc.L[{i - 1}] into ({_g(z0)}, {_g(k_c[i - 1])}] (condition (1) wants L{i} <= "
                  f"k_c{i} - max|alpha{i - 1}|), or lower |alpha{i - 1}(0)|")
    else:
        advice = f"L{i} cannot exceed k_c{i} = {_g(k_c[i - 1])}, so |alpha{i - 1}(0)| must come down"
    if report.breakdown is not None:
        terms = report.breakdown[i - 2]
        top = _dominant(terms)
        share = abs(terms[top]) / max(sum(abs(v) for v in terms.values()), 1e-300)
        advice += (f"; alpha{i - 1}(0) = {_g(sum(terms.values()))} is dominated by its {top} term "
                   f"({_g(terms[top])}, {100 * share:.0f} % of sum |term|): {_advice(top, i - 2)}")
        if top != "alpha_dot" and cfg.reference.fade_s == 0.0 and abs(terms["alpha_dot"]) > 0.1 * abs(terms[top]):
            advice += "; the reference also moves at t = 0: reference.fade_s starts it smoothly"
    return f"{head}; {advice}"


def _loop_gain_cause(loop: Loop, run: SimResult) -> str:
    """Which term of u makes du/dx_n (and with it the inner loop gain) large, at its worst sample."""
    if not len(run.t):
        return ""
    mu = np.broadcast_to(np.asarray(loop.funcs.mu_vec((run.t,), tuple(run.x_meas.T), loop.constants)[-1],
                                    dtype=float), run.t.shape)
    gdt = -mu * run.du_dxn * loop.cfg.dt_s
    late = run.t >= run.t[-1] / 2.0
    if not np.any(np.isfinite(gdt[late])):
        return ""
    k = int(np.flatnonzero(late)[np.nanargmax(gdt[late])])
    try:
        parts = loop.law.du_dxn_terms(float(run.t[k]), tuple(run.x_meas[k]), tuple(run.q[k]))
    except LAW_FAILURES:
        return ""
    if parts is None:
        return ""
    top = _dominant(parts)
    share = abs(parts[top]) / max(sum(abs(v) for v in parts.values()), 1e-300)
    n = loop.plant.n
    return f"; at t = {run.t[k]:.4g} s du/dx_{n} is {100 * share:.0f} % its {top} term: {_advice(top, n - 1)}"


def run_checks(loop: Loop, report: Report, duration_s: float) -> None:
    """Checks over a simulated run (with the actuator limits): outcome, condition (1), loop gain."""
    cfg = loop.cfg
    law = loop.law
    try:
        run = simulate(loop, duration_s)
    except SimulationError as exc:
        report.add("error", "simulated run", str(exc))
        return
    report.run = run
    m = run.metrics
    n = loop.plant.n
    promise = law.barriers is not None  # the BLF law promises the constraints
    sat = m.saturated * cfg.dt_s
    limited = cfg.plant.limited
    why_sat = ""
    if limited and sat > 0.0:
        why_sat = (f" with the actuator saturated for {sat:.4g} s ({100 * sat / max(duration_s, 1e-300):.2g} % of "
                   "the run): saturation broke it")
    if run.diverged is not None:
        report.add("error", "simulated run", f"diverged at t = {run.diverged['t']:.6g} s: {run.diverged['state']}"
                   + why_sat)
    if run.barrier_crossed is not None:
        report.add("error", "simulated run", str(run.barrier_crossed) + why_sat)
    for i, s in enumerate(m.state_rows()):
        if s["violations"]:
            level: Level = "error" if promise else "warning"
            report.add(level, "constraint", f"max|x{i + 1}| = {_g(s['max_abs'])} > k_c{i + 1} = {_g(s['bound'])} in "
                       f"{s['violations']} samples" + why_sat)
    if limited:
        peak = m.u_max.get(0)
        lim = ", ".join(f"{name} = {_g(v)}" for name, v in (("plant.u_max", cfg.plant.u_max),
                                                            ("plant.du_max", cfg.plant.du_max)) if v is not None)
        text = (f"peak demand max|u| = {_g(peak or 0.0)} against {lim}; saturated for {sat:.4g} s "
                f"({100 * sat / max(duration_s, 1e-300):.3g} % of the run)")
        report.add("warning" if sat > 0.0 else "ok", "actuator", text)
    if law.barriers is not None:
        for i in range(n - 1):
            amax = m.alpha_max.get(i)
            if amax is None:
                continue
            need = amax + law.barriers[i + 1]
            kc = cfg.plant.k_c[i + 1]
            msg = (f"k_c{i + 2} = {_g(kc)} vs max|alpha{i + 1}| + L{i + 2} = {_g(amax)} + {_g(law.barriers[i + 1])} "
                   f"= {_g(need)}")
            if kc >= need:
                report.add("ok", "condition (1)", msg)
            else:
                report.add("warning", "condition (1)", msg + " (sufficient condition fails; the run decides whether "
                           "x stays inside its constraint)")
    if m.gdt_max is not None:
        late_max = m.gdt_late_max or 0.0
        msg = (f"inner loop gain g dt = -mu_n (du/dx_n) dt: max {m.gdt_max:.3g} over the run, {late_max:.3g} in its "
               f"second half; the held input destabilises at {LOOP_GAIN_DT_LIMIT:g}")
        if late_max >= LOOP_GAIN_DT_LIMIT:
            dt_need = cfg.dt_s * LOOP_GAIN_DT_LIMIT / late_max / 2
            fix = (f"; or dt_s <= {dt_need:.3g}" if dt_need >= DT_MIN_S else
                   f"; no dt_s in its range (>= {DT_MIN_S:g}) is small enough")
            report.add("error", "sampling", msg + _loop_gain_cause(loop, run) + fix)
        elif m.gdt_max >= LOOP_GAIN_DT_LIMIT:
            report.add("warning", "sampling", msg + " (transient only)")
        else:
            report.add("ok", "sampling", msg)
    if len(run.t):
        mu = loop.funcs.mu_vec((run.t,), tuple(run.x_meas.T), loop.constants)
        lows = [float(np.min(np.abs(np.broadcast_to(np.asarray(v, dtype=float), run.t.shape)))) for v in mu]
        report.add("ok", "input gain", "along the run: " + ", ".join(f"min|mu_{i + 1}| = {_g(v)}"
                                                                     for i, v in enumerate(lows)))


def check(loop: Loop, with_run: bool = True, duration_s: float | None = None) -> Report:
    """All checks for ``loop``; the run is skipped when a static check already failed."""
    report = Report(loop.name)
    duration = loop.cfg.duration_s if duration_s is None else duration_s
    static_checks(loop, report, duration)
    if with_run and report.feasible:
        run_checks(loop, report, duration)
    return report

