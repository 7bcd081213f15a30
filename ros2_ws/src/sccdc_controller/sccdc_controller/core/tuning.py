"""Gain tuning, the pure part: the search space and the evaluation of one trial.

The space is the valid region of the SCCDC gains (docs/tuning.md gives the rules):

* ``sccdc.k``: log-uniform over ``[k0 / 100, 100 k0]`` around the config's value;
* ``sccdc.b``: log-uniform over ``[1e-8 b0, 100 b0]`` (b spans decades: Example 1 needs
  b2 near 1e-6 where the paper prints 0.1);
* ``sccdc.L``: inside ``|z_i(0)| < L_i <= top_i`` (``top_1 = k_c1 - rho0``, Assumption 2;
  ``top_i = k_ci``): ``L_i = |z_i(0)| + f_i (top_i - |z_i(0)|)``, ``f_i`` uniform in
  ``[0.02, 1]``, placed in order (:func:`place_barriers`), so condition (2) holds by
  construction and a trial fails it only when some ``|z_i(0)|`` reaches ``top_i``;
* ``eso.omega``: log-uniform over ``[omega0 / 20, 0.5 / dt_s]`` for observed channels
  (``omega dt <= 0.5``).

A trial is a pure function of ``(config, values, seed)`` (:func:`evaluate`): the same on any
engine. It is cheap first: condition (2) at ``t = 0`` (microseconds) before any run, the
nominal run stops at its first violation or at the first ``|u|`` beyond the limit, and the
robust draws (common random numbers: the same seeds for every trial) run only for a trial
whose nominal error could beat the best so far, each stopping at its first violation.
Constraint values are ``<= 0`` when satisfied (Optuna's convention).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from .config import Config
from .draws import draw_loop
from .errors import LAW_FAILURES, BadResultError, BarrierCrossedError, ConfigError, SimulationError
from .eso import build_observer_runtime
from .feasibility import reference_bound
from .laws import BacksteppingLaw
from .simulate import Loop, simulate

GROUPS = ("sccdc.k", "sccdc.b", "sccdc.L", "eso.omega")
CONSTRAINTS = ("condition (2)", "violation", "barrier", "input limit", "sampling", "robust draws")
#: the objective of a trial that gave no steady error (refused before a full run)
NO_RESULT = 1e6
#: an inner loop gain g dt at or beyond this in the second half is an error of check
LOOP_GAIN_DT_LIMIT = 2.0
#: a nominal run stops once its steady error passes this times the best so far
PRUNE_FACTOR = 1.5
#: the smallest fraction of the room left above |z_i(0)| an L_i may take
L_FRACTION_LO = 0.02


@dataclass(frozen=True)
class Dimension:
    """One searched number: ``params[key][index]``, or for L the fraction of its room."""

    name: str  # e.g. sccdc.b[1]
    key: str
    index: int
    lo: float
    hi: float
    log: bool


@dataclass(frozen=True)
class Space:
    """The searched dimensions and, when L is searched, the top of each L_i's room.

    ``L_i = |z_i(0)| + f_i (top_i - |z_i(0)|)`` with ``f_i`` searched in
    ``[L_FRACTION_LO, 1]``: ``z_i(0)`` does not depend on ``L_i`` (only on the gains and
    ``L_1..L_{i-1}``), so placing the barriers in order makes condition (2) hold by
    construction wherever it can (``top_1 = k_c1 - rho0``, ``top_i = k_ci``).
    ``z1_floor`` is ``max |z1(0)|`` over the nominal and (robust) drawn initial states.
    """

    dims: tuple[Dimension, ...]
    top: tuple[float, ...] | None
    z1_floor: float = 0.0

    @property
    def names(self) -> list[str]:
        return [d.name for d in self.dims]

    def gains(self, cfg: Config, x: Mapping[str, float]) -> dict[str, list[float]]:
        """The config values of a trial's numbers, L excepted (see :meth:`fractions`)."""
        out: dict[str, list[float]] = {}
        for d in self.dims:
            if d.key != "sccdc.L":
                out.setdefault(d.key, list(cfg.params[d.key]))[d.index] = x[d.name]
        return out

    def fractions(self, x: Mapping[str, float]) -> tuple[float, ...] | None:
        if self.top is None:
            return None
        return tuple(x[f"sccdc.L[{i}]"] for i in range(len(self.top)))


