"""Extended state observers, eq. (4), and the position-only observer of eq. (34).

Per channel ``i`` (1-based) an observer is one of

``eso2`` (eq. 4), states ``(xh_i, xe_i)``::

    xh_i' = f0_i + xe_i + l1 omega_i (x_i - xh_i)
    xe_i' = l2 omega_i^2 (x_i - xh_i)

``eso3`` (eq. 34, generalised; needs channel ``i-1`` without observer and a constant
``mu_{i-1}``), states ``(xh_{i-1}, xh_i, xe_i)``, driven by ``x_{i-1}`` only::

    e = x_{i-1} - xh_{i-1}
    xh_{i-1}' = mu_{i-1} xh_i + G_{i-1} + l1 omega_i e
    xh_i'     = f0_i + xe_i + l2 omega_i^2 e
    xe_i'     = l3 omega_i^3 e

``none``: no observer; the channel's disturbance estimate is 0.

Here ``f0_i = mu_i x_{i+1} + G_i`` (``mu_n u + G_n``) is the modelled drift evaluated at
the measured state, as the paper does (eq. 34 keeps ``-(b/m) x2`` in the velocity row).

**Discretization.** Between samples the observer is a linear time-invariant system
driven by ``w = (measured state, modelled drift)``. We discretize it *exactly* for ``w``
varying linearly between two consecutive samples (first-order hold), with the input
``u`` inside the drift held, as the plant really holds it::

    q_{k+1} = Phi q_k + Gamma0 w_k + Gamma1 (w_{k+1} - w_k),
    w_k = w(x_k, u_k),  w_{k+1} = w(x_{k+1}, u_k)

(:func:`.linalg.foh_discretize`). The update runs when ``x_{k+1}`` is measured, so it is
causal, and ``q_{k+1}`` is the estimate for the controller's ``u_{k+1}``. It is evaluated
in two halves (:meth:`EsoBank.compile_split`): what sample ``k`` alone decides, and what
``u_k`` and ``x_{k+1}`` add; the ESO node publishes the first with its estimate, and the
controller can finish ``q_{k+1}`` on its own. A zero-order
hold of the measurement would delay it by half a period, and the observer's
``l omega^p`` gains amplify that lag into the estimates (with eq. (34) at
``omega = 150 rad/s`` and ``dt = 1e-4 s``, into a 1.4e-2 tracking error of FNRCDC); the
first-order hold removes it to second order. The discrete observer is stable for every
``omega_i dt`` (``Phi = exp(A dt)`` of a Hurwitz ``A``); what a large ``omega_i dt``
costs is accuracy, which :mod:`.feasibility` reports.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from . import symbols
from .config import Config, EsoKind
from .errors import ConfigError
from .expr import Graph, compile_function
from .linalg import foh_discretize, hurwitz
from .model import PlantModel, State

#: beyond this many lost samples the observer restarts from the measured state instead of
#: being stepped across the gap
MAX_GAP_PERIODS = 10_000


@dataclass(frozen=True)
class EsoChannel:
    """One observer: its channel ``index`` (1-based), ``kind`` and state names."""

    index: int
    kind: EsoKind
    state_names: tuple[str, ...]

    @property
    def scale_power(self) -> int:
        """``p`` with ``xe_tilde = omega^p * eps_last``: 1 for eq. (4), 2 for eq. (34).

        The damping terms of eqs. (10), (14), (21) come from Young's inequality on
        ``xe_tilde`` and carry ``omega^(2p)``: ``omega^2`` for eq. (4), ``omega^4`` for
        the position-only observer, as eq. (36) prints.
        """
        return 1 if self.kind == "eso2" else 2


def observer_channels(cfg: Config, plant: PlantModel) -> tuple[EsoChannel, ...]:
    """The observers of ``cfg``, with structural checks that name the parameter."""
    kinds = cfg.eso.kind
    omega = cfg.eso.omega
    out = []
    for i, kind in enumerate(kinds, start=1):
        if kind == "none":
            continue
        if omega[i - 1] <= 0.0:
            raise ConfigError(
                f"eso.omega[{i - 1}] = {omega[i - 1]!r}: channel {i} has an observer ({kind}), "
                "so its bandwidth must be > 0"
            )
        if kind == "eso2":
            out.append(EsoChannel(i, kind, (symbols.estimate(i), symbols.disturbance(i))))
            continue
        if i == 1:
            raise ConfigError(
                "eso.kind[0] = 'eso3': the position-only observer of a channel measures the state before "
                "it, and channel 1 has none; use eso2 (or none) on channel 1, eso3 from channel 2 on"
            )
        if kinds[i - 2] != "none":
            raise ConfigError(
                f"eso.kind[{i - 1}] = 'eso3': the position-only observer of channel {i} measures "
                f"x{i - 1}, so channel {i - 1} must have eso.kind 'none' (it has {kinds[i - 2]!r})"
            )
        mu_prev = plant.mu[i - 2]
        if plant.graph.free_vars([mu_prev]) & set(plant.state_vars):
            raise ConfigError(
                f"eso.kind[{i - 1}] = 'eso3' needs a constant plant.mu[{i - 2}] (the observer's "
                "error dynamics are then linear)"
            )
        out.append(EsoChannel(i, kind, (symbols.estimate(i - 1), symbols.estimate(i), symbols.disturbance(i))))
    return tuple(out)


def _constant_value(graph: Graph, node: int, constants: dict[str, float]) -> float:
    names = sorted(graph.free_vars([node]))
    fn = compile_function(graph, [node], (tuple(names),), name="const")
    return float(fn(tuple(constants[symbols.constant_name(n)] for n in names))[0])


@dataclass(frozen=True)
class EsoBank:
    """All observers of a plant: state layout, continuous dynamics and the discrete step."""

    plant: PlantModel
    channels: tuple[EsoChannel, ...]

    @property
    def state_names(self) -> tuple[str, ...]:
        return tuple(name for ch in self.channels for name in ch.state_names)

    def channel(self, i: int) -> EsoChannel | None:
        for ch in self.channels:
            if ch.index == i:
                return ch
        return None

    def xe_positions(self) -> tuple[int | None, ...]:
        """Index in the state vector of ``xe_i`` per channel (None without observer)."""
        names = self.state_names
        return tuple(
            names.index(symbols.disturbance(i)) if self.channel(i) else None for i in range(1, self.plant.n + 1)
        )

    def xh_positions(self) -> tuple[tuple[int, int], ...]:
        """``(j, k)`` for every state estimate: ``q[k]`` is ``xh_{j+1}``, the estimate of ``x[j]``."""
        out = []
        for k, name in enumerate(self.state_names):
            i = symbols.estimated_state(name)
            if i is not None:
                out.append((i - 1, k))
        return tuple(out)

    # -- continuous-time dynamics (symbolic): what alpha_dot_c differentiates along --
    def derivative_nodes(self, u: int | None = None) -> dict[str, int]:
        """``{state name: node of its time derivative}`` of the continuous observers."""
        p = self.plant
        g = p.graph
        out: dict[str, int] = {}
        for ch in self.channels:
            i = ch.index
            w = g.var(symbols.omega(i))
            xh_name, xe_name = symbols.estimate(i), symbols.disturbance(i)
            if ch.kind == "eso2" and (i < p.n or u is not None):
                xh, xe = g.var(xh_name), g.var(xe_name)
                e = g.sub(p.x(i), xh)
                l1, l2 = g.var(symbols.eso_l(1)), g.var(symbols.eso_l(2))
                out[xh_name] = g.sum([p.known_drift(i, u), xe, g.mul(g.mul(l1, w), e)])
                out[xe_name] = g.mul(g.mul(l2, g.powc(w, 2.0)), e)
            elif ch.kind == "eso3" and (i < p.n or u is not None):
                xp, xh, xe = (g.var(n) for n in ch.state_names)
                e = g.sub(p.x(i - 1), xp)
                l1, l2, l3 = (g.var(symbols.eso_lp(j)) for j in (1, 2, 3))
                out[ch.state_names[0]] = g.sum(
                    [g.mul(p.mu[i - 2], xh), p.G[i - 2], g.mul(g.mul(l1, w), e)]
                )
                out[xh_name] = g.sum([p.known_drift(i, u), xe, g.mul(g.mul(l2, g.powc(w, 2.0)), e)])
                out[xe_name] = g.mul(g.mul(l3, g.powc(w, 3.0)), e)
        return out

    # -- discrete step -----------------------------------------------------------
    def matrices(self, cfg: Config) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per observer ``(A, B)`` of ``q' = A q + B w`` (see module docstring for ``w``)."""
        omega = cfg.eso.omega
        mats = []
        for ch in self.channels:
            w = float(omega[ch.index - 1])
            if ch.kind == "eso2":
                l1, l2 = cfg.eso.l
                a = np.array([[-l1 * w, 1.0], [-l2 * w**2, 0.0]])
                b = np.array([[l1 * w, 1.0], [l2 * w**2, 0.0]])
            else:
                l1, l2, l3 = cfg.eso.l_position
                mu = _constant_value(self.plant.graph, self.plant.mu[ch.index - 2], dict(cfg.plant.constants))
                a = np.array([[-l1 * w, mu, 0.0], [-l2 * w**2, 0.0, 1.0], [-l3 * w**3, 0.0, 0.0]])
                b = np.array([[l1 * w, 1.0, 0.0], [l2 * w**2, 0.0, 1.0], [l3 * w**3, 0.0, 0.0]])
            mats.append((a, b))
        return mats

    def hurwitz_findings(self, cfg: Config) -> list[str]:
        """Messages for observers whose characteristic polynomial is not Hurwitz."""
        bad = []
        for ch, (a, _) in zip(self.channels, self.matrices(cfg), strict=True):
            w = float(cfg.eso.omega[ch.index - 1])
            poly = np.poly(a / w)[1:].tolist()  # normalised by omega: the l-polynomial
            if not hurwitz(poly):
                param = "eso.l" if ch.kind == "eso2" else "eso.l_position"
                coeffs = ", ".join(f"{c:.6g}" for c in poly)
                bad.append(
                    f"observer of channel {ch.index} ({ch.kind}): the coefficients ({coeffs}) of "
                    f"its characteristic polynomial in s/omega are not Hurwitz; choose {param} "
                    "with all coefficients > 0 (and l1*l2 > l3 for eso3)"
                )
        return bad

    def compile_split(self, cfg: Config) -> tuple[Callable[..., State], Callable[..., State], Callable[..., State]]:
        """``(predict, correct, step)``: the step of :meth:`compile_step` in the two halves its inputs arrive in.

        ``predict(x_k, q_k, c) -> (p..., b...)`` is everything of ``q_{k+1}`` known at sample
        ``k`` but the input; ``correct(x_k1, (u_k,), p, b, c) -> q_{k+1}`` adds the input and the
        measurement::

            p = Phi q_k + (Gamma0 - Gamma1) w(x_k, 0)
            b = (Gamma0 - Gamma1) dw/du (x_k)
            q_{k+1} = p + b u_k + Gamma1 w(x_{k+1}, u_k)

        exact, since the drift is affine in ``u`` (``mu_n u + G_n``); ``dw/du`` is the graph's
        own derivative. The split lets the ESO publish ``(p, b)`` with its estimate of sample
        ``k`` and the controller finish ``q_{k+1}`` itself the moment ``x_{k+1}`` arrives, one
        hop fewer per cycle; both halves are these compiled functions on the same values, so
        the controller's ``q_{k+1}`` is the ESO's to the bit. ``step`` is the two in one
        function for the offline simulator (the correction's graph with ``p`` and ``b``
        substituted by their own nodes: the same operations on the same values, so the same
        bits, tested; half the cost of the two calls).
        """
        p = self.plant
        g = p.graph
        u = g.var(symbols.INPUT)
        zero = g.const(0.0)
        new_vars = tuple(symbols.next_state(i) for i in range(1, p.n + 1))
        to_next = {v: g.var(nv) for v, nv in zip(p.state_vars, new_vars, strict=True)}
        prior: list[int] = []
        slope: list[int] = []
        post: list[int] = []
        row_k = 0
        for ch, (a, b) in zip(self.channels, self.matrices(cfg), strict=True):
            phi, gamma0, gamma1 = foh_discretize(a, b, cfg.dt_s)
            i = ch.index
            if ch.kind == "eso2":
                w_now = [p.x(i), p.known_drift(i, u)]
            else:
                w_now = [p.x(i - 1), p.G[i - 2], p.known_drift(i, u)]
            w_free = [g.substitute(w, {symbols.INPUT: zero}) for w in w_now]
            w_du = [g.diff(w, u) for w in w_now]
            w_next = [g.substitute(w, to_next) for w in w_now]
            q = [g.var(name) for name in ch.state_names]
            for row in range(len(q)):
                d = gamma0[row] - gamma1[row]
                terms = [g.mul(g.const(phi[row, j]), q[j]) for j in range(len(q))]
                terms += [g.mul(g.const(d[j]), wf) for j, wf in enumerate(w_free)]
                prior.append(g.sum(terms))
                slope.append(g.sum([g.mul(g.const(d[j]), wd) for j, wd in enumerate(w_du)]))
                terms = [g.var(symbols.eso_prior(row_k)), g.mul(g.var(symbols.eso_prior_du(row_k)), u)]
                terms += [g.mul(g.const(gamma1[row, j]), wn) for j, wn in enumerate(w_next)]
                post.append(g.sum(terms))
                row_k += 1
        if not post:
            return (lambda x, q, c: ()), (lambda x_next, u, p_, b_, c: ()), (lambda x, x_next, u, q, c: ())
        nq = row_k
        predict = compile_function(g, prior + slope, (p.state_vars, self.state_names, p.constant_vars),
                                   name="eso_predict")
        correct = compile_function(
            g, post, (new_vars, (symbols.INPUT,), tuple(symbols.eso_prior(r) for r in range(nq)),
                      tuple(symbols.eso_prior_du(r) for r in range(nq)), p.constant_vars), name="eso_correct")
        halves = {**{symbols.eso_prior(r): prior[r] for r in range(nq)},
                  **{symbols.eso_prior_du(r): slope[r] for r in range(nq)}}
        step = compile_function(g, [g.substitute(node, halves) for node in post],
                                (p.state_vars, new_vars, (symbols.INPUT,), self.state_names, p.constant_vars),
                                name="eso_step")
        return predict, correct, step

    def compile_step(self, cfg: Config) -> Callable[..., State]:
        """``step(x_k, x_k1, u_k, q_k, c) -> q_{k+1}``, exact for FOH measurements (module doc).

        The two halves of :meth:`compile_split` in one function, so an observer stepped here,
        one split across the ESO and the controller, and the offline simulator agree to the bit.
        """
        return self.compile_split(cfg)[2]

    def initial_state(self, cfg: Config) -> State:
        """``q(0)`` from ``eso.xhat0`` and ``eso.xe0``."""
        xhat0, xe0 = cfg.eso.xhat0, cfg.eso.xe0
        q: list[float] = []
        for ch in self.channels:
            for name in ch.state_names:
                i = symbols.estimated_state(name)
                q.append(float(xhat0[i - 1]) if i is not None else float(xe0[ch.index - 1]))
        return tuple(q)


