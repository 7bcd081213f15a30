"""The derived law against implementations that share none of its code.

Examples 1 and 2: ``alpha_i`` and ``u`` written out by hand from eqs. (10), (14), (15), (21)
(and (34)-(36) for Example 2's observers, with the general terms docs/paper-notes.md
derives), every partial derivative worked out on paper. The order-3 chain: the same
equations evaluated with a small second-order forward-mode jet defined here, so the
derivatives come from an independent differentiation. Each compares with the derived law
(``core/expr.py``'s graph, its exact derivatives, the generated code) at 60 random points
inside the barriers, to ``rtol = 1e-10``. None reads a golden bag: a wrong term in
``core/laws.py`` fails here, not only in a replay.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from sccdc_controller.core import config as cfgmod
from sccdc_controller.core.simulate import Loop, build_loop
from sccdc_controller.examples import chain_params, make_config

from conftest import EXAMPLES

POINTS = 60
RTOL = 1e-10


def _law_out(loop: Loop, t: float, x: tuple[float, ...], q: tuple[float, ...]) -> tuple[float, list[float]]:
    """``u`` and ``alpha_1..alpha_{n-1}`` of the derived law."""
    out = loop.law.compute(t, x, q)
    n = loop.plant.n
    return out[0], list(out[1 + n:1 + n + n - 1])


# ------------------------------------------------------------------------------------
# Example 1 by hand
# ------------------------------------------------------------------------------------
def example1_reference(p: dict[str, float], t: float, x: tuple[float, float],
                       q: tuple[float, float, float, float]) -> tuple[float, float]:
    """``(alpha1, u)`` of Example 1 (n = 2, eq. (4) observers on both channels).

    Plant (28): x1' = x2 + a x1^2 + d1, x2' = (1 + x1^2) u + a x1 x2 - c x1 + d2;
    q = (xh1, xe1, xh2, xe2); x1d = 0.5 sin t.
    """
    a, c = p["a"], p["c"]
    k1, k2, b1, b2, L1, L2, w1, w2, l2 = (p[k] for k in ("k1", "k2", "b1", "b2", "L1", "L2", "w1", "w2", "l2"))
    x1, x2 = x
    xh1, xe1, _xh2, xe2 = q
    r, r1, r2 = 0.5 * math.sin(t), 0.5 * math.cos(t), -0.5 * math.sin(t)  # x1d and its derivatives
    z1 = x1 - r
    D1 = L1 * L1 - z1 * z1
    # eq. (10), mu1 = 1
    alpha1 = -a * x1 * x1 - xe1 + r1 - k1 * z1 - b1 * w1**2 * z1 / (2 * D1)
    # d/dz1 of k1 z1 + b1 w1^2 z1 / (2 D1)
    f1 = k1 + 0.5 * b1 * w1**2 * (L1 * L1 + z1 * z1) / D1**2
    da_dx1 = -2 * a * x1 - f1
    da_dt = r2 + f1 * r1
    # eq. (15): along x1' = x2 + a x1^2 + xe1 and the observer's xe1' = l2 w1^2 (x1 - xh1)
    alpha1_dot_c = da_dt + da_dx1 * (x2 + a * x1 * x1 + xe1) + (-1.0) * l2 * w1**2 * (x1 - xh1)
    z2 = x2 - alpha1
    D2 = L2 * L2 - z2 * z2
    mu2 = 1 + x1 * x1
    G2 = a * x1 * x2 - c * x1
    # eq. (21): u
    num = (-G2 - xe2 + alpha1_dot_c - k2 * z2 - b2 * w2**2 * z2 / (2 * D2)
           - 1.0 * b1 * z1 * D2 / (b2 * D1) - b2 * (w1 * da_dx1) ** 2 * z2 / (2 * D2))
    return alpha1, num / mu2


def _example1_params(cfg: cfgmod.Config) -> dict[str, float]:
    s = cfg.sccdc
    return {"a": cfg.plant.constants["a"], "c": cfg.plant.constants["c"], "k1": s.k[0], "k2": s.k[1], "b1": s.b[0],
            "b2": s.b[1], "L1": s.L[0], "L2": s.L[1], "w1": cfg.eso.omega[0], "w2": cfg.eso.omega[1],
            "l2": cfg.eso.l[1]}


@pytest.mark.parametrize("gains", [
    [],  # the shipped gains
    ["sccdc.b=[0.02,0.3]", "sccdc.k=[7,11]", "eso.omega=[30,40]", "sccdc.L=[0.5,90]"],  # every BLF term sizeable
])
def test_example1_law_equals_eqs_10_14_15_21_written_by_hand(gains: list[str]) -> None:
    cfg = cfgmod.load(EXAMPLES / "example1.yaml", gains)
    loop = build_loop(cfg, "sccdc", use_cache=False)
    p = _example1_params(cfg)
    rng = np.random.default_rng(1)
    for _ in range(POINTS):
        t = float(rng.uniform(0, 10))
        q = (float(rng.uniform(-0.5, 0.5)), float(rng.uniform(-30, 30)), float(rng.uniform(-30, 30)),
             float(rng.uniform(-50, 50)))
        x1 = 0.5 * math.sin(t) + float(rng.uniform(-0.9, 0.9)) * p["L1"]
        alpha1, _ = example1_reference(p, t, (x1, 0.0), q)
        x = (x1, alpha1 + float(rng.uniform(-0.9, 0.9)) * p["L2"])
        want_alpha1, want_u = example1_reference(p, t, x, q)
        u, alphas = _law_out(loop, t, x, q)
        np.testing.assert_allclose(alphas, [want_alpha1], rtol=RTOL)
        np.testing.assert_allclose(u, want_u, rtol=RTOL)


# ------------------------------------------------------------------------------------
# Example 2's structure by hand
# ------------------------------------------------------------------------------------
def example2_reference(p: dict[str, float], t: float, x: tuple[float, float, float],
                       q: tuple[float, ...]) -> tuple[float, float, float]:
    """``(alpha1, alpha2, u)`` of Example 2 (n = 3; no observer on channel 1, eq. (34) on 2, eq. (4) on 3).

    Plant (33) with constants m, b, K_i, K_u, L, R, K_R; x1d = A sin(pi t); q = (xh1, xh2, xe2, xh3, xe3).
    Scale powers: channel 2's observer is position-only, xe~ = omega^2 eps, so its damping
    terms carry omega2^4 (eq. (36)); channel 3's carry omega3^2.
    """
    m, b, Ki, Ku, Lm, R, KR = (p[k] for k in ("m", "b", "K_i", "K_u", "Lm", "R", "K_R"))
    k1, k2, k3, b1, b2, b3, L1, L2, L3, w2, w3, lp3 = (p[k] for k in ("k1", "k2", "k3", "b1", "b2", "b3", "L1", "L2",
                                                                      "L3", "w2", "w3", "lp3"))
    x1, x2, x3 = x
    xh1, _xh2, xe2, _xh3, xe3 = q
    A, w = p["A"], math.pi
    r, r1, r2, r3 = A * math.sin(w * t), A * w * math.cos(w * t), -A * w * w * math.sin(w * t), \
        -A * w**3 * math.cos(w * t)
    z1 = x1 - r
    D1 = L1 * L1 - z1 * z1
    # step 1: no observer on channel 1, so no xe and no BLF damping: eq. (36)'s alpha1
    alpha1 = r1 - k1 * z1
    alpha1_dot_c = r2 + k1 * r1 - k1 * x2  # d/dt, d/dx1 = -k1 along x1' = x2
    z2 = x2 - alpha1  # = x2 - r1 + k1 z1
    D2 = L2 * L2 - z2 * z2
    M = m / Ki  # 1 / mu2
    s2sq = w2**4
    gp = k2 + 0.5 * b2 * s2sq * (L2 * L2 + z2 * z2) / D2**2  # d/dz2 of k2 z2 + b2 s2^2 z2 / (2 D2)
    dC_dz1 = (b1 / b2) * D2 * (L1 * L1 + z1 * z1) / D1**2  # C = b1 z1 D2 / (b2 D1)
    dC_dz2 = (b1 / b2) * (z1 / D1) * (-2 * z2)
    N = ((b / m) * x2 - xe2 + alpha1_dot_c - k2 * z2 - b2 * s2sq * z2 / (2 * D2) - b1 * z1 * D2 / (b2 * D1))
    alpha2 = M * N
    dz2_dt = -r2 - k1 * r1
    dN_dx1 = -gp * k1 - (dC_dz1 + dC_dz2 * k1)
    dN_dx2 = b / m - k1 - gp - dC_dz2
    dN_dt = r3 + k1 * r2 - gp * dz2_dt - (dC_dz1 * (-r1) + dC_dz2 * dz2_dt)
    # eq. (15): along x1' = x2, x2' = mu2 x3 + G2 + xe2, and the observer's xe2' = lp3 w2^3 (x1 - xh1)
    mu2, G2 = Ki / m, -(b / m) * x2
    alpha2_dot_c = M * (dN_dt + dN_dx1 * x2 + dN_dx2 * (mu2 * x3 + G2 + xe2) + (-1.0) * lp3 * w2**3 * (x1 - xh1))
    da2_dx2 = M * dN_dx2
    z3 = x3 - alpha2
    D3 = L3 * L3 - z3 * z3
    G3 = -(R / Lm) * x3 - (KR / Lm) * x2
    num = (-G3 - xe3 + alpha2_dot_c - k3 * z3 - b3 * w3**2 * z3 / (2 * D3) - mu2 * b2 * z2 * D3 / (b3 * D2)
           - b3 * (s2sq * da2_dx2**2) * z3 / (2 * D3))
    return alpha1, alpha2, num / (Ku / Lm)


@pytest.mark.parametrize("gains", [
    [],
    ["sccdc.b=[0.001,0.0002,0.003]", "eso.omega=[0,20,30]", "sccdc.L=[0.5,9,9]", "sccdc.k=[3,4,5]"],
])
def test_example2_law_equals_eqs_34_to_36_with_the_general_terms_by_hand(gains: list[str]) -> None:
    cfg = cfgmod.load(EXAMPLES / "example2.yaml", gains)
    loop = build_loop(cfg, "sccdc", use_cache=False)
    c, s = cfg.plant.constants, cfg.sccdc
    p = {"m": c["m"], "b": c["b"], "K_i": c["K_i"], "K_u": c["K_u"], "Lm": c["L"], "R": c["R"], "K_R": c["K_R"],
         "k1": s.k[0], "k2": s.k[1], "k3": s.k[2], "b1": s.b[0], "b2": s.b[1], "b3": s.b[2], "L1": s.L[0],
         "L2": s.L[1], "L3": s.L[2], "w2": cfg.eso.omega[1], "w3": cfg.eso.omega[2], "lp3": cfg.eso.l_position[2],
         "A": 0.5}
    rng = np.random.default_rng(2)
    for _ in range(POINTS):
        t = float(rng.uniform(0, 10))
        q = tuple(float(v) for v in rng.uniform(-1, 1, 5))
        x1 = 0.5 * math.sin(math.pi * t) + float(rng.uniform(-0.9, 0.9)) * p["L1"]
        a1, _, _ = example2_reference(p, t, (x1, 0.0, 0.0), q)
        x2 = a1 + float(rng.uniform(-0.9, 0.9)) * p["L2"]
        _, a2, _ = example2_reference(p, t, (x1, x2, 0.0), q)
        x = (x1, x2, a2 + float(rng.uniform(-0.9, 0.9)) * p["L3"])
        want = example2_reference(p, t, x, q)
        u, alphas = _law_out(loop, t, x, q)
        np.testing.assert_allclose(alphas, want[:2], rtol=RTOL)
        np.testing.assert_allclose(u, want[2], rtol=RTOL)


# ------------------------------------------------------------------------------------
# a chain of order 3, differentiated by a jet of our own
# ------------------------------------------------------------------------------------
@dataclass
class J:
    """A value with its gradient and Hessian over the variables (second-order forward mode)."""

    v: float
    g: np.ndarray
    h: np.ndarray

    @staticmethod
    def const(v: float, n: int) -> J:
        return J(v, np.zeros(n), np.zeros((n, n)))

    def _lift(self, o: J | float) -> J:
        return o if isinstance(o, J) else J.const(float(o), len(self.g))

    def __add__(self, o: J | float) -> J:
        o = self._lift(o)
        return J(self.v + o.v, self.g + o.g, self.h + o.h)

    __radd__ = __add__

    def __neg__(self) -> J:
        return J(-self.v, -self.g, -self.h)

    def __sub__(self, o: J | float) -> J:
        return self + (-self._lift(o))

    def __rsub__(self, o: float) -> J:
        return self._lift(o) - self

    def __mul__(self, o: J | float) -> J:
        o = self._lift(o)
        return J(self.v * o.v, self.g * o.v + self.v * o.g,
                 self.h * o.v + o.h * self.v + np.outer(self.g, o.g) + np.outer(o.g, self.g))

    __rmul__ = __mul__

    def fn(self, f: float, f1: float, f2: float) -> J:
        return J(f, f1 * self.g, f1 * self.h + f2 * np.outer(self.g, self.g))

    def __truediv__(self, o: J | float) -> J:
        o = self._lift(o)
        return self * o.fn(1 / o.v, -1 / o.v**2, 2 / o.v**3)

    def __rtruediv__(self, o: float) -> J:
        return self._lift(o) / self

    def d(self, i: int) -> J:
        """The partial derivative along variable ``i`` as a first-order jet."""
        return J(float(self.g[i]), self.h[i].copy(), np.zeros_like(self.h))


def sin(a: J) -> J:
    return a.fn(math.sin(a.v), math.cos(a.v), -math.sin(a.v))


def cos(a: J) -> J:
    return a.fn(math.cos(a.v), -math.sin(a.v), -math.cos(a.v))


def chain3_reference(p: dict[str, float], t: float, x: tuple[float, ...], q: tuple[float, ...]) -> list[float]:
    """``[alpha1, alpha2, u]`` of the chain x_i' = x_{i+1} + 0.1 sin x_i (mu3 = 1 + 0.2 cos x1), eso2 everywhere.

    Variables (t, x1, x2, x3, xh1, xe1, xh2, xe2, xh3, xe3); eqs. (10), (14), (15), (21) with
    the derivatives of this module's jet.
    """
    nv = 10
    var = [J(val, np.eye(nv)[i], np.zeros((nv, nv))) for i, val in enumerate((t, *x, *q))]
    T, X, Q = var[0], var[1:4], var[4:]
    xh = [Q[0], Q[2], Q[4]]
    xe = [Q[1], Q[3], Q[5]]
    k, b, L, w, l1, l2 = p["k"], p["b"], p["L"], p["w"], p["l1"], p["l2"]
    mu = [1.0, 1.0, 1 + 0.2 * cos(X[0])]
    G = [0.1 * sin(X[0]), 0.1 * sin(X[1]), 0.1 * sin(X[2])]
    x1d = 0.2 * sin(T)
    x1d_dot = 0.2 * cos(T)
    # the observers' dynamics (eq. (4)) for the partials along q
    xh_dot = [X[i + 1] + G[i] + xe[i] + l1 * w[i] * (X[i] - xh[i]) for i in range(2)]
    xe_dot = [l2 * w[i] ** 2 * (X[i] - xh[i]) for i in range(2)]
    z = [X[0] - x1d]
    D = [L[0] ** 2 - z[0] * z[0]]
    alphas: list[J] = []
    alpha_dot = x1d_dot
    for i in range(3):
        if i:
            z.append(X[i] - alphas[-1])
            D.append(L[i] ** 2 - z[i] * z[i])
        num = (-G[i] - xe[i] + alpha_dot - k[i] * z[i] - b[i] * w[i] ** 2 * z[i] / (2 * D[i]))
        if i:
            num = num - mu[i - 1] * b[i - 1] * z[i - 1] * D[i] / (b[i] * D[i - 1])
            prev = alphas[-1]
            damping = sum((w[kk] ** 2 * prev.d(1 + kk) * prev.d(1 + kk) for kk in range(i)), J.const(0.0, nv))
            num = num - b[i] * damping * z[i] / (2 * D[i])
        alpha = num / mu[i]
        alphas.append(alpha)
        if i < 2:
            # eq. (15): d alpha_i/dt along the modelled x_k' and the exact observer dynamics
            dot = alpha.d(0)
            for kk in range(i + 1):
                dot = dot + alpha.d(1 + kk) * (mu[kk] * X[kk + 1] + G[kk] + xe[kk])
            for kk in range(2):
                dot = dot + alpha.d(4 + 2 * kk) * xh_dot[kk] + alpha.d(5 + 2 * kk) * xe_dot[kk]
            alpha_dot = dot
    return [a.v for a in alphas]


def test_order3_chain_law_equals_the_equations_differentiated_independently() -> None:
    cfg = make_config(chain_params(3, **{"sccdc.b": [0.02, 0.05, 0.08], "eso.omega": [6.0, 7.0, 8.0]}))
    loop = build_loop(cfg, "sccdc", use_cache=False)
    p = {"k": cfg.sccdc.k, "b": cfg.sccdc.b, "L": cfg.sccdc.L, "w": cfg.eso.omega, "l1": cfg.eso.l[0],
         "l2": cfg.eso.l[1]}
    rng = np.random.default_rng(3)
    checked = 0
    while checked < POINTS:
        t = float(rng.uniform(0, 4))
        q = tuple(float(v) for v in rng.uniform(-0.3, 0.3, 6))
        x = [0.2 * math.sin(t) + float(rng.uniform(-0.9, 0.9)) * p["L"][0], 0.0, 0.0]
        x[1] = chain3_reference(p, t, tuple(x), q)[0] + float(rng.uniform(-0.9, 0.9)) * p["L"][1]
        x[2] = chain3_reference(p, t, tuple(x), q)[1] + float(rng.uniform(-0.9, 0.9)) * p["L"][2]
        want = chain3_reference(p, t, tuple(x), q)
        u, alphas = _law_out(loop, t, tuple(x), q)
        np.testing.assert_allclose([*alphas, u], want, rtol=RTOL)
        checked += 1