def first_error_bound(cfg: Config, loop: Loop, robust: bool) -> float:
    """``max |z1(0)| = |x1(0) - x1d(0)|``: nominal, and over the ``sweep.x0`` box when ``robust``."""
    x1d0 = float(np.asarray(loop.funcs.x1d_vec((np.zeros(1),), loop.constants)[0]).reshape(-1)[0])
    x1 = [float(loop.x0[0]), *((cfg.sweep.x0_lo[0], cfg.sweep.x0_hi[0]) if robust else ())]
    return float(max(abs(v - x1d0) for v in x1))


def search_space(cfg: Config, loop: Loop, fixed: Sequence[str] = (), robust: bool = False) -> Space:
    """The search (the groups not held by ``fixed``); see the module docstring for the ranges.

    ``robust``: the trials are checked on draws of ``sweep.*``, so L1 must exceed |z1(0)|
    over the drawn initial states too. Raises ConfigError for a bad ``fixed`` and
    BadResultError when no L1 of the valid region can hold condition (2).
    """
    unknown = [f for f in fixed if f not in GROUPS]
    if unknown:
        raise ConfigError(f"--fix {', '.join(unknown)}: expected some of {', '.join(GROUPS)}")
    dims: list[Dimension] = []
    n = cfg.n
    if "sccdc.k" not in fixed:
        dims += [Dimension(f"sccdc.k[{i}]", "sccdc.k", i, max(1e-3, v / 100), min(1e9, v * 100), True)
                 for i, v in enumerate(cfg.sccdc.k)]
    if "sccdc.b" not in fixed:
        dims += [Dimension(f"sccdc.b[{i}]", "sccdc.b", i, max(1e-15, v * 1e-8), min(1e9, v * 100), True)
                 for i, v in enumerate(cfg.sccdc.b)]
    top: tuple[float, ...] | None = None
    z1_floor = 0.0
    if "sccdc.L" not in fixed:
        rho0, _ = reference_bound(loop, cfg.duration_s)
        room = cfg.plant.k_c[0] - rho0
        if not room > 0:
            raise BadResultError(f"max|x1d| = {rho0:.6g} is not below k_c1 = {cfg.plant.k_c[0]:g}: no L1 > 0 "
                                 "satisfies Assumption 2, whatever the gains; scale reference.x1d below k_c1")
        z1_floor = first_error_bound(cfg, loop, robust)
        if not z1_floor < room:
            raise BadResultError(f"|z1(0)| = |x1(0) - x1d(0)| reaches {z1_floor:.6g}"
                                 f"{' over the robust draws (sweep.x0_lo/x0_hi)' if robust else ''}, not below "
                                 f"k_c1 - rho0 = {room:.6g}: condition (2) fails for every L1 of the valid region "
                                 "(0 < L1 <= k_c1 - rho0); start x1 closer to x1d or relax plant.k_c[0]")
        top = (room, *cfg.plant.k_c[1:])
        dims += [Dimension(f"sccdc.L[{i}]", "sccdc.L", i, L_FRACTION_LO, 1.0, False) for i in range(n)]
    if "eso.omega" not in fixed:
        hi = 0.5 / cfg.dt_s
        for ch in loop.observers.bank.channels:
            w0 = cfg.eso.omega[ch.index - 1]
            dims.append(Dimension(f"eso.omega[{ch.index - 1}]", "eso.omega", ch.index - 1,
                                  min(max(1.0, w0 / 20), hi), hi, True))
    if not dims:
        raise ConfigError("every group is held by --fix: there is nothing to tune; free one of "
                          + ", ".join(GROUPS))
    return Space(tuple(dims), top, z1_floor)


