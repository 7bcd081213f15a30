"""Control laws: SCCDC (eqs. 10, 14, 15, 21) for any order n and the paper's baselines.

All backstepping laws share one generator with three switches:

======== ===== =========================== =====================
law      BLF   disturbance compensation    model compensation
======== ===== =========================== =====================
sccdc    yes   yes (``xe_hat`` from ESO)   yes
fnrcdc   no    yes                         yes
flc      no    no                          yes
rfc      no    no                          no (``alpha_i = -k_i z_i``)
======== ===== =========================== =====================

With ``z_1 = x_1 - x1d``, ``z_i = x_i - alpha_{i-1}``, ``D_i = L_i^2 - z_i^2`` and
``s_k = omega_k^p`` (``p`` = 1 for eq. 4 observers, 2 for eq. 34), SCCDC is::

    alpha_i = ( -G_i - xe_hat_i + alpha_dot_{(i-1)c} - k_i z_i - b_i s_i^2 z_i / (2 D_i)
                - mu_{i-1} b_{i-1} z_{i-1} D_i / (b_i D_{i-1})
                - b_i sum_{k<i} (s_k d alpha_{i-1}/d x_k)^2 z_i / (2 D_i) ) / mu_i

with ``alpha_dot_{0c} = x1d'`` and ``u = alpha_n``. ``alpha_dot_{ic}`` is eq. (15): the
derivative of ``alpha_i`` along the modelled dynamics of ``x`` (with ``xe_hat``) and the
exact observer dynamics. Terms of channels without an observer drop out (their
``s_k = 0``, ``xe_hat = 0``), which gives eq. (36)'s ``alpha_1 = x1d' - k1 z1``.

Every partial derivative is taken exactly on the hash-consed expression graph
(:meth:`.expr.Graph.diff`); the result is cached on disk as a graph (never as code) keyed
by the structure of the example, so gains and constants can change without
re-derivation. The FNRCDC of the paper omits the ``z_{i-1}`` coupling term, and so do we.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

from . import symbols
from .config import Config, LawName
from .errors import ConfigError
from .eso import EsoBank
from .expr import BarrierCheck, Graph, compile_function
from .model import PlantModel

_DERIVATION_VERSION = 4

#: ``(what was just done, seconds since the start)``, after each stage of building a law
DeriveProgress = Callable[[str, float], None]

#: the terms of ``u`` (the last backstepping step) that ``sccdc check`` breaks ``u(0)`` into
#: (in the order the law sums them, which fixes its rounding)
U_TERMS = ("model compensation", "disturbance compensation", "alpha_dot", "feedback", "BLF damping",
           "coupling", "observer damping")


@dataclass(frozen=True)
class Layout:
    """Where a law's outputs are: ``(u, z_1..z_nz, alpha_1..alpha_na[, du/dx_n])``."""

    n_z: int
    n_alpha: int
    has_du_dxn: bool

    @property
    def width(self) -> int:
        return 1 + self.n_z + self.n_alpha + (1 if self.has_du_dxn else 0)

    def z(self, out: Sequence[float]) -> Sequence[float]:
        return out[1:1 + self.n_z]

    def alpha(self, out: Sequence[float]) -> Sequence[float]:
        return out[1 + self.n_z:1 + self.n_z + self.n_alpha]

    def du_dxn(self, out: Sequence[float]) -> float | None:
        return out[-1] if self.has_du_dxn else None


