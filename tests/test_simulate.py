"""Offline simulator: integration accuracy, the shipped examples, the CLI and its JSON."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from sccdc_controller import cli
from sccdc_controller.core import config as cfgmod
from sccdc_controller.core.model import build_plant, compile_plant, rk4_step
from sccdc_controller.examples import chain_params, make_config

from conftest import EXAMPLES


def test_rk4_plant_converges_at_fourth_order_under_step_halving() -> None:
    cfg = make_config(chain_params(2, **{"plant.delta": ["sin(3*t)*x1", "cos(t)"]}))
    funcs = compile_plant(build_plant(cfg))
    x0, u, T = (0.3, -0.2), 0.7, 1.0

    def run(substeps: int) -> np.ndarray:
        x = x0
        x = rk4_step(funcs.rhs, 0.0, x, u, (), T, substeps)
        return np.array(x)

    ref = run(4096)
    errs = [float(np.max(np.abs(run(m) - ref))) for m in (32, 64, 128)]
    ratios = [errs[0] / errs[1], errs[1] / errs[2]]
    assert all(15.0 < r < 17.0 for r in ratios), (errs, ratios)


def test_rk4_reproduces_a_linear_plant_closed_form() -> None:
    # x1' = x2, x2' = -x1 + u: with u = 0 the flow is a rotation
    cfg = make_config(chain_params(2, **{"plant.mu": ["1", "1"], "plant.G": ["0", "-x1"],
                                         "plant.delta": ["0", "0"]}))
    funcs = compile_plant(build_plant(cfg))
    x = rk4_step(funcs.rhs, 0.0, (1.0, 0.0), 0.0, (), 1.0, 200)
    assert x[0] == pytest.approx(math.cos(1.0), abs=1e-11)
    assert x[1] == pytest.approx(-math.sin(1.0), abs=1e-11)


@pytest.mark.parametrize(("example", "target"), [("example1", 2.5e-3), ("example2", 2.4e-3)])
def test_shipped_sccdc_meets_the_papers_claims_without_violations(
    example: str, target: float, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "m.json"
    rc = cli.main(["simulate", str(EXAMPLES / f"{example}.yaml"), "--controller", "sccdc",
                   "--json", str(out)])
    assert rc == 0
    m = json.loads(out.read_text())
    assert {"controller", "config", "duration_s", "dt_s", "tracking_error", "states", "z", "u_max_abs",
            "u_limit", "u_saturated_s", "feasible", "ok", "barrier_crossed", "diverged", "wall_s"} <= set(m)
    assert set(m["tracking_error"]) == {"max_abs", "max_abs_steady", "rms", "rms_steady", "steady_from_s"}
    assert m["feasible"] is True and m["ok"] is True and m["barrier_crossed"] is None
    assert m["u_limit"] is None and m["u_saturated_s"] == 0.0  # the shipped examples are unlimited, as the paper
    assert all(s["violations"] == 0 for s in m["states"])
    assert all(z["max_abs"] < z["barrier"] for z in m["z"])
    assert m["tracking_error"]["max_abs_steady"] <= target
    assert m["tracking_error"]["steady_from_s"] == m["duration_s"] / 2
    assert "tracking |e| max" in capsys.readouterr().out


@pytest.mark.parametrize("example", ["example1", "example2"])
def test_check_passes_the_shipped_configs(example: str) -> None:
    assert cli.main(["check", str(EXAMPLES / f"{example}.yaml")]) == 0


def test_check_refuses_the_printed_example1_gains(capsys: pytest.CaptureFixture[str]) -> None:
    rc = cli.main(["check", str(EXAMPLES / "example1.yaml"), "--set", "sccdc.k=[40,50]",
                   "--set", "sccdc.b=[3,0.1]", "--set", "sccdc.L=[1,50]", "--set", "eso.omega=[200,300]"])
    text = capsys.readouterr().out
    assert rc == 1
    assert "ERROR condition (2): |z2(0)|" in text and "not < L2 = 50" in text
    assert "ERROR Assumption 2" in text
    # the number the issue quotes from eq. (10): alpha1(0) ~ -2.86e4
    z2 = float(text.split("|z2(0)| = |x2(0) - alpha1(0)| = ")[1].split()[0])
    assert z2 == pytest.approx(20.0 + 0.4 * (40 + 3 * 200**2 / (2 * (1 - 0.16))) - 0.5 + 0.1 * 0.16, rel=1e-5)


def test_simulate_writes_series_and_plots(tmp_path: Path) -> None:
    rc = cli.main(["simulate", str(EXAMPLES / "example2.yaml"), "--controller", "fnrcdc",
                   "--duration", "0.5", "--out", str(tmp_path)])
    assert rc == 0
    for name in ("series.npz", "tracking.png", "states.png", "z.png", "input.png"):
        assert (tmp_path / name).stat().st_size > 0
    data = np.load(tmp_path / "series.npz")
    assert data["x"].shape == (5001, 3)


def test_bad_config_exits_2_with_a_message(capsys: pytest.CaptureFixture[str]) -> None:
    rc = cli.main(["check", str(EXAMPLES / "example1.yaml"), "--set", "plant.k_c=[1,-1]"])
    assert rc == 2
    assert "plant.k_c[1] = -1" in capsys.readouterr().err


def test_every_baseline_runs_on_both_examples() -> None:
    from sccdc_controller.core.simulate import build_loop, simulate

    cases = (("example1", ("fnrcdc", "flc", "rfc")), ("example2", ("fnrcdc", "flc", "rfc", "pi")))
    for example, laws in cases:
        cfg = cfgmod.load(EXAMPLES / f"{example}.yaml", ["duration_s=1.0"])
        for law in laws:
            res = simulate(build_loop(cfg, law))
            assert res.barrier_crossed is None and np.all(np.isfinite(res.u)), (example, law)


def test_holding_the_input_drives_example2_out_of_its_constraint_while_zero_lets_it_coast() -> None:
    """Why Example 2 ships ``watchdog.safe_mode: zero``: 2 s of closed loop from the reference
    (dt 5 ms, as in the fault tests), then 1 s of a held input against 1 s of u = 0."""
    from sccdc_controller.core.simulate import build_loop

    cfg = cfgmod.load(EXAMPLES / "example2.yaml", ["dt_s=0.005", "plant.x0=[0.0,1.5708,0.0]"])
    st = build_loop(cfg)
    x, q, dt, u = st.x0, st.q0, cfg.dt_s, 0.0
    step, eso = st.runtime.step, st.observers.step
    for k in range(400):
        t = k * dt
        u = st.law.compute(t, x, q)[0]
        xn = step(t, x, u, dt)
        q = eso(x, xn, (u,), q, st.constants)
        x = xn
    worst = {}
    for mode, held in (("hold", u), ("zero", 0.0)):
        y, w = x, 0.0
        for k in range(400, 600):
            y = step(k * dt, y, held, dt)
            w = max(w, *(abs(v) / kc for v, kc in zip(y, cfg.plant.k_c, strict=True)))
        worst[mode] = w
    assert worst["hold"] > 1.0 > worst["zero"]
    print(f"safe modes on Example 2, 1 s without the law: hold (u = {u:.4g}) worst |x_i|/k_ci "
          f"{worst['hold']:.3f}, zero {worst['zero']:.3f}")
