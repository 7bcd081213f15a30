"""The native backend evaluates the same program as the Python backend, bit for bit."""

from __future__ import annotations

import random

import pytest

from sccdc_controller.core import config as cfgmod
from sccdc_controller.core.errors import BarrierCrossedError
from sccdc_controller.core.simulate import build_loop
from sccdc_controller.examples import chain_params, make_config

from conftest import EXAMPLES


def _pair(cfg: cfgmod.Config, law: str = "sccdc") -> tuple[object, object, object]:
    loop = build_loop(cfg, law)
    d = loop.law.derivation
    return loop, d.compile("python"), d.compile("native")


@pytest.mark.parametrize("n", [2, 3, 4])
def test_native_law_is_bitwise_equal_to_the_python_law_on_random_states(n: int) -> None:
    cfg = make_config(chain_params(n, **{"sccdc.L": [50.0] * n, "sccdc.b": [1e-5] * n}))
    loop, py, c = _pair(cfg)
    rng = random.Random(n)
    for _ in range(200):
        x = tuple(rng.uniform(-0.3, 0.3) for _ in range(n))
        q = tuple(v + rng.uniform(-0.05, 0.05) for v in loop.q0)
        args = ((rng.uniform(0.0, 4.0),), x, q, loop.law.params)
        try:
            want = py(*args)
        except BarrierCrossedError:
            continue
        assert c(*args) == want  # exact equality: same IEEE operations in the same order


@pytest.mark.parametrize(("example", "law"), [("example1", "sccdc"), ("example2", "sccdc"), ("example2", "fnrcdc")])
def test_native_law_is_bitwise_equal_on_the_examples_initial_state(example: str, law: str) -> None:
    cfg = cfgmod.load(EXAMPLES / f"{example}.yaml")
    loop, py, c = _pair(cfg, law)
    args = ((0.0,), loop.x0, loop.q0, loop.law.params)
    assert c(*args) == py(*args)


def test_native_law_raises_the_same_barrier_error_at_the_same_check() -> None:
    cfg = make_config(chain_params(2))
    loop, py, c = _pair(cfg)
    args = ((0.0,), (0.9, 0.0), loop.q0, loop.law.params)  # |z1| = 0.9 > L1 = 0.8
    with pytest.raises(BarrierCrossedError) as want:
        py(*args)
    with pytest.raises(BarrierCrossedError) as got:
        c(*args)
    assert (got.value.index, got.value.z, got.value.L) == (want.value.index, want.value.z, want.value.L)


def test_native_law_refuses_wrong_arguments_with_a_type_error() -> None:
    loop, _py, c = _pair(make_config(chain_params(2)))
    with pytest.raises(TypeError, match="argument 1 must be a tuple of 2 floats"):
        c((0.0,), (0.1,), loop.q0, loop.law.params)
    with pytest.raises(TypeError):
        c((0.0,), (0.1, "x"), loop.q0, loop.law.params)


def test_offline_simulation_with_the_native_backend_is_identical() -> None:
    base = chain_params(3, **{"duration_s": 0.5})
    py = build_loop(make_config(base), "sccdc")
    c = build_loop(make_config({**base, "controller.backend": "native"}), "sccdc")
    from sccdc_controller.core.simulate import simulate

    a, b = simulate(py), simulate(c)
    assert (a.x == b.x).all() and (a.u == b.u).all()
