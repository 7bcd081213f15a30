"""Offline sampled-data simulator: the structure the ROS loop has, without the middleware.

At sample ``k`` (``t_k = k dt``): the controller computes ``u_k`` from the measured
``x_k`` and the observer state ``q_k``; the continuous plant is integrated over
``[t_k, t_k + dt]`` with ``u_k`` held (RK4, ``plant.substeps`` steps per period); when
``x_{k+1}`` is measured the observer steps to ``q_{k+1}`` with ``(x_k, x_{k+1}, u_k)``.
The ROS nodes perform exactly these calls on exactly these objects, which is why the two
can agree to rounding.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .config import Config
from .errors import BarrierCrossedError, SimulationError
from .eso import EsoBank, build_eso, xe_hat_series
from .laws import Controller, make_controller
from .model import PlantFunctions, PlantModel, State, build_plant, compile_plant, rk4_step


@dataclass(frozen=True)
class PlantRuntime:
    """The compiled plant of a config and its sampled-data step (what the plant node runs)."""

    cfg: Config
    plant: PlantModel
    funcs: PlantFunctions
    constants: State

    @property
    def x0(self) -> State:
        return tuple(float(v) for v in self.cfg["plant.x0"])

    def step(self, t_s: float, x: State, u: float) -> State:
        """``x(t + dt)`` from ``x(t)`` with ``u`` held over the control period."""
        return rk4_step(self.funcs.rhs, t_s, x, u, self.constants, self.cfg.dt_s,
                        int(self.cfg["plant.substeps"]))

    def delta(self, t_s: float, x: State) -> tuple[float, ...]:
        """The true disturbances at ``(t, x)``, for evaluation."""
        return tuple(float(v) for v in self.funcs.delta((t_s,), x, self.constants))


def build_plant_runtime(cfg: Config) -> PlantRuntime:
    plant = build_plant(cfg)
    return PlantRuntime(cfg, plant, compile_plant(plant),
                        tuple(cfg.constants[c] for c in plant.constant_names))


@dataclass(frozen=True)
class ObserverRuntime:
    """The observers of a config and their discrete step (what the ESO node runs)."""

    bank: EsoBank
    step: Callable[..., State]
    q0: State

    def restart(self, q: State, x: State) -> State:
        """``q`` with every state estimate ``xh_j`` reset to the measured ``x_j``.

        For a real-time gap too long to step across; the disturbance estimates are kept.
        """
        out = list(q)
        for j, k in self.bank.xh_positions():
            out[k] = x[j]
        return tuple(out)


def build_observer_runtime(cfg: Config, plant: PlantModel) -> ObserverRuntime:
    bank = build_eso(cfg, plant)
    return ObserverRuntime(bank, bank.compile_step(cfg), bank.initial_state(cfg))


@dataclass
class Stack:
    """Everything built from one config: plant, observers, controller and compiled steps."""

    cfg: Config
    plant: PlantModel
    funcs: PlantFunctions
    bank: EsoBank
    eso_step: Callable[..., State]
    controller: Controller
    constants: State
    law: str
    #: the true plant's constants when they differ from the model's (parameter mismatch)
    plant_constants: State | None = None

    @property
    def x0(self) -> State:
        return tuple(float(v) for v in self.cfg["plant.x0"])

    @property
    def q0(self) -> State:
        return self.bank.initial_state(self.cfg)

    def plant_step(self, t_s: float, x: State, u: float) -> State:
        return self.plant_runtime.step(t_s, x, u)

    @property
    def plant_runtime(self) -> PlantRuntime:
        truth = self.constants if self.plant_constants is None else self.plant_constants
        return PlantRuntime(self.cfg, self.plant, self.funcs, truth)


def build_stack(cfg: Config, law: str | None = None, use_cache: bool = True) -> Stack:
    """Build plant, observers and the controller ``law`` (default ``controller.law``)."""
    name = law or str(cfg["controller.law"])
    prt = build_plant_runtime(cfg)
    ort = build_observer_runtime(cfg, prt.plant)
    ctrl = make_controller(cfg, prt.plant, ort.bank, name, use_cache)
    return Stack(cfg=cfg, plant=prt.plant, funcs=prt.funcs, bank=ort.bank, eso_step=ort.step,
                 controller=ctrl, constants=prt.constants, law=name)


@dataclass
class SimResult:
    """Time series at the samples and how the run ended."""

    law: str
    t: np.ndarray
    x: np.ndarray
    q: np.ndarray
    u: np.ndarray
    z: np.ndarray
    alpha: np.ndarray
    du_dxn: np.ndarray
    x1d: np.ndarray
    delta: np.ndarray
    xe_hat: np.ndarray
    barrier_crossed: BarrierCrossedError | None
    wall_s: float
    steps: int
    extra: dict[str, Any] = field(default_factory=dict)


def _finite(v: float) -> bool:
    return -math.inf < v < math.inf


def simulate(stack: Stack, duration_s: float | None = None,
             progress: Callable[[float], None] | None = None) -> SimResult:
    """Run the closed loop for ``duration_s`` (default ``duration_s`` of the config).

    A barrier crossing ends the run and is reported in the result; a non-finite input or
    state raises :class:`SimulationError` naming the time.
    """
    cfg = stack.cfg
    dt = cfg.dt_s
    duration = cfg.duration_s if duration_s is None else duration_s
    steps = round(duration / dt)
    ctrl = stack.controller
    ctrl.reset()
    compute, advance = ctrl.compute, ctrl.advance
    eso_step, plant_step = stack.eso_step, stack.plant_runtime.step  # plant: true constants
    c = stack.constants
    x, q = stack.x0, stack.q0
    rows: list[tuple[float, ...]] = []
    append = rows.append
    crossed: BarrierCrossedError | None = None
    report_every = max(1, steps // 100)
    start = time.perf_counter()
    k = 0
    for k in range(steps + 1):
        t = k * dt
        try:
            out = compute(t, x, q)
        except BarrierCrossedError as exc:
            crossed = exc.at(t)
            break
        except (ZeroDivisionError, ValueError, OverflowError) as exc:
            raise SimulationError(f"{stack.law}: control law failed at t = {t:.6g} s: {exc}") from None
        u = out[0]
        if not _finite(u):
            raise SimulationError(f"{stack.law}: non-finite input u = {u!r} at t = {t:.6g} s, x = {x}")
        append((t, *x, *q, *out))
        if k == steps:
            break
        advance(t, x, dt)
        try:
            x_next = plant_step(t, x, u)
        except (ZeroDivisionError, ValueError, OverflowError) as exc:
            raise SimulationError(f"plant integration failed at t = {t:.6g} s: {exc}") from None
        q = eso_step(x, x_next, (u,), q, c)
        x = x_next
        if progress is not None and k % report_every == 0:
            progress(t)
    wall = time.perf_counter() - start
    if rows and not all(_finite(v) for v in rows[-1]):
        raise SimulationError(f"{stack.law}: non-finite state at t = {rows[-1][0]:.6g} s")
    return _assemble(stack, rows, crossed, wall, k)


def _assemble(stack: Stack, rows: list[tuple[float, ...]], crossed: BarrierCrossedError | None,
              wall: float, steps: int) -> SimResult:
    n = stack.plant.n
    nq = len(stack.bank.state_names)
    width = 1 + n + nq + (2 if stack.law == "pi" else 2 * n + 1)
    data = np.array(rows, dtype=float) if rows else np.zeros((0, width))
    col = 0

    def take(width: int) -> np.ndarray:
        nonlocal col
        block = data[:, col:col + width]
        col += width
        return block

    t = take(1)[:, 0]
    x = take(n)
    q = take(nq)
    u = take(1)[:, 0]
    if stack.law == "pi":
        z = take(1)
        alpha = np.zeros((len(t), 0))
        du = np.full(len(t), np.nan)
    else:
        z = take(n)
        alpha = take(n - 1)
        du = take(1)[:, 0]
    c = stack.plant_runtime.constants  # the true disturbances are the true plant's
    x1d = np.broadcast_to(np.asarray(stack.funcs.x1d_vec((t,), stack.constants)[0], dtype=float),
                          t.shape).copy()
    delta = np.column_stack([
        np.broadcast_to(np.asarray(d, dtype=float), t.shape)
        for d in stack.funcs.delta_vec((t,), tuple(x.T), c)
    ]) if len(t) else np.zeros((0, n))
    return SimResult(
        law=stack.law, t=t, x=x, q=q, u=u, z=z, alpha=alpha, du_dxn=du, x1d=x1d, delta=delta,
        xe_hat=xe_hat_series(stack.bank, q), barrier_crossed=crossed, wall_s=wall, steps=steps,
    )


def metrics(stack: Stack, res: SimResult, duration_s: float, config_path: str,
            feasible: bool) -> dict[str, Any]:
    """The metrics document of ``sccdc simulate --json`` (shape fixed by the issue tracker)."""
    cfg = stack.cfg
    e = res.x[:, 0] - res.x1d if len(res.t) else np.zeros(0)
    steady_from = duration_s / 2.0
    steady = res.t >= steady_from - 1e-12
    es = e[steady]

    def fmax(a: np.ndarray) -> float | None:
        return float(np.max(np.abs(a))) if a.size else None

    states = []
    for i in range(stack.plant.n):
        bound = float(cfg["plant.k_c"][i])
        xi = res.x[:, i]
        states.append({"name": f"x{i + 1}", "max_abs": fmax(xi), "bound": bound,
                       "violations": int(np.count_nonzero(np.abs(xi) > bound))})
    barriers = stack.controller.barriers
    zs = [{"name": f"z{i + 1}", "max_abs": fmax(res.z[:, i]),
           "barrier": None if barriers is None else barriers[i]} for i in range(res.z.shape[1])]
    crossed = res.barrier_crossed
    return {
        "controller": res.law,
        "config": config_path,
        "duration_s": duration_s,
        "dt_s": cfg.dt_s,
        "tracking_error": {
            "max_abs": fmax(e),
            "max_abs_steady": fmax(es),
            "rms_steady": float(np.sqrt(np.mean(es**2))) if es.size else None,
            "steady_from_s": steady_from,
        },
        "states": states,
        "z": zs,
        "u_max_abs": fmax(res.u),
        "feasible": feasible,
        "barrier_crossed": None if crossed is None else
        {"i": crossed.index, "t": crossed.t, "z": crossed.z, "L": crossed.L},
        "wall_s": res.wall_s,
    }


def save_series(res: SimResult, path: str) -> None:
    """Write the time series as a compressed ``.npz`` (one array per signal)."""
    np.savez_compressed(path, t=res.t, x=res.x, q=res.q, u=res.u, z=res.z, alpha=res.alpha,
                        x1d=res.x1d, delta=res.delta, xe_hat=res.xe_hat)
