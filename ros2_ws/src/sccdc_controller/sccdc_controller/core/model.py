"""The strict-feedback plant of eq. (1) and its integrator.

``x_i' = mu_i(x_1..x_i) x_{i+1} + G_i(x_1..x_i) + Delta_i(x, t)`` for ``i < n`` and
``x_n' = mu_n(x) u + G_n(x) + Delta_n(x, t)``, ``y = x_1``. The functions come from the
example YAML as safe expressions (:mod:`.expr`) and live in one :class:`~.expr.Graph`
that the ESO and control-law generators extend, so every derivative is exact.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from . import symbols
from .config import Config
from .errors import ConfigError
from .expr import Graph, compile_function, parse

State = tuple[float, ...]

#: the smooth start reaches this fraction of the reference at ``reference.fade_s``
FADE_REACHED = 0.99


@dataclass(frozen=True)
class PlantModel:
    """Symbolic plant: nodes of ``mu_i``, ``G_i``, ``Delta_i`` and ``x1d(t)`` in ``graph``."""

    n: int
    graph: Graph
    mu: tuple[int, ...]
    G: tuple[int, ...]
    delta: tuple[int, ...]
    x1d: int
    constant_names: tuple[str, ...]

    @property
    def state_vars(self) -> tuple[str, ...]:
        return tuple(symbols.state(i) for i in range(1, self.n + 1))

    @property
    def constant_vars(self) -> tuple[str, ...]:
        return tuple(symbols.constant(c) for c in self.constant_names)

    def x(self, i: int) -> int:
        """Node of state ``x_i`` (1-based)."""
        return self.graph.var(symbols.state(i))

    def known_drift(self, i: int, u: int | None = None) -> int:
        """Node of the modelled part of ``x_i'``: ``mu_i x_{i+1} + G_i`` (``mu_n u + G_n``)."""
        g = self.graph
        nxt = u if i == self.n else self.x(i + 1)
        if nxt is None:
            raise ValueError("the last channel's drift needs the input node")
        return g.add(g.mul(self.mu[i - 1], nxt), self.G[i - 1])


def build_plant(cfg: Config, graph: Graph | None = None) -> PlantModel:
    """Parse the plant and reference expressions of ``cfg`` into a graph, checking structure."""
    g = graph if graph is not None else Graph()
    n = cfg.n
    constants = tuple(sorted(cfg.plant.constants))
    const_nodes = {c: g.var(symbols.constant(c)) for c in constants}
    t = g.var(symbols.TIME)

    def names_upto(i: int, with_t: bool) -> dict[str, int]:
        names = dict(const_nodes)
        names.update({symbols.state(j): g.var(symbols.state(j)) for j in range(1, i + 1)})
        if with_t:
            names[symbols.TIME] = t
        return names

    mu: list[int] = []
    G: list[int] = []
    delta: list[int] = []
    for i in range(1, n + 1):
        # mu_i and G_i may use x_1..x_i only: strict feedback, which backstepping needs
        allowed = names_upto(i, with_t=False)
        beyond = f"x1..x{i} and the constants" if i < n else f"x1..x{n} and the constants"
        for label, texts, out in (("plant.mu", cfg.plant.mu, mu), ("plant.G", cfg.plant.G, G)):
            where = f"{label}[{i - 1}]"
            try:
                out.append(parse(texts[i - 1], g, allowed, where))
            except ConfigError as exc:
                if "unknown name" in str(exc):
                    raise ConfigError(f"{exc} (channel {i} may use {beyond})") from None
                raise
        delta.append(parse(cfg.plant.delta[i - 1], g, names_upto(n, with_t=True),
                           f"plant.delta[{i - 1}]"))
    x1d = parse(cfg.reference.x1d, g, {symbols.TIME: t, **const_nodes}, "reference.x1d")
    if cfg.reference.fade_s > 0.0:
        x1d = g.mul(x1d, fade_ramp(g, t, cfg.reference.fade_s, n))
    for i, node in enumerate(mu, start=1):
        if g.is_const(node) and g.value(node) == 0.0:
            raise ConfigError(f"plant.mu[{i - 1}] is identically 0; eq. (1) needs mu_i bounded away from 0")
    return PlantModel(n, g, tuple(mu), tuple(G), tuple(delta), x1d, constants)


def fade_ramp(g: Graph, t: int, fade_s: float, n: int) -> int:
    """``(1 - exp(-t/tau))^(n+1)``: 0 at t = 0 with its first n derivatives, 0.99 at ``fade_s``.

    Backstepping differentiates x1d up to n times; a reference that moves at t = 0 from
    a plant at rest makes ``z_i(0)`` of the order of the gains times ``x1d'(0)``. Multiplied
    by this ramp, the first n derivatives of x1d vanish at t = 0, and the ramp is smooth
    (an exponential, so the law's exact derivatives stay exact).
    """
    tau = -fade_s / math.log(1.0 - FADE_REACHED ** (1.0 / (n + 1)))
    rise = g.sub(g.one, g.func("exp", g.mul(g.const(-1.0 / tau), t)))
    return g.powc(rise, float(n + 1))


@dataclass(frozen=True)
class PlantFunctions:
    """Compiled plant: ``f(t, x, u, c) -> x'`` and the true disturbances for evaluation."""

    rhs: Callable[..., State]
    delta: Callable[..., tuple[Any, ...]]
    delta_vec: Callable[..., tuple[Any, ...]]
    x1d_vec: Callable[..., tuple[Any, ...]]
    mu_vec: Callable[..., tuple[Any, ...]]


def compile_plant(model: PlantModel) -> PlantFunctions:
    g = model.graph
    u = g.var(symbols.INPUT)
    rhs = [g.add(model.known_drift(i, u), model.delta[i - 1]) for i in range(1, model.n + 1)]
    groups = ((symbols.TIME,), model.state_vars, (symbols.INPUT,), model.constant_vars)
    dgroups = ((symbols.TIME,), model.state_vars, model.constant_vars)
    return PlantFunctions(
        rhs=compile_function(g, rhs, groups, name="plant_rhs"),
        delta=compile_function(g, list(model.delta), dgroups, name="plant_delta"),
        delta_vec=compile_function(g, list(model.delta), dgroups, name="plant_delta", vectorized=True),
        x1d_vec=compile_function(g, [model.x1d], ((symbols.TIME,), model.constant_vars), name="x1d",
                                 vectorized=True),
        mu_vec=compile_function(g, list(model.mu), ((symbols.TIME,), model.state_vars, model.constant_vars),
                                name="plant_mu", vectorized=True),
    )


def rk4_step(
    rhs: Callable[..., State], t: float, x: State, u: float, c: State, dt_s: float, substeps: int
) -> State:
    """Advance ``x`` by ``dt_s`` with ``u`` held (ZOH), in ``substeps`` classical RK4 steps."""
    h = dt_s / substeps
    for j in range(substeps):
        tj = t + j * h
        k1 = rhs((tj,), x, (u,), c)
        k2 = rhs((tj + 0.5 * h,), tuple(a + 0.5 * h * b for a, b in zip(x, k1, strict=True)), (u,), c)
        k3 = rhs((tj + 0.5 * h,), tuple(a + 0.5 * h * b for a, b in zip(x, k2, strict=True)), (u,), c)
        k4 = rhs((tj + h,), tuple(a + h * b for a, b in zip(x, k3, strict=True)), (u,), c)
        x = tuple(
            a + (h / 6.0) * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
            for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4, strict=True)
        )
    return x