def build_eso(cfg: Config, plant: PlantModel) -> EsoBank:
    return EsoBank(plant, observer_channels(cfg, plant))


def xe_hat_vector(bank: EsoBank, q: tuple[float, ...] | list[float]) -> list[float]:
    """Disturbance estimates per channel from one observer state (0 without observer)."""
    return [0.0 if pos is None else float(q[pos]) for pos in bank.xe_positions()]


def xe_hat_series(bank: EsoBank, q: np.ndarray) -> np.ndarray:
    """Disturbance estimates per channel from an observer-state series (0 without observer)."""
    out = np.zeros((q.shape[0], bank.plant.n))
    for i, pos in enumerate(bank.xe_positions()):
        if pos is not None:
            out[:, i] = q[:, pos]
    return out


@dataclass(frozen=True)
class ObserverRuntime:
    """The observers of a config and their discrete step (what the ESO node runs).

    ``step`` is ``correct`` after ``predict`` in one function (:meth:`EsoBank.compile_split`);
    the two halves are here for the nodes that split the step between them.
    """

    bank: EsoBank
    step: Callable[..., State]
    q0: State
    constants: State
    predict: Callable[..., State]
    correct: Callable[..., State]

    def prior(self, x: State, q: State) -> tuple[State, State]:
        """``(p, b)`` of the next step from the measured ``x`` and ``q`` at this sample."""
        pb = self.predict(x, q, self.constants)
        n = len(self.q0)
        return pb[:n], pb[n:]

    def finish(self, p: State, b: State, x_next: State, u: float) -> State:
        """``q`` at the next sample from the prior ``(p, b)``, its measured ``x_next`` and the applied ``u``."""
        return self.correct(x_next, (u,), p, b, self.constants)

    def restart(self, q: State, x: State) -> State:
        """``q`` with every state estimate ``xh_j`` reset to the measured ``x_j``.

        For a real-time gap too long to step across; the disturbance estimates are kept.
        """
        out = list(q)
        for j, k in self.bank.xh_positions():
            out[k] = x[j]
        return tuple(out)

    def advance(self, q: State, x_prev: State, x: State, u: float, periods: int) -> tuple[State, bool]:
        """Step ``q`` over ``periods`` sample periods ending at the measured ``x``.

        ``periods = 1`` is the normal step. Real time can lose samples; the controller
        missed the same ones (it acts on the estimate of the sample it has), so the plant
        held ``u`` over the whole gap, and the measured state is interpolated linearly
        across it, the model the first-order-hold discretization already makes within one
        period. Beyond :data:`MAX_GAP_PERIODS` the observer restarts from ``x`` (the
        returned flag says so).
        """
        if periods > MAX_GAP_PERIODS:
            return self.restart(q, x), True
        prev = x_prev
        for j in range(1, periods + 1):
            xj = x if j == periods else tuple(a + (b - a) * j / periods for a, b in zip(x_prev, x, strict=True))
            q = self.step(prev, xj, (u,), q, self.constants)
            prev = xj
        return q, False


def build_observer_runtime(cfg: Config, plant: PlantModel) -> ObserverRuntime:
    bank = build_eso(cfg, plant)
    constants = tuple(cfg.plant.constants[c] for c in plant.constant_names)
    predict, correct, step = bank.compile_split(cfg)
    return ObserverRuntime(bank, step, bank.initial_state(cfg), constants, predict, correct)