class Law(Protocol):
    """What the simulator, the nodes and the checks need of a control law."""

    name: LawName
    n: int
    layout: Layout
    #: L_i of the barrier Lyapunov function, None for laws without barriers
    barriers: tuple[float, ...] | None
    #: b_i of the barrier Lyapunov function, None for laws without barriers
    blf_weights: tuple[float, ...] | None
    #: whether the law compensates the observers' disturbance estimates
    uses_disturbance_estimate: bool

    def reset(self) -> None: ...

    def compute(self, t_s: float, x: Sequence[float], q: Sequence[float]) -> tuple[float, ...]: ...

    def advance(self, t_s: float, x: Sequence[float], dt_s: float) -> None: ...

    def propose(self, cfg: Config) -> GainUpdate:
        """The gains of ``cfg`` for this law, checked but not in effect (raises ConfigError)."""
        ...

    def trial(self, update: GainUpdate, t_s: float, x: Sequence[float], q: Sequence[float]) -> tuple[float, ...]:
        """The law's output with ``update`` at one sample; nothing changes."""
        ...

    def apply(self, update: GainUpdate) -> None: ...

    def terms(self, t_s: float, x: Sequence[float], q: Sequence[float]) -> list[dict[str, float]] | None:
        """Every ``alpha_i`` (``alpha_n = u``) broken into :data:`U_TERMS`; None for laws without them."""
        ...

    def du_dxn_terms(self, t_s: float, x: Sequence[float], q: Sequence[float]) -> dict[str, float] | None:
        """``du/dx_n`` broken into the terms of ``u`` it comes from; None for laws without them."""
        ...


@dataclass(frozen=True)
class GainUpdate:
    """New gains of a law: the parameter vector of its generated function, its barriers."""

    law: LawName
    params: tuple[float, ...]
    barriers: tuple[float, ...] | None
    blf_weights: tuple[float, ...] | None


@dataclass(frozen=True)
class Derivation:
    """A derived backstepping law: graph, outputs and the variable layout of its function.

    Outputs are ``(u, z_1..z_n, alpha_1..alpha_{n-1}, du/dx_n)``; ``terms[i - 1]`` are the
    nodes of :data:`U_TERMS` of step ``i`` (their sum is ``alpha_i``; ``alpha_n = u``).
    ``sources`` says where each parameter variable's value comes from in a config.
    """

    law: LawName
    n: int
    graph: Graph
    outputs: tuple[int, ...]
    terms: tuple[tuple[int, ...], ...]
    checks: tuple[BarrierCheck, ...]
    state_vars: tuple[str, ...]
    eso_vars: tuple[str, ...]
    param_vars: tuple[str, ...]
    derive_s: float
    from_cache: bool

    @property
    def sources(self) -> tuple[symbols.Source, ...]:
        return tuple(symbols.source(v, self.law) for v in self.param_vars)

    @property
    def arg_groups(self) -> tuple[tuple[str, ...], ...]:
        return ((symbols.TIME,), self.state_vars, self.eso_vars, self.param_vars)

    def compile(self, backend: str = "python") -> Callable[..., tuple[float, ...]]:
        """The law as a function; ``native``: the same program compiled as C (:mod:`.native`)."""
        if backend == "native":
            from .native import compile_native

            return compile_native(self.graph, self.outputs, self.arg_groups, name=f"{self.law}_law",
                                  checks=self.checks)
        return compile_function(self.graph, self.outputs, self.arg_groups, name=f"{self.law}_law",
                                checks=self.checks)

    def compile_terms(self, extra: Sequence[int] = ()) -> Callable[..., tuple[float, ...]]:
        """``(*terms of every step, *extra)`` as a function of the law's arguments.

        For diagnostics, not the loop; barriers are not checked (the point may lie beyond
        them: that is what the diagnosis is for).
        """
        flat = [node for step in self.terms for node in step]
        return compile_function(self.graph, (*flat, *extra), self.arg_groups, name=f"{self.law}_terms")

    def compile_error(self, i: int) -> Callable[..., tuple[float, ...]]:
        """``(z_i,)`` alone as a function of the law's arguments, no barrier checked.

        ``z_i`` depends on ``L_1..L_{i-1}`` only; the tuner places the barriers in order
        with it (:func:`.tuning.place_barriers`), before the later ones have values.
        """
        return compile_function(self.graph, (self.outputs[i],), self.arg_groups, name=f"{self.law}_z{i}")

    def node_count(self) -> int:
        return self.graph.count(self.outputs)


