"""Actuator limits, measurement noise, smooth starts, and verdicts that never mislead.

Each case checks the verdict, the exit code and the message, against numbers worked out by
hand where there is a closed form (the breakdown of Example 1's ``u(0)``).
"""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from sccdc_controller import cli
from sccdc_controller.core import config as cfgmod
from sccdc_controller.core.expr import compile_function
from sccdc_controller.core.feasibility import check
from sccdc_controller.core.simulate import build_loop, simulate
from sccdc_controller.examples import chain_params, make_config

from conftest import EXAMPLES, ROOT

EX1 = str(EXAMPLES / "example1.yaml")
FLEX = str(ROOT / "bench" / "plants" / "flexjoint.yaml")
FLEX_HAND = ["sccdc.b=[1e-9,1e-8,1e-6,1e-7]", "sccdc.k=[8,8,8,8]"]


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    code = cli.main(argv)
    out = capsys.readouterr()
    return code, out.out + out.err


# ------------------------------------------------------------------------------------
# 1. the actuator
# ------------------------------------------------------------------------------------
def test_check_breaks_u0_of_example1_into_terms_matching_the_closed_form() -> None:
    cfg = cfgmod.load(EX1)
    report = check(build_loop(cfg), with_run=False)
    assert report.breakdown is not None
    terms = report.breakdown[-1]
    # by hand, t = 0, x(0) = (0.4, 20), x_hat(0) = x(0), xe_hat(0) = 0, x1d = 0.5 sin t
    a, k1, b1, b2, L1, L2, w1 = 0.1, 75.0, 2.5e-7, 2.5e-4, 0.5, 70.0, 2000.0
    z1, D1 = 0.4, L1**2 - 0.16
    alpha1 = -a * 0.16 + 0.5 - k1 * z1 - b1 * w1**2 * z1 / (2 * D1)
    da1_dx1 = -2 * a * 0.4 - (k1 + 0.5 * b1 * w1**2 * (L1**2 + z1**2) / D1**2)
    z2 = 20.0 - alpha1
    D2 = L2**2 - z2**2
    mu2 = 1 + 0.16
    damping = -b2 * (w1 * da1_dx1) ** 2 * z2 / (2 * D2) / mu2
    # the issue quotes the term before the division by mu2: about 1.16e5
    assert abs(damping * mu2) == pytest.approx(1.17e5, rel=0.01)
    assert terms["observer damping"] == pytest.approx(damping, rel=1e-12)
    assert terms["coupling"] == pytest.approx(-b1 * z1 * D2 / (b2 * D1) / mu2, rel=1e-12)
    assert terms["feedback"] == pytest.approx(-50.0 * z2 / mu2, rel=1e-12)
    assert sum(terms.values()) == pytest.approx(build_loop(cfg).law.compute(0.0, (0.4, 20.0), (0.4, 0.0, 20.0, 0.0))[0],
                                                rel=1e-12)
    text = report.text()
    assert "u(0) = " in text and "observer damping" in text and "96.3 %" in text


def test_the_plant_limits_amplitude_and_rate_and_the_observer_learns_from_what_was_applied() -> None:
    u_max, du_max = 1e4, 2e7
    cfg = cfgmod.load(EX1, [f"plant.u_max={u_max}", f"plant.du_max={du_max}", "duration_s=0.3"])
    loop = build_loop(cfg)
    res = simulate(loop)
    assert np.max(np.abs(res.u)) > 10 * u_max  # the law asks for 1.05e5
    assert np.max(np.abs(res.u_applied)) <= u_max
    assert np.max(np.abs(np.diff(res.u_applied))) <= du_max * cfg.dt_s * (1 + 1e-12)
    # each observer step used the applied input, to the bit
    step, c = loop.observers.step, loop.observers.constants
    for k in range(0, 200, 7):
        assert step(tuple(res.x_meas[k]), tuple(res.x_meas[k + 1]), (res.u_applied[k],), tuple(res.q[k]),
                    c) == tuple(res.q[k + 1])
    m = res.document(EX1, True)
    assert m["u_limit"] == u_max and m["du_limit"] == du_max and m["u_saturated_s"] > 0.0
    saturated = int(np.count_nonzero(res.u != res.u_applied))
    assert m["u_saturated_s"] == pytest.approx(saturated * cfg.dt_s)


