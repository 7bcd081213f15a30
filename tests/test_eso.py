"""Observers of eq. (4) and eq. (34) against their error dynamics in closed form."""

from __future__ import annotations

import numpy as np
import pytest

from sccdc_controller.core.eso import build_eso
from sccdc_controller.core.linalg import expm, foh_discretize, zoh_discretize
from sccdc_controller.core.model import build_plant
from sccdc_controller.examples import make_config

from conftest import EXAMPLES


def _single_channel(delta: str, omega: float, dt: float) -> tuple[object, object]:
    cfg = make_config({
        "dt_s": dt, "duration_s": 1.0, "plant.order": 1, "plant.mu": ["1"], "plant.G": ["0"],
        "plant.delta": [delta], "plant.x0": [0.0], "plant.k_c": [1e6], "reference.x1d": "0",
        "eso.kind": ["eso2"], "eso.omega": [omega], "sccdc.k": [1.0], "sccdc.b": [1.0],
        "sccdc.L": [1.0], "fnrcdc.k": [1.0], "flc.k": [1.0], "rfc.k": [1.0],
    })
    bank = build_eso(cfg, build_plant(cfg))
    return bank, bank.compile_step(cfg)


def test_expm_matches_the_closed_form_of_the_double_pole_observer() -> None:
    w, h = 300.0, 0.01
    a = np.array([[-2 * w, 1.0], [-w * w, 0.0]])
    n = a + w * np.eye(2)  # nilpotent: (A + wI)^2 = 0 for l1 = 2, l2 = 1
    np.testing.assert_allclose(expm(a * h), np.exp(-w * h) * (np.eye(2) + n * h), rtol=1e-12, atol=1e-15)


def test_first_order_hold_reduces_to_zero_order_hold_for_constant_inputs() -> None:
    a = np.array([[-3.0, 1.0], [-2.0, 0.0]])
    b = np.array([[3.0, 1.0], [2.0, 0.0]])
    phi, g0, _ = foh_discretize(a, b, 0.01)
    phi_z, g_z = zoh_discretize(a, b, 0.01)
    np.testing.assert_allclose(phi, phi_z, rtol=1e-13)
    np.testing.assert_allclose(g0, g_z, rtol=1e-13)


def test_eso_tracks_constant_disturbance_with_the_exponential_error_of_eq5() -> None:
    # x' = d = 2: the measured state is linear in t, which the first-order hold represents
    # exactly, so the discrete observer must follow the continuous error dynamics (5)
    # eps' = omega A eps, A = [[-2, 1], [-1, 0]], to rounding.
    d, omega, dt = 2.0, 50.0, 1e-3
    _, step = _single_channel(f"{d}", omega, dt)
    q = (0.0, 0.0)
    a = np.array([[-2 * omega, 1.0], [-omega**2, 0.0]])
    err0 = np.array([0.0, d])  # (x - xh, d - xe) at t = 0
    worst = 0.0
    for k in range(400):
        x_k, x_k1 = d * k * dt, d * (k + 1) * dt
        q = step((x_k,), (x_k1,), (0.0,), q, ())
        t = (k + 1) * dt
        want = expm(a * t) @ err0
        got = np.array([x_k1 - q[0], d - q[1]])
        worst = max(worst, float(np.max(np.abs(got - want))))
    assert worst < 1e-10
    assert abs(d - q[1]) < 1e-6 * d  # exponential convergence: 400 ms = 20 time constants


def test_eso_tracks_ramp_disturbance_with_the_steady_error_the_theory_gives() -> None:
    # d = c t, so h = c: the steady error of (5) is x~ = c/(l2 w^2), x~e = l1 c/(l2 w)
    c, omega, dt = 3.0, 80.0, 1e-4
    _, step = _single_channel(f"{c}*t", omega, dt)
    q = (0.0, 0.0)
    steps = 20000
    for k in range(steps):
        t0, t1 = k * dt, (k + 1) * dt
        q = step((c * t0**2 / 2,), (c * t1**2 / 2,), (0.0,), q, ())
    t = steps * dt
    assert c * t - q[1] == pytest.approx(2.0 * c / omega, rel=1e-4)
    assert c * t**2 / 2 - q[0] == pytest.approx(c / omega**2, rel=1e-4)


