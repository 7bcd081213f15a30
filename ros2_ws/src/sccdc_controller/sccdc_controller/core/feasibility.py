"""Feasibility of a configuration before (and over) a run: Theorem 1, Assumption 2, sampling.

Errors make ``sccdc check`` exit non-zero; warnings are printed and do not. Each finding
names the condition, the numbers and what to change.

* **Condition (2)**: ``|z_i(0)| < L_i`` at the initial state and observer state (error).
* **Assumption 2**: ``|x1d(t)| <= rho0 <= k_c1 - L1`` over the run, ``rho0 = max |x1d|`` (error).
* **Hurwitz**: the observer polynomials ``s^2 + l1 s + l2`` / ``s^3 + l1 s^2 + mu l2 s + mu l3``.
* **Sampling**: the observers are discretized exactly (see :mod:`.eso`) and stay stable
  for any ``omega dt``; above ``omega dt = 0.5`` the linear interpolation of the measured
  state between samples is a poor model of the motion the observer must follow (warning).
  The input is held, so the innermost loop ``z_n' = -g z_n`` with the exact loop gain
  ``g = -mu_n du/dx_n`` becomes the map ``z -> (1 - g dt) z``, unstable for ``g dt >= 2``:
  an error when that holds in the second half of the simulated run, a warning when it
  only holds transiently.
* **Condition (1)**: ``k_c(i+1) >= max |alpha_i| + L_(i+1)`` over a simulated run. It is
  sufficient, not necessary, so a failure is a warning; the run's own outcome (barrier
  crossed, constraint violated) is an error for SCCDC, whose promise it breaks.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import BarrierCrossedError, SimulationError
from .simulate import SimResult, Stack, simulate

OMEGA_DT_WARN = 0.5
LOOP_GAIN_DT_LIMIT = 2.0


@dataclass(frozen=True)
class Finding:
    level: str  # "error" | "warning" | "ok"
    condition: str
    message: str


@dataclass
class Report:
    law: str
    findings: list[Finding] = field(default_factory=list)
    run: SimResult | None = None

    @property
    def feasible(self) -> bool:
        return not any(f.level == "error" for f in self.findings)

    def add(self, level: str, condition: str, message: str) -> None:
        self.findings.append(Finding(level, condition, message))

    def text(self) -> str:
        tag = {"error": "ERROR", "warning": "WARN ", "ok": "ok   "}
        lines = [f"{tag[f.level]} {f.condition}: {f.message}" for f in self.findings]
        verdict = "feasible" if self.feasible else "NOT feasible"
        lines.append(f"{self.law}: {verdict} "
                     f"({sum(f.level == 'error' for f in self.findings)} errors, "
                     f"{sum(f.level == 'warning' for f in self.findings)} warnings)")
        return "\n".join(lines)


def static_checks(stack: Stack, report: Report) -> None:
    """Checks that need no run: Hurwitz, Assumption 2, condition (2), observer sampling."""
    cfg = stack.cfg
    if stack.law == "pi" and float(cfg["pi.kp"]) == 0.0 and float(cfg["pi.ki"]) == 0.0:
        report.add("error", "gains", "pi.kp and pi.ki are both 0: this example configures no PI controller")
    for msg in stack.bank.hurwitz_findings(cfg):
        report.add("error", "Hurwitz", msg)
    if not any(f.condition == "Hurwitz" for f in report.findings) and stack.bank.channels:
        report.add("ok", "Hurwitz", "every observer polynomial is Hurwitz")

    t = np.arange(0.0, cfg.duration_s + 0.5 * cfg.dt_s, cfg.dt_s)
    x1d = np.broadcast_to(np.asarray(stack.funcs.x1d_vec((t,), stack.constants)[0], dtype=float), t.shape)
    if not np.all(np.isfinite(x1d)):
        report.add("error", "reference", "reference.x1d is not finite over the run")
        return
    rho0 = float(np.max(np.abs(x1d)))
    kc1 = float(cfg["plant.k_c"][0])
    barriers = stack.controller.barriers
    if barriers is not None:
        L1 = barriers[0]
        if rho0 <= kc1 - L1:
            report.add("ok", "Assumption 2", f"rho0 = max|x1d| = {rho0:.6g} <= k_c1 - L1 = {kc1 - L1:.6g}")
        else:
            report.add("error", "Assumption 2",
                       f"rho0 = max|x1d| = {rho0:.6g} > k_c1 - L1 = {kc1:.6g} - {L1:.6g} = "
                       f"{kc1 - L1:.6g}; choose sccdc.L[0] <= {kc1 - rho0:.6g} (L1 = k_c1 - rho0 "
                       "as eq. (8) prescribes) or a smaller reference")
    elif rho0 > kc1:
        report.add("error", "reference", f"max|x1d| = {rho0:.6g} exceeds k_c1 = {kc1:.6g}")

    for ch in stack.bank.channels:
        w = float(cfg["eso.omega"][ch.index - 1])
        wdt = w * cfg.dt_s
        if wdt > OMEGA_DT_WARN:
            report.add("warning", "sampling",
                       f"omega_{ch.index} dt = {w:.6g} * {cfg.dt_s:.3g} = {wdt:.3g} > {OMEGA_DT_WARN}: the "
                       "observer stays stable (exact discretization) but follows the state poorly "
                       f"between samples; use dt_s <= {OMEGA_DT_WARN / w:.3g} or a lower eso.omega")
        else:
            report.add("ok", "sampling", f"omega_{ch.index} dt = {wdt:.3g} <= {OMEGA_DT_WARN}")

    try:
        out = stack.controller.compute(0.0, stack.x0, stack.q0)
    except BarrierCrossedError as exc:
        i = exc.index
        what = "x1(0) - x1d(0)" if i == 1 else f"x{i}(0) - alpha{i - 1}(0)"
        hint = (f"raise sccdc.L[{i - 1}] above {abs(exc.z):.6g} (and keep condition (1) in view), or "
                f"lower the gains that make |alpha{i - 1}(0)| large (sccdc.k, sccdc.b, eso.omega of "
                f"channels < {i})" if i > 1 else
                f"raise sccdc.L[0] above {abs(exc.z):.6g} (within Assumption 2) or start nearer x1d(0)")
        report.add("error", "condition (2)",
                   f"|z{i}(0)| = |{what}| = {abs(exc.z):.6g} is not < L{i} = {exc.L:.6g}; {hint}")
        return
    except (ZeroDivisionError, ValueError, OverflowError) as exc:
        report.add("error", "initial state", f"the control law cannot be evaluated at t = 0: {exc}")
        return
    n = stack.plant.n
    if barriers is not None:
        zs = ", ".join(f"|z{i + 1}(0)| = {abs(out[1 + i]):.4g} < L{i + 1} = {barriers[i]:.4g}"
                       for i in range(n))
        report.add("ok", "condition (2)", zs)


def _loop_gain_dt(stack: Stack, run: SimResult) -> np.ndarray:
    if stack.law == "pi" or not len(run.t):
        return np.zeros(0)
    mu_n = stack.plant.mu[-1]
    fn_groups = (("t",), stack.plant.state_vars, stack.plant.constant_vars)
    from .expr import compile_function

    mu = compile_function(stack.plant.graph, [mu_n], fn_groups, name="mu_n", vectorized=True)
    mu_vals = np.broadcast_to(np.asarray(mu((run.t,), tuple(run.x.T), stack.constants)[0], dtype=float),
                              run.t.shape)
    return np.asarray(-mu_vals * run.du_dxn * stack.cfg.dt_s)


def run_checks(stack: Stack, report: Report) -> None:
    """Checks over a simulated run: condition (1), loop gain, barrier and constraints."""
    cfg = stack.cfg
    try:
        run = simulate(stack)
    except SimulationError as exc:
        report.add("error", "simulated run", str(exc))
        return
    report.run = run
    n = stack.plant.n
    if run.barrier_crossed is not None:
        report.add("error", "simulated run", str(run.barrier_crossed))
    kc = [float(v) for v in cfg["plant.k_c"]]
    for i in range(n):
        worst = float(np.max(np.abs(run.x[:, i]))) if len(run.t) else 0.0
        if worst > kc[i]:
            level = "error" if stack.law == "sccdc" else "warning"
            report.add(level, "constraint", f"max|x{i + 1}| = {worst:.6g} > k_c{i + 1} = {kc[i]:.6g}")
    barriers = stack.controller.barriers
    if barriers is not None and run.alpha.shape[1] and len(run.t):
        for i in range(n - 1):
            amax = float(np.max(np.abs(run.alpha[:, i])))
            need = amax + barriers[i + 1]
            msg = (f"k_c{i + 2} = {kc[i + 1]:.6g} vs max|alpha{i + 1}| + L{i + 2} = {amax:.6g} + "
                   f"{barriers[i + 1]:.6g} = {need:.6g}")
            if kc[i + 1] >= need:
                report.add("ok", "condition (1)", msg)
            else:
                report.add("warning", "condition (1)", msg + " (sufficient condition fails; the run "
                           "decides whether x stays inside its constraint)")
    gdt = _loop_gain_dt(stack, run)
    if gdt.size:
        late = gdt[run.t >= run.t[-1] / 2.0]
        late_max = float(np.max(late)) if late.size else 0.0
        all_max = float(np.max(gdt))
        msg = (f"inner loop gain g dt = -mu_n (du/dx_n) dt: max {all_max:.3g} over the run, "
               f"{late_max:.3g} in its second half; the held input destabilises at {LOOP_GAIN_DT_LIMIT:g}")
        if late_max >= LOOP_GAIN_DT_LIMIT:
            report.add("error", "sampling", msg + f"; lower the gains or use dt_s <= "
                       f"{cfg.dt_s * LOOP_GAIN_DT_LIMIT / late_max / 2:.3g}")
        elif all_max >= LOOP_GAIN_DT_LIMIT:
            report.add("warning", "sampling", msg + " (transient only)")
        else:
            report.add("ok", "sampling", msg)


def check(stack: Stack, with_run: bool = True) -> Report:
    """All checks for ``stack``; the run is skipped when a static check already failed."""
    report = Report(stack.law)
    static_checks(stack, report)
    if with_run and report.feasible:
        run_checks(stack, report)
    return report