def derive(plant: PlantModel, bank: EsoBank, law: LawName, progress: DeriveProgress | None = None) -> Derivation:
    """Build ``u`` of ``law`` symbolically (no cache)."""
    spec = LAW_SPECS[law]
    blf, dc, mc = spec.blf, spec.disturbance, spec.model
    start = time.perf_counter()
    g = plant.graph
    n = plant.n
    t = g.var(symbols.TIME)
    x = [plant.x(i) for i in range(1, n + 1)]
    qdot = bank.derivative_nodes()
    two = g.const(2.0)

    def xe_hat(i: int) -> int:
        return g.var(symbols.disturbance(i)) if dc and bank.channel(i) is not None else g.zero

    def s_sq(i: int) -> int | None:
        ch = bank.channel(i)
        if ch is None:
            return None
        return g.powc(g.var(symbols.omega(i)), 2.0 * ch.scale_power)

    def k(i: int) -> int:
        return g.var(symbols.gain("k", i))

    z: list[int] = [g.sub(x[0], plant.x1d)]
    D: list[int] = []
    alphas: list[int] = []
    alpha_dot_c: int = g.diff(plant.x1d, t)
    checks: list[BarrierCheck] = []
    named: dict[str, int] = {}
    step_terms: list[tuple[int, ...]] = []
    for i in range(1, n + 1):
        if i > 1:
            z.append(g.sub(x[i - 1], alphas[-1]))
        zi = z[-1]
        named = dict.fromkeys(U_TERMS, g.zero)
        if blf:
            checks.append(BarrierCheck(zi, symbols.gain("L", i), i))
            Li = g.var(symbols.gain("L", i))
            D.append(g.sub(g.mul(Li, Li), g.mul(zi, zi)))
        named["feedback"] = g.neg(g.mul(k(i), zi))
        if mc:
            named["model compensation"] = g.neg(plant.G[i - 1])
            named["disturbance compensation"] = g.neg(xe_hat(i))
            named["alpha_dot"] = alpha_dot_c
        if blf:
            bi = g.var(symbols.gain("b", i))
            two_D = g.mul(two, D[-1])
            own = s_sq(i)
            if own is not None:
                named["BLF damping"] = g.neg(g.div(g.mul(g.mul(bi, own), zi), two_D))
            if i > 1:
                b_prev = g.var(symbols.gain("b", i - 1))
                coupling = g.div(g.mul(g.mul(g.mul(plant.mu[i - 2], b_prev), z[-2]), D[-1]),
                                 g.mul(bi, D[-2]))
                named["coupling"] = g.neg(coupling)
                damping = []
                for kk in range(1, i):
                    sk = s_sq(kk)
                    if sk is not None:
                        d = g.diff(alphas[-1], x[kk - 1])
                        damping.append(g.mul(sk, g.mul(d, d)))
                if damping:
                    named["observer damping"] = g.neg(g.div(g.mul(g.mul(bi, g.sum(damping)), zi), two_D))
        num = g.sum(named[name] for name in U_TERMS)
        alpha = g.div(num, plant.mu[i - 1]) if mc else num
        step_terms.append(tuple(g.div(named[name], plant.mu[i - 1]) if mc else named[name] for name in U_TERMS))
        alphas.append(alpha)
        if i < n and mc:
            # eq. (15): d alpha_i / dt along modelled plant dynamics and exact observer dynamics
            parts = [g.diff(alpha, t)]
            for kk in range(1, i + 1):
                drift = g.add(plant.known_drift(kk), xe_hat(kk))
                parts.append(g.mul(g.diff(alpha, x[kk - 1]), drift))
            for name in bank.state_names:
                dq = g.diff(alpha, g.var(name))
                if dq != g.zero:
                    parts.append(g.mul(dq, qdot[name]))
            alpha_dot_c = g.sum(parts)
        if progress is not None:
            progress(f"step {i} of {n} derived ({g.count([alpha])} nodes)", time.perf_counter() - start)
    u = alphas[-1]
    terms = tuple(step_terms)
    outputs = (u, *z, *alphas[:-1], g.diff(u, x[-1]))
    known = {symbols.TIME, *plant.state_vars, *bank.state_names}
    params = tuple(sorted(g.free_vars((*outputs, *(t for step in terms for t in step))) - known))
    return Derivation(
        law=law, n=n, graph=g, outputs=outputs, terms=terms, checks=tuple(checks),
        state_vars=plant.state_vars, eso_vars=bank.state_names, param_vars=params,
        derive_s=time.perf_counter() - start, from_cache=False,
    )