def place_barriers(loop: Loop, cfg: Config, space: Space, fractions: Sequence[float]
                   ) -> tuple[list[float] | None, float, str]:
    """``(L, violation, reason)``: the barriers of ``fractions`` placed in order (:class:`Space`).

    ``cfg`` carries the trial's other gains. When some ``|z_i(0)|`` reaches ``top_i``, no
    L_i of the valid region holds condition (2): L is None and the violation is
    ``(n - i) + |z_i(0)| / top_i - 1`` (failing earlier in the chain counts more).
    """
    assert space.top is not None
    law = loop.law
    if not isinstance(law, BacksteppingLaw):
        raise ConfigError(f"sccdc tune searches SCCDC's barriers; {law.name} has none")
    n = cfg.n
    srcs = law.derivation.sources
    pos = [next(j for j, s in enumerate(srcs) if s.key == "sccdc.L" and s.index == i) for i in range(n)]
    params = list(law.propose(cfg).params)
    placed: list[float] = []
    for i in range(n):
        if i == 0:
            z = space.z1_floor
        else:
            try:
                z = abs(law.error(i + 1, params, 0.0, loop.x0, loop.q0))
            except LAW_FAILURES as exc:
                return None, float(n - i) + 1e6, f"z{i + 1}(0) cannot be evaluated: {exc}"
        top = space.top[i]
        if not (math.isfinite(z) and z < top):
            what = "k_c1 - rho0" if i == 0 else f"k_c{i + 1}"
            ratio = min(z / top, 1e6) if math.isfinite(z) else 1e6
            return None, float(n - i) + ratio - 1.0 + 1e-9, (
                f"condition (2): |z{i + 1}(0)| = {z:.4g} is not below {what} = {top:.4g}, the largest L{i + 1}")
        L = z + fractions[i] * (top - z)
        placed.append(L)
        params[pos[i]] = L
    return placed, -1.0, ""


@dataclass
class Evaluation:
    """The outcome of one trial: objective, constraints (<= 0 satisfied), the values it ran."""

    objective: float
    constraints: dict[str, float]
    values: dict[str, list[float]] = field(default_factory=dict)
    metrics: dict[str, Any] | None = None
    reason: str = ""  # what refused it, for the summary
    robust_evaluated: int = 0
    wall_s: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def feasible(self) -> bool:
        return all(v <= 0.0 for v in self.constraints.values())

    @property
    def worst(self) -> str:
        """The constraint it breaks most (its name), '' when feasible."""
        bad = {k: v for k, v in self.constraints.items() if v > 0.0}
        return max(bad, key=lambda k: bad[k]) if bad else ""


def _ok_constraints() -> dict[str, float]:
    return dict.fromkeys(CONSTRAINTS, -1.0)


def trial_loop(base: Loop, cfg: Config) -> Loop:
    """``base`` with the gains of ``cfg``: the law's parameters swapped, the observers rebuilt.

    No re-derivation: the law is symbolic in its gains; the observers' discrete matrices
    depend on omega, so their step is compiled anew (milliseconds).
    """
    law = base.law
    law.apply(law.propose(cfg))
    observers = build_observer_runtime(cfg, base.plant)
    return replace(base, cfg=cfg, observers=observers, law=law)


def _run_constraints(res: Any, doc: dict[str, Any], u_limit: float | None, total_steps: int) -> dict[str, float]:
    """A run's constraints, graded: how far past the limit, plus the share of the run not reached.

    A run stopped at its first violation is barely past the constraint whatever the gains;
    the unreached share tells the sampler which of two failing trials held out longer.
    """
    m = res.metrics
    c = _ok_constraints()
    short = 1.0 - min(res.steps, total_steps) / max(1, total_steps)
    ratio = max((s["max_ratio"] or 0.0) for s in doc["states"])
    if m.violation_total or (res.stopped or "").startswith("stopped at the first violation"):
        c["violation"] = max(ratio - 1.0, 1e-9) + short
    if res.diverged is not None:
        c["violation"] = max(c["violation"], 10.0 + short)
    if res.barrier_crossed is not None:
        c["barrier"] = 1.0 + short
    umax = doc["u_max_abs"] or 0.0
    if u_limit is not None:
        c["input limit"] = umax / u_limit - 1.0 + (short if umax > u_limit else 0.0)
    if m.gdt_late_max is not None:
        c["sampling"] = m.gdt_late_max / LOOP_GAIN_DT_LIMIT - 1.0
    return c


