"""Offline sampled-data simulator: the structure the ROS loop has, without the middleware.

At sample ``k`` (``t_k = k dt``): the controller computes ``u_k`` from the measured
``x_k`` and the observer state ``q_k``; the actuator limits it to the applied input, and
the true plant is integrated over ``[t_k, t_k + dt]`` with it held (RK4, ``plant.substeps``
steps per period, or the MuJoCo model); when ``x_{k+1}`` is measured the observer steps
to ``q_{k+1}`` with ``(x_k, x_{k+1}, applied u_k)``. The ROS nodes perform exactly these
calls on exactly these objects (:class:`~.plant.SampledPlant`,
:class:`~.eso.ObserverRuntime`, the law), which is why the two agree to the bit.

Memory is independent of the run's length: samples are processed in chunks into the
streaming metrics (:mod:`.metrics`), and at most ``max_samples`` rows (every ``stride``-th)
are kept for figures and ``series.npz``. A run longer than ``max_steps`` control periods is
refused before it starts.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from .config import Config, LawName
from .errors import LAW_FAILURES, BarrierCrossedError, InputError, SimulationError
from .eso import ObserverRuntime, build_observer_runtime, xe_hat_series
from .expr import compile_box_check
from .laws import DeriveProgress, Law, make_controller
from .metrics import DIVERGED_FACTOR, RunMetrics, divergence
from .model import PlantFunctions, PlantModel, State, build_plant
from .plant import PlantRuntime, SampledPlant, build_plant_runtime, sampled_plant

#: rows of a run kept for figures and series (every stride-th sample beyond this)
DEFAULT_MAX_SAMPLES = 200_000
#: control periods a run may have before it is refused (``--max-steps`` raises it)
DEFAULT_MAX_STEPS = 100_000_000
_CHUNK = 8192


@dataclass
class Loop:
    """Everything built from one config: plant model, observers, law, and the truth.

    ``truth_constants`` are the true plant's constants when they differ from the model's
    (parameter mismatch); the controller and observers keep the nominal ones.
    """

    cfg: Config
    plant: PlantModel
    runtime: PlantRuntime
    observers: ObserverRuntime
    law: Law
    truth_constants: State | None = None
    #: the initial state of this run when it is not the config's (a sweep's draw)
    x0_run: State | None = None
    #: the MuJoCo truth's mass factor of this run (a sweep's draw of sweep.mass_scale)
    mass_scale: float = 1.0

    @property
    def name(self) -> LawName:
        return self.law.name

    @property
    def funcs(self) -> PlantFunctions:
        return self.runtime.funcs

    @property
    def constants(self) -> State:
        """The nominal plant constants (the controller's model)."""
        return self.runtime.constants

    @property
    def x0(self) -> State:
        return self.cfg.plant.x0 if self.x0_run is None else self.x0_run

    @property
    def q0(self) -> State:
        return self.observers.q0

    def sampled_plant(self) -> SampledPlant:
        """A fresh true plant for a run, at ``plant.x0``."""
        return sampled_plant(self.cfg, self.runtime, self.truth_constants, self.x0, self.mass_scale)

    def for_run(self, x0: State, q0: State, truth_constants: State | None, mass_scale: float = 1.0) -> Loop:
        """The same compiled loop from another initial state and observer state, with another truth."""
        return replace(self, observers=replace(self.observers, q0=q0), x0_run=x0, truth_constants=truth_constants,
                       mass_scale=mass_scale)


def build_loop(cfg: Config, law: LawName | None = None, use_cache: bool = True,
               progress: DeriveProgress | None = None) -> Loop:
    """Build plant, observers and the controller ``law`` (default ``controller.law``)."""
    name = law or cfg.controller.law
    plant = build_plant(cfg)
    runtime = build_plant_runtime(cfg, plant)
    observers = build_observer_runtime(cfg, plant)
    ctrl = make_controller(cfg, plant, observers.bank, name, use_cache, progress)
    return Loop(cfg=cfg, plant=plant, runtime=runtime, observers=observers, law=ctrl)


@dataclass
class SimResult:
    """The kept time series (every ``stride``-th sample), the metrics, and how the run ended."""

    law: LawName
    t: np.ndarray
    x: np.ndarray  # true state
    x_meas: np.ndarray  # what the observer and the law saw
    q: np.ndarray
    u: np.ndarray  # commanded
    u_applied: np.ndarray
    z: np.ndarray
    alpha: np.ndarray
    du_dxn: np.ndarray
    x1d: np.ndarray
    delta: np.ndarray
    xe_hat: np.ndarray
    metrics: RunMetrics
    barrier_crossed: BarrierCrossedError | None
    diverged: dict[str, Any] | None
    stopped: str | None
    wall_s: float
    steps: int
    stride: int = 1
    extra: dict[str, Any] = field(default_factory=dict)

    def document(self, config_path: str, feasible: bool) -> dict[str, Any]:
        """The metrics document of ``sccdc simulate --json``."""
        crossed = self.barrier_crossed
        return self.metrics.document(
            config=config_path, feasible=feasible, wall_s=self.wall_s, diverged=self.diverged,
            stopped=self.stopped,
            barrier_crossed=None if crossed is None else
            {"i": crossed.index, "t": crossed.t, "z": crossed.z, "L": crossed.L})


def _finite(v: float) -> bool:
    return -math.inf < v < math.inf


def step_budget(cfg: Config, duration_s: float, max_steps: int) -> int:
    """Control periods of a run, refused (InputError) beyond ``max_steps``."""
    steps = round(duration_s / cfg.dt_s)
    if steps > max_steps:
        raise InputError(
            f"a run of {duration_s:g} s at dt_s = {cfg.dt_s:g} s is {steps:,} control periods, beyond the budget of "
            f"{max_steps:,} (about {max_steps / 1e5 / 60:.0f} min at 100 k periods/s); shorten duration_s (--duration) "
            "or raise the budget with --max-steps")
    return steps


class _Chunks:
    """Turns the loop's rows into metrics and a decimated series, a chunk at a time."""

    def __init__(self, loop: Loop, metrics: RunMetrics, stride: int, n_q: int) -> None:
        self.loop = loop
        self.metrics = metrics
        self.stride = stride
        self.n = loop.plant.n
        self.n_q = n_q
        self.layout = loop.law.layout
        self.seen = 0
        self.kept: list[np.ndarray] = []
        cfg = loop.cfg
        self.mu_n: Callable[..., tuple[Any, ...]] = loop.funcs.mu_vec
        self.dt_s = cfg.dt_s

    def flush(self, rows: list[tuple[float, ...]], last: bool) -> None:
        if not rows:
            return
        data = np.array(rows, dtype=float)
        n, nq, lay = self.n, self.n_q, self.layout
        t = data[:, 0]
        x = data[:, 1:1 + n]
        xm = data[:, 1 + n:1 + 2 * n]
        out = data[:, 1 + 2 * n + nq:1 + 2 * n + nq + lay.width]
        applied = data[:, -1]
        c = self.loop.constants
        x1d = np.broadcast_to(np.asarray(self.loop.funcs.x1d_vec((t,), c)[0], dtype=float), t.shape)
        z = out[:, 1:1 + lay.n_z]
        alpha = out[:, 1 + lay.n_z:1 + lay.n_z + lay.n_alpha]
        gdt = None
        if lay.has_du_dxn:
            mu = np.broadcast_to(np.asarray(self.mu_n((t,), tuple(xm.T), c)[-1], dtype=float), t.shape)
            gdt = -mu * out[:, -1] * self.dt_s
        self.metrics.add(t, x, x1d, out[:, 0], applied, z, alpha, gdt)
        idx = np.arange(self.seen, self.seen + len(t))
        keep = (idx % self.stride) == 0
        if last:
            keep[-1] = True
        self.kept.append(data[keep])
        self.seen += len(t)
        rows.clear()

    def series(self) -> np.ndarray:
        width = 1 + 2 * self.n + self.n_q + self.layout.width + 1
        return np.concatenate(self.kept) if self.kept else np.zeros((0, width))


def simulate(loop: Loop, duration_s: float | None = None, progress: Callable[[float], None] | None = None,
             *, max_samples: int = DEFAULT_MAX_SAMPLES, max_steps: int = DEFAULT_MAX_STEPS,
             stop_at_violation: bool = False, stop_u_above: float | None = None,
             stop_steady_above: float | None = None) -> SimResult:
    """Run the closed loop for ``duration_s`` (default ``duration_s`` of the config).

    A barrier crossing ends the run and is reported in the result, as does a state
    beyond ``DIVERGED_FACTOR`` times its constraint (diverged) and, with
    ``stop_at_violation``, the first sample outside a constraint, and with
    ``stop_u_above`` the first command beyond it (what the tuner needs to know, cheaply),
    and with ``stop_steady_above`` a steady tracking error beyond it (seen a chunk of
    samples at a time: the steady max only grows, so the run cannot end below it);
    a non-finite input or state raises :class:`SimulationError` naming the time.
    """
    cfg = loop.cfg
    dt = cfg.dt_s
    duration = cfg.duration_s if duration_s is None else duration_s
    steps = step_budget(cfg, duration, max_steps)
    law = loop.law
    law.reset()
    compute, advance = law.compute, law.advance
    plant = loop.sampled_plant()
    obs = loop.observers
    eso_step, c = obs.step, obs.constants
    q = obs.q0
    k_c = cfg.plant.k_c
    metrics = RunMetrics(law=law.name, k_c=k_c, barriers=law.barriers, n_z=law.layout.n_z,
                         n_alpha=law.layout.n_alpha, duration_s=duration, dt_s=dt, u_limit=cfg.plant.u_max,
                         du_limit=cfg.plant.du_max)
    chunks = _Chunks(loop, metrics, max(1, math.ceil((steps + 1) / max(1, max_samples))), len(q))
    limits = k_c if stop_at_violation else tuple(DIVERGED_FACTOR * k for k in k_c)
    inside = compile_box_check(limits)
    rows: list[tuple[float, ...]] = []
    append = rows.append
    crossed: BarrierCrossedError | None = None
    diverged: dict[str, Any] | None = None
    stopped: str | None = None
    report_every = max(1, steps // 100)
    actuator = plant.actuator
    u_stop = stop_u_above
    start = time.perf_counter()
    k = 0
    for k in range(steps + 1):
        t = k * dt
        x = plant.x
        try:
            out = compute(t, x, q)
        except BarrierCrossedError as exc:
            crossed = exc.at(t)
            break
        except LAW_FAILURES as exc:
            raise SimulationError(f"{law.name}: control law failed at t = {t:.6g} s: {exc}") from None
        u = out[0]
        if not _finite(u):
            raise SimulationError(f"{law.name}: non-finite input u = {u!r} at t = {t:.6g} s, x = {x}")
        if u_stop is not None and not -u_stop <= u <= u_stop:
            append((t, *plant.x_true, *x, *q, *out, actuator.apply(u, plant.u_applied)))
            stopped = f"stopped at the first command beyond the limit: |u| = {abs(u):.6g} > {u_stop:g} at t = {t:.6g} s"
            break
        xt = plant.x_true
        if k == steps:
            append((t, *xt, *x, *q, *out, actuator.apply(u, plant.u_applied)))
            break
        advance(t, x, dt)
        try:
            applied = plant.advance(u)
        except LAW_FAILURES as exc:
            raise SimulationError(f"plant integration failed at t = {t:.6g} s: {exc}") from None
        append((t, *xt, *x, *q, *out, applied))
        if not inside(xt):
            i = next(j for j, v in enumerate(xt) if not abs(v) <= limits[j])
            v = xt[i]
            diverged = divergence(t, xt, k_c)
            if diverged is None:
                stopped = f"stopped at the first violation: |x{i + 1}| = {abs(v):.6g} > k_c{i + 1} = {k_c[i]:g} " \
                          f"at t = {t:.6g} s"
            break
        q = eso_step(x, plant.x, (applied,), q, c)
        if len(rows) >= _CHUNK:
            chunks.flush(rows, last=False)
            if stop_steady_above is not None:
                e_max = metrics.e_steady_max.get(0)
                if e_max is not None and e_max > stop_steady_above:
                    stopped = f"stopped: steady |e| = {e_max:.6g} > {stop_steady_above:g} by t = {t:.6g} s"
                    break
        if progress is not None and k % report_every == 0:
            progress(t)
    wall = time.perf_counter() - start
    chunks.flush(rows, last=True)
    data = chunks.series()
    if len(data) and not all(_finite(v) for v in data[-1]) and diverged is None:
        raise SimulationError(f"{law.name}: non-finite state at t = {data[-1, 0]:.6g} s")
    return _assemble(loop, data, metrics, crossed, diverged, stopped, wall, k, chunks.stride)


def _assemble(loop: Loop, data: np.ndarray, metrics: RunMetrics, crossed: BarrierCrossedError | None,
              diverged: dict[str, Any] | None, stopped: str | None, wall: float, steps: int,
              stride: int) -> SimResult:
    n = loop.plant.n
    nq = len(loop.observers.q0)
    lay = loop.law.layout
    col = 0

    def take(width: int) -> np.ndarray:
        nonlocal col
        block = data[:, col:col + width]
        col += width
        return block

    t = take(1)[:, 0]
    x = take(n)
    x_meas = take(n)
    q = take(nq)
    out = take(lay.width)
    u_applied = take(1)[:, 0]
    u = out[:, 0]
    z = out[:, 1:1 + lay.n_z]
    alpha = out[:, 1 + lay.n_z:1 + lay.n_z + lay.n_alpha]
    du = out[:, -1] if lay.has_du_dxn else np.full(len(t), np.nan)
    truth = loop.truth_constants if loop.truth_constants is not None else loop.constants
    x1d = np.broadcast_to(np.asarray(loop.funcs.x1d_vec((t,), loop.constants)[0], dtype=float), t.shape).copy()
    if loop.cfg.plant.engine == "model" and len(t):
        delta = np.column_stack([np.broadcast_to(np.asarray(d, dtype=float), t.shape)
                                 for d in loop.funcs.delta_vec((t,), tuple(x.T), truth)])
    else:
        delta = np.full((len(t), n), np.nan)  # an engine's truth has no closed-form Delta_i
    return SimResult(
        law=loop.name, t=t, x=x, x_meas=x_meas, q=q, u=u, u_applied=u_applied, z=z, alpha=alpha, du_dxn=du,
        x1d=x1d, delta=delta, xe_hat=xe_hat_series(loop.observers.bank, q), metrics=metrics,
        barrier_crossed=crossed, diverged=diverged, stopped=stopped, wall_s=wall, steps=steps, stride=stride,
    )


def save_series(res: SimResult, path: str) -> None:
    """Write the kept time series as a compressed ``.npz`` (one array per signal, and the stride)."""
    np.savez_compressed(path, t=res.t, x=res.x, x_meas=res.x_meas, q=res.q, u=res.u, u_applied=res.u_applied,
                        z=res.z, alpha=res.alpha, x1d=res.x1d, delta=res.delta, xe_hat=res.xe_hat,
                        stride=np.array(res.stride))