# ------------------------------------------------------------------------------------
# Disk cache of derivations
# ------------------------------------------------------------------------------------
def cache_dir() -> Path:
    """``$SCCDC_CACHE_DIR``, else ``$XDG_CACHE_HOME/sccdc``, else ``~/.cache/sccdc``."""
    env = os.environ.get("SCCDC_CACHE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "sccdc"


def structure_key(cfg: Config, bank: EsoBank, law: LawName) -> str:
    """Hash of everything the symbolic law depends on (not gains or constant values)."""
    doc = {
        "v": _DERIVATION_VERSION,
        "law": law,
        "n": cfg.n,
        "mu": list(cfg.plant.mu),
        "G": list(cfg.plant.G),
        "x1d": cfg.reference.x1d,
        "fade_s": cfg.reference.fade_s,
        "eso": [(c.index, c.kind) for c in bank.channels],
        "constants": sorted(cfg.plant.constants),
    }
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:32]


def derive_cached(cfg: Config, plant: PlantModel, bank: EsoBank, law: LawName,
                  use_cache: bool = True, progress: DeriveProgress | None = None) -> Derivation:
    """:func:`derive`, loading and storing the result in :func:`cache_dir`."""
    path = cache_dir() / f"{law}-{structure_key(cfg, bank, law)}.json"
    if use_cache and path.is_file():
        start = time.perf_counter()
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
            graph = Graph.from_json(doc["graph"])
            count = len(graph.nodes)
            refs = [*doc["outputs"], *(t for step in doc["terms"] for t in step), *(c[0] for c in doc["checks"])]
            if any(not (isinstance(r, int) and 0 <= r < count) for r in refs):
                raise ValueError("node reference out of range")
            return Derivation(
                law=law, n=cfg.n, graph=graph, outputs=tuple(doc["outputs"]),
                terms=tuple(tuple(step) for step in doc["terms"]),
                checks=tuple(BarrierCheck(int(c[0]), str(c[1]), int(c[2])) for c in doc["checks"]),
                state_vars=tuple(doc["state_vars"]), eso_vars=tuple(doc["eso_vars"]),
                param_vars=tuple(doc["param_vars"]), derive_s=time.perf_counter() - start,
                from_cache=True,
            )
        except (OSError, ValueError, KeyError, TypeError, IndexError):
            pass  # a stale or damaged cache entry is re-derived and overwritten below
    result = derive(plant, bank, law, progress)
    if use_cache:
        doc = {
            "graph": result.graph.to_json(),
            "outputs": list(result.outputs),
            "terms": [list(step) for step in result.terms],
            "checks": [[c.node, c.limit, c.index] for c in result.checks],
            "state_vars": list(result.state_vars),
            "eso_vars": list(result.eso_vars),
            "param_vars": list(result.param_vars),
        }
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(f".{os.getpid()}.tmp")
            tmp.write_text(json.dumps(doc), encoding="utf-8")
            tmp.replace(path)
        except OSError:
            pass  # a read-only cache costs start-up time only
    return result


# ------------------------------------------------------------------------------------
# Runtime objects
# ------------------------------------------------------------------------------------
def _barriers(cfg: Config, blf: bool) -> tuple[tuple[float, ...] | None, tuple[float, ...] | None]:
    return (cfg.sccdc.L, cfg.sccdc.b) if blf else (None, None)