def evaluate(base: Loop, cfg: Config, values: Mapping[str, Sequence[float]], u_limit: float | None,
             robust_seeds: Sequence[int], best_so_far: float | None, *, space: Space | None = None,
             fractions: Sequence[float] | None = None) -> Evaluation:
    """One trial: barriers placed, the static check, the nominal run, the robust draws.

    ``values``: the trial's config values (whole lists); with ``fractions`` (and the
    ``space`` they belong to) ``sccdc.L`` comes from :func:`place_barriers`.
    ``robust_seeds``: the draws of the ``sweep.*`` ranges (the same for every trial);
    ``best_so_far``: the best feasible objective known, or None. Only a trial that would
    become the best runs the robust draws; a nominal run whose steady error passes
    ``PRUNE_FACTOR`` times the best stops there (its objective, the error so far, is a
    lower bound of the whole run's, ``extra["pruned"]``).
    """
    vals = {k: list(v) for k, v in values.items()}
    try:
        tcfg = cfg.with_values(vals, "tune")
        if fractions is not None:
            assert space is not None and space.top is not None
            tcfg = cfg.with_values({**vals, "sccdc.L": list(space.top)}, "tune")
            placed, violation, why = place_barriers(base, tcfg, space, fractions)
            if placed is None:
                return Evaluation(NO_RESULT, {**_ok_constraints(), "condition (2)": violation}, vals, reason=why)
            vals["sccdc.L"] = placed
            tcfg = cfg.with_values(vals, "tune")
    except ConfigError as exc:
        return Evaluation(NO_RESULT, {**_ok_constraints(), "condition (2)": 1.0}, vals, reason=str(exc))
    loop = trial_loop(base, tcfg)
    c = _ok_constraints()
    try:
        loop.law.compute(0.0, loop.x0, loop.q0)
    except BarrierCrossedError as exc:
        c["condition (2)"] = abs(exc.z) / exc.L - 1.0 + 1e-9
        return Evaluation(NO_RESULT, c, vals, reason=f"condition (2): |z{exc.index}(0)| = {abs(exc.z):.4g} >= "
                                                     f"L{exc.index} = {exc.L:.4g}")
    except LAW_FAILURES as exc:
        c["condition (2)"] = 1.0
        return Evaluation(NO_RESULT, c, vals, reason=f"the law cannot be evaluated at t = 0: {exc}")
    total = round(tcfg.duration_s / tcfg.dt_s)
    prune_at = PRUNE_FACTOR * best_so_far if best_so_far is not None else None
    try:
        res = simulate(loop, stop_at_violation=True, stop_u_above=u_limit, stop_steady_above=prune_at)
    except SimulationError as exc:
        c["violation"] = 1e3
        return Evaluation(NO_RESULT, c, vals, reason=str(exc))
    doc = res.document("tune", True)
    c = _run_constraints(res, doc, u_limit, total)
    steady = doc["tracking_error"]["max_abs_steady"]
    pruned = (res.stopped or "").startswith("stopped: steady")
    done = not res.stopped or pruned
    objective = float(steady) if steady is not None and math.isfinite(steady) and done else NO_RESULT
    ev = Evaluation(objective, c, vals, doc, reason="" if all(v <= 0 for v in c.values()) else
                    (res.stopped or _why(c)))
    if pruned:
        ev.extra["pruned"] = True
        ev.reason = res.stopped or ""
    if not ev.feasible or not robust_seeds:
        c["robust draws"] = max(0.0, *c.values()) if not ev.feasible else -1.0
        return ev
    if best_so_far is not None and objective >= best_so_far:
        c["robust draws"] = -1.0  # cannot become the best: not evaluated (see the docstring)
        ev.extra["robust_skipped"] = True
        return ev
    failed = 0
    for seed in robust_seeds:
        run_loop, why = draw_loop(loop, tcfg, seed)
        ev.robust_evaluated += 1
        if why:
            failed += 1
            break
        try:
            r = simulate(run_loop, tcfg.sweep.duration_s, stop_at_violation=True, stop_u_above=u_limit)
        except SimulationError:
            failed += 1
            break
        if r.metrics.violation_total or r.barrier_crossed is not None or r.diverged is not None or r.stopped:
            failed += 1
            break
    # graded by how many draws held before one failed
    c["robust draws"] = 1.0 - (ev.robust_evaluated - 1) / len(robust_seeds) if failed else -1.0
    if failed:
        ev.reason = f"robust draw {ev.robust_evaluated} of {len(robust_seeds)} fails"
    return ev


def _why(c: Mapping[str, float]) -> str:
    bad = [k for k, v in c.items() if v > 0]
    return "constraint violated: " + ", ".join(bad)


def robust_seeds(seed: int, count: int) -> list[int]:
    """The common random numbers of a study: the draws every trial is checked on."""
    rng = np.random.default_rng(seed)
    return [int(v) for v in rng.integers(0, 2**31 - 1, count)]
