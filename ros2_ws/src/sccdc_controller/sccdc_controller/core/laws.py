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
from typing import Any

from .config import LAWS, Config
from .eso import EsoBank
from .expr import BarrierCheck, Graph, compile_function
from .model import PlantModel

#: law -> (barrier Lyapunov terms, disturbance compensation, model compensation)
BACKSTEPPING: dict[str, tuple[bool, bool, bool]] = {
    "sccdc": (True, True, True),
    "fnrcdc": (False, True, True),
    "flc": (False, False, True),
    "rfc": (False, False, False),
}
_DERIVATION_VERSION = 3


@dataclass(frozen=True)
class Derivation:
    """A derived backstepping law: graph, outputs and the variable layout of its function.

    Outputs are ``(u, z_1..z_n, alpha_1..alpha_{n-1}, du/dx_n)``.
    """

    law: str
    n: int
    graph: Graph
    outputs: tuple[int, ...]
    checks: tuple[BarrierCheck, ...]
    state_vars: tuple[str, ...]
    eso_vars: tuple[str, ...]
    param_vars: tuple[str, ...]
    derive_s: float
    from_cache: bool

    @property
    def arg_groups(self) -> tuple[tuple[str, ...], ...]:
        return (("t",), self.state_vars, self.eso_vars, self.param_vars)

    def compile(self, backend: str = "python") -> Callable[..., tuple[float, ...]]:
        """The law as a function; ``native``: the same program compiled as C (:mod:`.native`)."""
        if backend == "native":
            from .native import compile_native

            return compile_native(self.graph, self.outputs, self.arg_groups, name=f"{self.law}_law",
                                  checks=self.checks)
        return compile_function(self.graph, self.outputs, self.arg_groups, name=f"{self.law}_law",
                                checks=self.checks)

    def node_count(self) -> int:
        return self.graph.count(self.outputs)


def derive(plant: PlantModel, bank: EsoBank, law: str) -> Derivation:
    """Build ``u`` of ``law`` symbolically (no cache)."""
    blf, dc, mc = BACKSTEPPING[law]
    start = time.perf_counter()
    g = plant.graph
    n = plant.n
    t = g.var("t")
    x = [plant.x(i) for i in range(1, n + 1)]
    qdot = bank.derivative_nodes()
    two = g.const(2.0)

    def xe_hat(i: int) -> int:
        return g.var(f"xe{i}") if dc and bank.channel(i) is not None else g.zero

    def s_sq(i: int) -> int | None:
        ch = bank.channel(i)
        if ch is None:
            return None
        return g.powc(g.var(f"w{i}"), 2.0 * ch.scale_power)

    def k(i: int) -> int:
        return g.var(f"k{i}")

    z: list[int] = [g.sub(x[0], plant.x1d)]
    D: list[int] = []
    alphas: list[int] = []
    alpha_dot_c: int = g.diff(plant.x1d, t)
    checks: list[BarrierCheck] = []
    for i in range(1, n + 1):
        if i > 1:
            z.append(g.sub(x[i - 1], alphas[-1]))
        zi = z[-1]
        if blf:
            checks.append(BarrierCheck(zi, f"L{i}", i))
            Li = g.var(f"L{i}")
            D.append(g.sub(g.mul(Li, Li), g.mul(zi, zi)))
        if mc:
            terms = [g.neg(plant.G[i - 1]), g.neg(xe_hat(i)), alpha_dot_c, g.neg(g.mul(k(i), zi))]
        else:
            terms = [g.neg(g.mul(k(i), zi))]
        if blf:
            bi = g.var(f"b{i}")
            two_D = g.mul(two, D[-1])
            own = s_sq(i)
            if own is not None:
                terms.append(g.neg(g.div(g.mul(g.mul(bi, own), zi), two_D)))
            if i > 1:
                b_prev = g.var(f"b{i - 1}")
                coupling = g.div(g.mul(g.mul(g.mul(plant.mu[i - 2], b_prev), z[-2]), D[-1]),
                                 g.mul(bi, D[-2]))
                terms.append(g.neg(coupling))
                damping = []
                for kk in range(1, i):
                    sk = s_sq(kk)
                    if sk is not None:
                        d = g.diff(alphas[-1], x[kk - 1])
                        damping.append(g.mul(sk, g.mul(d, d)))
                if damping:
                    terms.append(g.neg(g.div(g.mul(g.mul(bi, g.sum(damping)), zi), two_D)))
        num = g.sum(terms)
        alpha = g.div(num, plant.mu[i - 1]) if mc else num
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
    u = alphas[-1]
    outputs = (u, *z, *alphas[:-1], g.diff(u, x[-1]))
    known = {"t", *plant.state_vars, *bank.state_names}
    params = tuple(sorted(g.free_vars(outputs) - known))
    return Derivation(
        law=law, n=n, graph=g, outputs=outputs, checks=tuple(checks),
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


def structure_key(cfg: Config, bank: EsoBank, law: str) -> str:
    """Hash of everything the symbolic law depends on (not gains or constant values)."""
    doc = {
        "v": _DERIVATION_VERSION,
        "law": law,
        "n": cfg.n,
        "mu": list(cfg["plant.mu"]),
        "G": list(cfg["plant.G"]),
        "x1d": cfg["reference.x1d"],
        "eso": [(c.index, c.kind) for c in bank.channels],
        "constants": sorted(cfg.constants),
    }
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:32]