class BacksteppingLaw:
    """A derived law bound to parameter values: ``compute(t, x, q) -> (u, z.., alpha.., du/dxn)``."""

    def __init__(self, cfg: Config, derivation: Derivation, progress: DeriveProgress | None = None) -> None:
        spec = LAW_SPECS[derivation.law]
        self.name: LawName = derivation.law
        self.n = derivation.n
        self.derivation = derivation
        self.layout = Layout(derivation.n, derivation.n - 1, True)
        self.uses_disturbance_estimate = spec.disturbance
        start = time.perf_counter()
        if progress is not None:
            progress(f"compiling the law ({derivation.node_count()} nodes, {cfg.controller.backend} backend)", 0.0)
        self.fn = derivation.compile(cfg.controller.backend)
        if progress is not None:
            progress("law compiled", time.perf_counter() - start)
        self._blf = spec.blf
        self.params = self.param_vector(cfg)
        self.barriers, self.blf_weights = _barriers(cfg, spec.blf)
        self._terms_fn: Callable[..., tuple[float, ...]] | None = None
        self._du_fn: Callable[..., tuple[float, ...]] | None = None
        self._z_fns: dict[int, Callable[..., tuple[float, ...]]] = {}

    def param_vector(self, cfg: Config) -> tuple[float, ...]:
        return tuple(src.value(cfg.params) for src in self.derivation.sources)

    def reset(self) -> None:
        """Backstepping laws are static; nothing to reset."""

    def compute(self, t_s: float, x: Sequence[float], q: Sequence[float]) -> tuple[float, ...]:
        return self.fn((t_s,), x, q, self.params)

    def advance(self, t_s: float, x: Sequence[float], dt_s: float) -> None:
        """Static law: no internal state to advance."""

    def propose(self, cfg: Config) -> GainUpdate:
        barriers, weights = _barriers(cfg, self._blf)
        return GainUpdate(self.name, self.param_vector(cfg), barriers, weights)

    def trial(self, update: GainUpdate, t_s: float, x: Sequence[float], q: Sequence[float]) -> tuple[float, ...]:
        return self.fn((t_s,), x, q, update.params)

    def apply(self, update: GainUpdate) -> None:
        self.params, self.barriers, self.blf_weights = update.params, update.barriers, update.blf_weights

    def error(self, i: int, params: Sequence[float], t_s: float, x: Sequence[float], q: Sequence[float]) -> float:
        """``z_i`` with the parameter vector ``params``, its barriers not checked (see compile_error)."""
        fn = self._z_fns.get(i)
        if fn is None:
            fn = self._z_fns[i] = self.derivation.compile_error(i)
        return fn((t_s,), x, q, tuple(params))[0]

    def terms(self, t_s: float, x: Sequence[float], q: Sequence[float]) -> list[dict[str, float]] | None:
        """Every ``alpha_i`` (``alpha_n = u``) broken into :data:`U_TERMS` at one sample."""
        if self._terms_fn is None:
            self._terms_fn = self.derivation.compile_terms()
        out = self._terms_fn((t_s,), x, q, self.params)
        m = len(U_TERMS)
        return [dict(zip(U_TERMS, out[i * m:(i + 1) * m], strict=True)) for i in range(self.n)]

    def du_dxn_terms(self, t_s: float, x: Sequence[float], q: Sequence[float]) -> dict[str, float] | None:
        """``du/dx_n`` broken into the terms of ``u`` (exact derivatives of each)."""
        if self._du_fn is None:
            d = self.derivation
            g = d.graph
            xn = g.var(symbols.state(d.n))
            self._du_fn = compile_function(g, [g.diff(t, xn) for t in d.terms[-1]], d.arg_groups, name="du_terms")
        return dict(zip(U_TERMS, self._du_fn((t_s,), x, q, self.params), strict=True))