def test_check_reports_the_peak_demand_against_the_limit_and_refuses_where_saturation_breaks_a_constraint(
        capsys: pytest.CaptureFixture[str]) -> None:
    code, text = _run(["check", EX1, "--duration", "2", "--set", "plant.u_max=1e4"], capsys)
    assert code == 0 and "peak demand max|u| = 105024 against plant.u_max = 10000" in text
    code, text = _run(["check", EX1, "--duration", "2", "--set", "plant.u_max=200"], capsys)
    assert code == 1 and "saturation broke it" in text


def test_every_figure_of_u_draws_the_limit(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from sccdc_controller import plots
    from sccdc_controller.study import compare

    drawn: list[tuple[str, float | None]] = []
    original = plots.limit_lines

    def spy(ax: Any, u_max: float | None) -> None:
        drawn.append((ax.figure.texts[0].get_text() if ax.figure.texts else "", u_max))
        original(ax, u_max)

    monkeypatch.setattr(plots, "limit_lines", spy)
    sets = ["duration_s=0.2", "plant.u_max=1e4"]
    compare(EX1, ["sccdc", "fnrcdc"], sets, tmp_path / "cmp")
    res = simulate(build_loop(cfgmod.load(EX1, sets)))
    plots.plot_run(res, cfgmod.load(EX1, sets), None, tmp_path / "run", "run")
    assert [u for _, u in drawn] == [1e4, 1e4]  # the comparison's input figure, and the run's
    summary = json.loads((tmp_path / "cmp" / "summary.json").read_text())
    assert summary["u_limit"] == 1e4 and "actuator limit |u| <= 10000" in (tmp_path / "cmp" / "summary.md").read_text()


# ------------------------------------------------------------------------------------
# 2. a vanishing input gain
# ------------------------------------------------------------------------------------
@pytest.mark.parametrize(("mu2", "k_c", "where"), [
    ("cos(x1)", "[2.0, 40.0]", "1.5708"),
    ("x1", "[1.0, 40.0]", "x1 = 0"),
])
def test_an_input_gain_that_vanishes_inside_the_constraint_box_is_refused_naming_a_state(
        mu2: str, k_c: str, where: str, capsys: pytest.CaptureFixture[str]) -> None:
    code, text = _run(["check", EX1, "--set", f"plant.mu=[\"1\", \"{mu2}\"]", "--set", f"plant.k_c={k_c}",
                       "--duration", "0.1"], capsys)
    assert code == 1
    assert "ERROR input gain: plant.mu[1]" in text and "vanishes inside the constraint box" in text and where in text


def test_an_input_gain_bounded_away_from_zero_passes_with_its_interval_bound(
        capsys: pytest.CaptureFixture[str]) -> None:
    code, text = _run(["check", EX1, "--set", 'plant.mu=["1", "2 + cos(x1)"]', "--duration", "0.1"], capsys)
    # 2 + cos(x1) over |x1| <= 1: at least 2 + cos(1), by the interval bound
    assert code == 0
    assert f"ok    input gain: |mu_2| >= {2 + math.cos(1.0):.6g} over the constraint box (interval bound)" in text


# ------------------------------------------------------------------------------------
# 3. verdicts
# ------------------------------------------------------------------------------------
def test_simulate_with_violations_exits_1_and_says_so_in_its_last_line(tmp_path: Path,
                                                                       capsys: pytest.CaptureFixture[str]) -> None:
    code = cli.main(["simulate", EX1, "--controller", "rfc", "--duration", "1", "--json", str(tmp_path / "m.json")])
    out = capsys.readouterr().out
    m = json.loads((tmp_path / "m.json").read_text())
    assert code == 1 and m["feasible"] is True and m["ok"] is False
    assert out.strip().splitlines()[-1].startswith("rfc: NOT ok: constraint violated: x2 in")


# ------------------------------------------------------------------------------------
# 4. advice inside the valid region, naming the real cause
# ------------------------------------------------------------------------------------
@pytest.mark.parametrize(("sets", "wanted", "unwanted"), [
    (["sccdc.L=[1,70]"], "choose sccdc.L[0] in (0, 0.5]", "L[0] <= 0 "),
    (["reference.x1d=1.2*sin(t)"], "the reference itself leaves the constraint on x1", "L[0] <= -"),
    (["plant.x0=[1.2,20]"], "move plant.x0[0] into [-1, 1]", "raise sccdc.L[0]"),
])
def test_advice_stays_inside_the_valid_region_and_names_the_cause(sets: list[str], wanted: str, unwanted: str,
                                                                  capsys: pytest.CaptureFixture[str]) -> None:
    code, text = _run(["check", EX1, "--duration", "0.1", *[a for s in sets for a in ("--set", s)]], capsys)
    assert code == 1 and wanted in text and unwanted not in text, text


def test_a_barrier_beyond_its_constraint_is_never_suggested(capsys: pytest.CaptureFixture[str]) -> None:
    code, text = _run(["check", FLEX], capsys)
    assert code == 1 and "L4 cannot exceed k_c4 = 4" in text and "raise sccdc.L[3]" not in text
    assert "coupling term" in text and "raise sccdc.b[2]" in text


def test_the_loop_gain_error_names_the_term_of_u_and_suggests_no_dt_below_its_range(
        capsys: pytest.CaptureFixture[str]) -> None:
    code, text = _run(["check", FLEX, "--set", "sccdc.b=[1e-9,1e-8,1e-6,5e-6]", "--set", "reference.fade_s=1"], capsys)
    line = next(x for x in text.splitlines() if x.startswith("ERROR sampling"))
    assert code == 1 and "its observer damping term: lower sccdc.b[3]" in line
    dt = float(line.split("dt_s <= ")[1]) if "dt_s <= " in line else None
    assert dt is None or dt >= 1e-7


# ------------------------------------------------------------------------------------
# 5. a smooth start
# ------------------------------------------------------------------------------------
def test_the_fade_ramp_has_its_first_n_derivatives_zero_at_t0_and_reaches_099_at_fade_s() -> None:
    n, fade = 4, 1.5
    cfg = make_config(chain_params(n, **{"reference.fade_s": fade}))
    loop = build_loop(cfg)
    g, x1d = loop.plant.graph, loop.plant.x1d
    t = g.var("t")
    nodes = [x1d]
    for _ in range(n):
        nodes.append(g.diff(nodes[-1], t))
    fn = compile_function(g, nodes, (("t",),))
    at0 = fn((0.0,))
    assert all(abs(v) < 1e-12 for v in at0), at0
    assert fn((fade,))[0] == pytest.approx(0.99 * 0.2 * math.sin(fade), rel=1e-12)


def test_a_smooth_start_lowers_the_initial_demand_and_check_suggests_it(capsys: pytest.CaptureFixture[str]) -> None:
    peaks = {}
    for fade in (0.0, 1.0):
        res = simulate(build_loop(cfgmod.load(FLEX, [*FLEX_HAND, f"reference.fade_s={fade}", "plant.u_max=null",
                                                     "duration_s=1"])))
        peaks[fade] = float(np.max(np.abs(res.u)))
    assert peaks[1.0] < 0.2 * peaks[0.0], peaks
    code, text = _run(["check", FLEX, "--set", "sccdc.b=[1e-9,1e-8,1e-6,1e-6]", "--set", "sccdc.L=[0.5,1.5,1.5,0.2]"],
                      capsys)
    assert code == 1 and "reference.fade_s" in text


# ------------------------------------------------------------------------------------
# 7, 8: an unobserved disturbance; measurement noise
# ------------------------------------------------------------------------------------
def test_a_disturbance_on_a_channel_without_observer_is_warned_about(capsys: pytest.CaptureFixture[str]) -> None:
    code, text = _run(["check", EX1, "--duration", "0.1", "--set", "eso.kind=[none,eso2]",
                       "--set", "eso.omega=[0,1000]"], capsys)
    assert code == 0
    assert "WARN  unobserved disturbance: plant.delta[0] = 'A1*sin(w_d*t)' is not 0, but channel 1 has no observer" \
        in text


def test_noise_reaches_the_observer_and_the_law_but_not_the_metrics_and_is_seeded() -> None:
    std = (0.001, 0.05)
    cfg = cfgmod.load(EX1, [f"plant.noise_std={list(std)}", "duration_s=0.5"])
    a, b = simulate(build_loop(cfg)), simulate(build_loop(cfg))
    assert (a.x == b.x).all() and (a.u == b.u).all()  # seeded: the same run twice
    other = simulate(build_loop(cfg.with_overrides(["plant.noise_seed=7"])))
    assert not (other.x_meas == a.x_meas).all()
    noise = a.x_meas - a.x
    np.testing.assert_allclose(np.std(noise, axis=0), std, rtol=0.05)
    clean = simulate(build_loop(cfgmod.load(EX1, ["duration_s=0.5"])))
    assert not (a.x == clean.x).all()  # the loop reacts to the noise it is fed
    m = a.document(EX1, True)
    e = a.x[:, 0] - a.x1d
    assert m["tracking_error"]["max_abs"] == pytest.approx(float(np.max(np.abs(e))), rel=1e-14)  # on the true x


# ------------------------------------------------------------------------------------
# 10, 11: diverging baselines, figures
# ------------------------------------------------------------------------------------
def test_a_diverging_baseline_stops_is_marked_and_leaks_no_warnings(tmp_path: Path) -> None:
    from sccdc_controller.study import compare

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no numpy overflow warning may reach the user
        compare(FLEX, ["sccdc", "rfc"], [*FLEX_HAND, "plant.u_max=null", "reference.fade_s=1"], tmp_path / "cmp")
    rows = {r["controller"]: r for r in json.loads((tmp_path / "cmp" / "summary.json").read_text())["controllers"]}
    assert rows["rfc"]["diverged"] is not None and rows["rfc"]["diverged"]["t"] < 10.0
    assert rows["sccdc"]["ok"] is True
    assert "diverged at t = " in (tmp_path / "cmp" / "summary.md").read_text()


def test_a_channel_without_observer_gets_no_estimate_figure(tmp_path: Path) -> None:
    from sccdc_controller.study import compare

    compare(EX1, ["sccdc"], ["duration_s=0.2", "eso.kind=[none,eso2]", "eso.omega=[0,1000]"], tmp_path / "cmp")
    names = sorted(p.name for p in (tmp_path / "cmp").glob("fig*.png"))
    assert not any("x1_estimate" in n or "d1_estimate" in n for n in names), names
    assert any("x2_estimate" in n for n in names) and any("input" in n for n in names)


# ------------------------------------------------------------------------------------
# 13. smaller points
# ------------------------------------------------------------------------------------
def test_a_number_is_an_expression_and_eso3_on_channel_1_is_explained(capsys: pytest.CaptureFixture[str]) -> None:
    code, text = _run(["check", EX1, "--duration", "0.1", "--set", "reference.x1d=0"], capsys)
    assert code in (0, 1) and "config error" not in text
    code, text = _run(["check", EX1, "--set", "eso.kind=[eso3,eso2]"], capsys)
    assert code == 2 and "channel 1 has none" in text


def test_strict_feedback_messages_name_the_channel_own_range(capsys: pytest.CaptureFixture[str]) -> None:
    cfg = make_config(chain_params(3, **{"plant.G": ["0", "x3", "0"]}))
    with pytest.raises(cfgmod.ConfigError, match=r"channel 2 may use x1..x2 and the constants"):
        build_loop(cfg)


def test_check_takes_a_duration_and_a_dt(capsys: pytest.CaptureFixture[str]) -> None:
    code, text = _run(["check", EX1, "--duration", "0.5", "--dt", "2e-4"], capsys)
    assert code == 0 and "over the run" in text


def test_results_table_reads_as_values_not_ratios(capsys: pytest.CaptureFixture[str]) -> None:
    code, text = _run(["simulate", EX1, "--controller", "sccdc", "--duration", "0.1"], capsys)
    assert code == 0
    assert "max |x1| (k_c = 1)" in text and " = 0.402 k_c, 0 violations" in text