def derive_cached(cfg: Config, plant: PlantModel, bank: EsoBank, law: str,
                  use_cache: bool = True) -> Derivation:
    """:func:`derive`, loading and storing the result in :func:`cache_dir`."""
    path = cache_dir() / f"{law}-{structure_key(cfg, bank, law)}.json"
    if use_cache and path.is_file():
        start = time.perf_counter()
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
            graph = Graph.from_json(doc["graph"])
            return Derivation(
                law=law, n=cfg.n, graph=graph, outputs=tuple(doc["outputs"]),
                checks=tuple(BarrierCheck(int(c[0]), str(c[1]), int(c[2])) for c in doc["checks"]),
                state_vars=tuple(doc["state_vars"]), eso_vars=tuple(doc["eso_vars"]),
                param_vars=tuple(doc["param_vars"]), derive_s=time.perf_counter() - start,
                from_cache=True,
            )
        except (OSError, ValueError, KeyError, TypeError, IndexError):
            pass  # a stale or damaged cache entry is re-derived and overwritten below
    result = derive(plant, bank, law)
    if use_cache:
        doc = {
            "graph": result.graph.to_json(),
            "outputs": list(result.outputs),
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
def param_value(cfg: Config, law: str, name: str) -> float:
    """Value of generated-code parameter ``name`` (``k2``, ``L1``, ``w1``, ``c_m`` ...)."""
    if name.startswith("c_"):
        return cfg.constants[name[2:]]
    if name.startswith("lp"):
        return float(cfg["eso.l_position"][int(name[2:]) - 1])
    if name in ("l1", "l2"):
        return float(cfg["eso.l"][int(name[1:]) - 1])
    if name.startswith("w"):
        return float(cfg["eso.omega"][int(name[1:]) - 1])
    prefix, idx = name[0], int(name[1:]) - 1
    key = {"k": f"{law}.k", "b": "sccdc.b", "L": "sccdc.L"}[prefix]
    return float(cfg[key][idx])


class BacksteppingController:
    """A derived law bound to parameter values: ``compute(t, x, q) -> (u, z.., alpha.., du/dxn)``."""

    def __init__(self, cfg: Config, derivation: Derivation) -> None:
        self.name = derivation.law
        self.n = derivation.n
        self.derivation = derivation
        self.fn = derivation.compile(str(cfg["controller.backend"]))
        self.params = self.param_vector(cfg)
        self.barriers: tuple[float, ...] | None = (
            tuple(float(v) for v in cfg["sccdc.L"]) if derivation.law == "sccdc" else None
        )
        self.b: tuple[float, ...] | None = (
            tuple(float(v) for v in cfg["sccdc.b"]) if derivation.law == "sccdc" else None
        )

    def param_vector(self, cfg: Config) -> tuple[float, ...]:
        return tuple(param_value(cfg, self.name, p) for p in self.derivation.param_vars)

    def reset(self) -> None:
        """Backstepping laws are static; nothing to reset."""

    def compute(self, t_s: float, x: Sequence[float], q: Sequence[float]) -> tuple[float, ...]:
        return self.fn((t_s,), x, q, self.params)

    def advance(self, t_s: float, x: Sequence[float], dt_s: float) -> None:
        """Static law: no internal state to advance."""


class PiController:
    """PI on ``e = x1d - x1``: ``u = kp e + ki I``, ``I_{k+1} = I_k + e_k dt`` (rectangular)."""

    def __init__(self, cfg: Config, x1d: Callable[[float], float]) -> None:
        self.name = "pi"
        self.n = cfg.n
        self.kp = float(cfg["pi.kp"])
        self.ki = float(cfg["pi.ki"])
        self.x1d = x1d
        self.barriers = None
        self.b = None
        self.integral = 0.0

    def reset(self) -> None:
        self.integral = 0.0

    def compute(self, t_s: float, x: Sequence[float], q: Sequence[float]) -> tuple[float, ...]:
        e = self.x1d(t_s) - x[0]
        return (self.kp * e + self.ki * self.integral, -e)

    def advance(self, t_s: float, x: Sequence[float], dt_s: float) -> None:
        self.integral += (self.x1d(t_s) - x[0]) * dt_s


Controller = BacksteppingController | PiController


def make_controller(cfg: Config, plant: PlantModel, bank: EsoBank, law: str,
                    use_cache: bool = True) -> Controller:
    """The controller ``law`` for ``cfg``, deriving (or loading) it as needed."""
    if law not in LAWS:
        raise ValueError(f"unknown controller {law!r}; expected one of {', '.join(LAWS)}")
    if law == "pi":
        fn = compile_function(plant.graph, [plant.x1d], (("t",), plant.constant_vars), name="x1d")
        consts = tuple(cfg.constants[c] for c in plant.constant_names)

        def x1d(t_s: float) -> float:
            return float(fn((t_s,), consts)[0])

        return PiController(cfg, x1d)
    return BacksteppingController(cfg, derive_cached(cfg, plant, bank, law, use_cache))


def describe(ctrl: Controller) -> dict[str, Any]:
    if isinstance(ctrl, BacksteppingController):
        d = ctrl.derivation
        return {"law": d.law, "nodes": d.node_count(), "derive_s": d.derive_s, "cached": d.from_cache}
    return {"law": "pi"}