class PiLaw:
    """PI on ``e = x1d - x1``: ``u = kp e + ki I``, ``I_{k+1} = I_k + e_k dt`` (rectangular)."""

    def __init__(self, cfg: Config, x1d: Callable[[float], float]) -> None:
        self.name: LawName = "pi"
        self.n = cfg.n
        self.layout = Layout(1, 0, False)
        self.kp, self.ki = cfg.pi.kp, cfg.pi.ki
        self.x1d = x1d
        self.barriers: tuple[float, ...] | None = None
        self.blf_weights: tuple[float, ...] | None = None
        self.uses_disturbance_estimate = False
        self.integral = 0.0

    def reset(self) -> None:
        self.integral = 0.0

    def compute(self, t_s: float, x: Sequence[float], q: Sequence[float]) -> tuple[float, ...]:
        e = self.x1d(t_s) - x[0]
        return (self.kp * e + self.ki * self.integral, -e)

    def advance(self, t_s: float, x: Sequence[float], dt_s: float) -> None:
        self.integral += (self.x1d(t_s) - x[0]) * dt_s

    def propose(self, cfg: Config) -> GainUpdate:
        return GainUpdate("pi", (cfg.pi.kp, cfg.pi.ki), None, None)

    def trial(self, update: GainUpdate, t_s: float, x: Sequence[float], q: Sequence[float]) -> tuple[float, ...]:
        e = self.x1d(t_s) - x[0]
        kp, ki = update.params
        return (kp * e + ki * self.integral, -e)

    def apply(self, update: GainUpdate) -> None:
        self.kp, self.ki = update.params

    def terms(self, t_s: float, x: Sequence[float], q: Sequence[float]) -> list[dict[str, float]] | None:
        return None

    def du_dxn_terms(self, t_s: float, x: Sequence[float], q: Sequence[float]) -> dict[str, float] | None:
        return None


@dataclass(frozen=True)
class LawSpec:
    """A law of the registry: for backstepping laws the switches of the generator."""

    name: LawName
    description: str
    blf: bool = False
    disturbance: bool = False
    model: bool = False
    backstepping: bool = True

    def check_gains(self, cfg: Config) -> None:
        """Refuse a configuration whose gains cannot be this law's (names the parameter)."""
        if self.name == "pi" and cfg.pi.kp == 0.0 and cfg.pi.ki == 0.0:
            raise ConfigError("pi.kp and pi.ki are both 0: this example configures no PI controller")


LAW_SPECS: dict[LawName, LawSpec] = {
    "sccdc": LawSpec("sccdc", "barrier Lyapunov backstepping with ESO disturbance compensation (this paper)",
                     blf=True, disturbance=True, model=True),
    "fnrcdc": LawSpec("fnrcdc", "backstepping with ESO disturbance compensation, no barriers",
                      disturbance=True, model=True),
    "flc": LawSpec("flc", "feedback linearization: model compensation only", model=True),
    "rfc": LawSpec("rfc", "linear robust feedback alpha_i = -k_i z_i"),
    "pi": LawSpec("pi", "PI on the tracking error", backstepping=False),
}


def make_controller(cfg: Config, plant: PlantModel, bank: EsoBank, law: LawName,
                    use_cache: bool = True, progress: DeriveProgress | None = None) -> Law:
    """The controller ``law`` for ``cfg``, deriving (or loading) it as needed."""
    spec = LAW_SPECS.get(law)
    if spec is None:
        raise ConfigError(f"unknown controller {law!r}; expected one of {', '.join(LAW_SPECS)}")
    if not spec.backstepping:
        fn = compile_function(plant.graph, [plant.x1d], ((symbols.TIME,), plant.constant_vars), name="x1d")
        consts = tuple(cfg.plant.constants[c] for c in plant.constant_names)

        def x1d(t_s: float) -> float:
            return float(fn((t_s,), consts)[0])

        return PiLaw(cfg, x1d)
    return BacksteppingLaw(cfg, derive_cached(cfg, plant, bank, law, use_cache, progress), progress)