def test_position_only_eso_estimates_the_velocity_channel_disturbance() -> None:
    cfg = make_config({
        "dt_s": 1e-4, "duration_s": 1.0, "plant.order": 2, "plant.mu": ["1", "1"],
        "plant.G": ["0", "-x2"], "plant.delta": ["0", "-5"], "plant.x0": [0.0, 0.0],
        "plant.k_c": [10.0, 10.0], "reference.x1d": "0", "eso.kind": ["none", "eso3"],
        "eso.omega": [0.0, 100.0], "sccdc.k": [1.0, 1.0], "sccdc.b": [1.0, 1.0],
        "sccdc.L": [1.0, 1.0], "fnrcdc.k": [1.0, 1.0], "flc.k": [1.0, 1.0], "rfc.k": [1.0, 1.0],
    })
    plant = build_plant(cfg)
    bank = build_eso(cfg, plant)
    assert bank.state_names == ("xh1", "xh2", "xe2")
    step = bank.compile_step(cfg)
    # true motion with u = 0: x2' = -x2 - 5, x2(0) = 0 -> x2 = 5 (e^-t - 1), x1 = 5 (1 - e^-t) - 5 t
    q = (0.0, 0.0, 0.0)
    dt = cfg.dt_s
    for k in range(10000):
        t0, t1 = k * dt, (k + 1) * dt
        x_k = (5 * (1 - np.exp(-t0)) - 5 * t0, 5 * (np.exp(-t0) - 1))
        x_k1 = (5 * (1 - np.exp(-t1)) - 5 * t1, 5 * (np.exp(-t1) - 1))
        q = step(x_k, x_k1, (0.0,), q, ())
    assert q[2] == pytest.approx(-5.0, rel=1e-6)
    assert q[1] == pytest.approx(x_k1[1], abs=1e-6)


def test_hurwitz_check_names_the_observer_parameter() -> None:
    from sccdc_controller.examples import chain_params

    cfg = make_config(chain_params(2, **{"eso.l": [2.0, 1.0]}))
    bank = build_eso(cfg, build_plant(cfg))
    assert bank.hurwitz_findings(cfg) == []
    cfg3 = make_config({
        **chain_params(2), "eso.kind": ["none", "eso3"], "eso.omega": [0.0, 50.0],
        "plant.mu": ["1", "1"], "eso.l_position": [1.0, 1.0, 3.0],
    })
    findings = build_eso(cfg3, build_plant(cfg3)).hurwitz_findings(cfg3)
    assert len(findings) == 1 and "eso.l_position" in findings[0]


def test_split_step_with_a_held_input_equals_the_first_order_hold_formula() -> None:
    # x' = 2 u - x + d: the drift holds the input, which only the second half may add;
    # predict-then-correct must equal q_{k+1} = Phi q_k + Gamma0 w_k + Gamma1 (w_{k+1} - w_k)
    # with w = (x, 2 u - x), and the input's coefficient b must be (Gamma0 - Gamma1) dw/du
    omega, dt = 40.0, 1e-3
    cfg = make_config({
        "dt_s": dt, "duration_s": 1.0, "plant.order": 1, "plant.mu": ["2"], "plant.G": ["-x1"],
        "plant.delta": ["0"], "plant.x0": [0.0], "plant.k_c": [1e6], "reference.x1d": "0",
        "eso.kind": ["eso2"], "eso.omega": [omega], "sccdc.k": [1.0], "sccdc.b": [1.0],
        "sccdc.L": [1.0], "fnrcdc.k": [1.0], "flc.k": [1.0], "rfc.k": [1.0],
    })
    bank = build_eso(cfg, build_plant(cfg))
    predict, correct, step = bank.compile_split(cfg)
    (a, b_in), = bank.matrices(cfg)
    phi, g0, g1 = foh_discretize(a, b_in, dt)
    rng = np.random.default_rng(7)
    for _ in range(50):
        x_k, x_k1, u = (float(v) for v in rng.normal(size=3))
        q = tuple(float(v) for v in rng.normal(size=2))
        w_k, w_k1 = np.array([x_k, 2 * u - x_k]), np.array([x_k1, 2 * u - x_k1])
        want = phi @ np.array(q) + g0 @ w_k + g1 @ (w_k1 - w_k)
        pb = predict((x_k,), q, ())
        np.testing.assert_allclose(pb[2:], (g0 - g1) @ np.array([0.0, 2.0]), rtol=1e-12, atol=1e-15)
        got = correct((x_k1,), (u,), pb[:2], pb[2:], ())
        np.testing.assert_allclose(got, want, rtol=1e-11, atol=1e-12)
        assert step((x_k,), (x_k1,), (u,), q, ()) == got  # the fused step: the same bits


def test_the_fused_observer_step_equals_its_two_halves_to_the_bit_on_both_examples() -> None:
    # the offline simulator runs the fused step, the nodes the halves: they must agree exactly
    from sccdc_controller.core import config as cfgmod
    from sccdc_controller.core.eso import build_observer_runtime

    rng = np.random.default_rng(11)
    for example in ("example1.yaml", "example2.yaml"):
        cfg = cfgmod.load(EXAMPLES / example)
        rt = build_observer_runtime(cfg, build_plant(cfg))
        n, nq = cfg.n, len(rt.q0)
        for _ in range(300):
            x, x_next = (tuple(float(v) for v in rng.normal(scale=3.0, size=n)) for _ in range(2))
            q = tuple(float(v) for v in rng.normal(scale=3.0, size=nq))
            u = float(rng.normal(scale=50.0))
            assert rt.step(x, x_next, (u,), q, rt.constants) == rt.finish(*rt.prior(x, q), x_next, u)
