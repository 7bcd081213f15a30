"""Backstepping laws: exact partial derivatives, barriers kept for n = 1..4, baselines, cache."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sccdc_controller.core.eso import build_eso
from sccdc_controller.core.expr import compile_function
from sccdc_controller.core.laws import derive, derive_cached
from sccdc_controller.core.model import build_plant
from sccdc_controller.core.simulate import build_loop, simulate
from sccdc_controller.examples import chain_params, make_config


@pytest.mark.parametrize("n", [2, 3, 4])
def test_exact_partials_of_every_alpha_agree_with_finite_differences(n: int) -> None:
    cfg = make_config(chain_params(n))
    plant = build_plant(cfg)
    bank = build_eso(cfg, plant)
    d = derive(plant, bank, "sccdc")
    g = d.graph
    alphas = d.outputs[1 + n: 1 + n + n - 1]
    vars_ = ["t", *d.state_vars, *d.eso_vars]
    rng = np.random.default_rng(n)
    point = {v: 0.05 * rng.standard_normal() for v in vars_}
    params = {p: 1.0 for p in d.param_vars}
    params.update({f"L{i}": 5.0 for i in range(1, n + 1)}, **{f"w{i}": 3.0 for i in range(1, n + 1)})
    names = (*vars_, *d.param_vars)
    for a in alphas:
        grads = [g.diff(a, g.var(v)) for v in vars_]
        fn = compile_function(g, [a, *grads], (names,))

        def value(pt: dict[str, float], fn=fn) -> float:
            return float(fn(tuple({**pt, **params}[k] for k in names))[0])

        exact = fn(tuple({**point, **params}[k] for k in names))[1:]
        for v, dv in zip(vars_, exact, strict=True):
            h = 1e-6
            up, dn = dict(point), dict(point)
            up[v] += h
            dn[v] -= h
            fd = (value(up) - value(dn)) / (2 * h)
            assert dv == pytest.approx(fd, rel=1e-5, abs=1e-6), (a, v)


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_sccdc_closed_loop_keeps_every_z_inside_its_barrier(n: int) -> None:
    cfg = make_config(chain_params(n))
    loop = build_loop(cfg, "sccdc")
    res = simulate(loop)
    assert res.barrier_crossed is None
    barriers = np.array(cfg.sccdc.L)
    assert np.all(np.abs(res.z) < barriers)
    assert np.all(np.abs(res.x) <= np.array(cfg.plant.k_c))
    # it also tracks: the output error ends well inside the barrier L1
    assert np.max(np.abs(res.z[len(res.t) // 2:, 0])) < 0.25 * barriers[0]


def test_barrier_crossing_ends_the_run_with_a_clear_error_and_no_nan() -> None:
    cfg = make_config(chain_params(2, **{"sccdc.L": [0.8, 0.05], "sccdc.b": [1e-5, 1e-5]}))
    res = simulate(build_loop(cfg, "sccdc"))
    crossed = res.barrier_crossed
    assert crossed is not None and crossed.index == 2 and crossed.t == 0.0
    assert "barrier crossed: |z2|" in str(crossed) and "t = 0 s" in str(crossed)
    assert np.all(np.isfinite(res.x)) and np.all(np.isfinite(res.u))


def test_sccdc_without_observer_channel_reduces_to_eq36_alpha1() -> None:
    cfg = make_config(chain_params(2, **{
        "eso.kind": ["none", "eso2"], "eso.omega": [0.0, 40.0], "plant.G": ["0", "0"],
    }))
    plant = build_plant(cfg)
    bank = build_eso(cfg, plant)
    d = derive(plant, bank, "sccdc")
    fn = d.compile()
    params = tuple(1.0 if p != "L1" and p != "L2" else 10.0 for p in d.param_vars)
    k1 = params[d.param_vars.index("k1")]
    t, x1 = 0.3, 0.05
    out = fn((t,), (x1, 0.0), (0.0, 0.0), params)
    alpha1 = out[3]
    x1d, x1d_dot = 0.2 * math.sin(t), 0.2 * math.cos(t)
    assert alpha1 == pytest.approx(x1d_dot - k1 * (x1 - x1d), rel=1e-12)


def test_disturbance_compensation_separates_fnrcdc_from_flc_as_remark4_says() -> None:
    cfg = make_config(chain_params(2, **{"plant.delta": ["2*sin(t)", "5*sin(t)"],
                                         "eso.omega": [40.0, 40.0]}))
    err = {}
    for law in ("fnrcdc", "flc"):
        res = simulate(build_loop(cfg, law))
        err[law] = float(np.max(np.abs(res.z[len(res.t) // 2:, 0])))
    assert err["fnrcdc"] < 0.2 * err["flc"]


def test_cached_derivation_computes_the_same_law(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("SCCDC_CACHE_DIR", str(tmp_path))
    cfg = make_config(chain_params(3))
    plant = build_plant(cfg)
    bank = build_eso(cfg, plant)
    fresh = derive_cached(cfg, plant, bank, "sccdc")
    assert not fresh.from_cache
    plant2 = build_plant(cfg)
    loaded = derive_cached(cfg, plant2, build_eso(cfg, plant2), "sccdc")
    assert loaded.from_cache
    args = ((0.1,), (0.1, 0.2, 0.3), tuple(0.01 * i for i in range(6)),
            tuple(1.0 if not p.startswith("L") else 9.0 for p in fresh.param_vars))
    assert fresh.compile()(*args) == loaded.compile()(*args)


def test_pi_law_integrates_the_tracking_error() -> None:
    cfg = make_config(chain_params(1, **{"pi.kp": 2.0, "pi.ki": 3.0}))
    ctrl = build_loop(cfg, "pi").law
    u0 = ctrl.compute(0.0, (0.1,), ())[0]
    assert u0 == pytest.approx(2.0 * (0.0 - 0.1))
    ctrl.advance(0.0, (0.1,), 0.5)
    assert ctrl.compute(0.0, (0.1,), ())[0] == pytest.approx(2.0 * -0.1 + 3.0 * (-0.1 * 0.5))
