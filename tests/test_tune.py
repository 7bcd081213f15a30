"""sccdc tune: it finds feasible gains from an infeasible start, its outputs reproduce, it resumes."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from sccdc_controller import cli
from sccdc_controller.core import config as cfgmod
from sccdc_controller.core.errors import BarrierCrossedError
from sccdc_controller.core.simulate import build_loop, simulate
from sccdc_controller.core.tuning import L_FRACTION_LO, evaluate, place_barriers, search_space
from sccdc_controller.examples import chain_params, make_config, params_yaml

# b = 1 makes the BLF damping of alpha1, b1 omega1^2 z1 / (2 (L1^2 - z1^2)), about 8 at t = 0,
# so |z2(0)| is far beyond L2 = 3: the start is refused by condition (2)
INFEASIBLE = {"sccdc.b": [1.0, 1.0], "duration_s": 2.0}


def _config(tmp_path: Path, **over: Any) -> str:
    path = tmp_path / "chain.yaml"
    path.write_text(params_yaml(chain_params(2, **{**INFEASIBLE, **over}), "a second-order chain for tune"),
                    encoding="utf-8")
    return str(path)


def _summary(out: Path) -> dict[str, Any]:
    doc: dict[str, Any] = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    return doc


def test_the_start_is_infeasible_by_condition_2(tmp_path: Path) -> None:
    loop = build_loop(cfgmod.load(_config(tmp_path)), "sccdc")
    with pytest.raises(BarrierCrossedError) as err:
        loop.law.compute(0.0, loop.x0, loop.q0)
    assert err.value.index == 2


def test_tune_finds_feasible_gains_from_an_infeasible_start_and_tuned_yaml_reproduces_them(tmp_path: Path) -> None:
    config = _config(tmp_path)
    out = tmp_path / "tune"
    rc = cli.main(["tune", config, "--trials", "30", "--workers", "1", "--robust", "3", "--seed", "3",
                   "--out", str(out)])
    assert rc == 0
    doc = _summary(out)
    assert "refused" in doc["start"] and "condition (2)" in doc["start"]["refused"]
    assert doc["trials"] == 30 and doc["feasible_trials"] >= 1 and doc["robust_draws"] == 3
    for name in ("tuned.yaml", "history.png", "tuned_vs_start.png", "study.db"):
        assert (out / name).stat().st_size > 0
    tuned = out / "tuned.yaml"
    text = tuned.read_text(encoding="utf-8")
    assert text.startswith("# Tuned by `sccdc tune`") and "# a second-order chain for tune" in text
    assert cli.main(["check", str(tuned)]) == 0
    assert cli.main(["simulate", str(tuned), "--controller", "sccdc", "--out", str(tmp_path / "sim"),
                     "--json", str(tmp_path / "m.json")]) == 0
    again = json.loads((tmp_path / "m.json").read_text(encoding="utf-8"))
    best = doc["best"]
    # the very numbers: the tuned file holds the values the best trial ran, float for float
    assert again["tracking_error"] == best["tracking_error"]
    assert again["u_max_abs"] == best["u_max_abs"]
    assert [s["max_abs"] for s in again["states"]] == [s["max_abs"] for s in best["states"]]
    cfg = cfgmod.load(str(tuned))
    for key, values in doc["best_values"].items():
        assert list(cfg.params[key]) == values
    # the tuned barriers lie inside the valid region of the issue: L1 <= k_c1 - rho0, L_i <= k_ci
    rho0 = 0.2
    assert 0 < cfg.sccdc.L[0] <= cfg.plant.k_c[0] - rho0 and cfg.sccdc.L[1] <= cfg.plant.k_c[1]
    assert cfg.eso.omega[0] * cfg.dt_s <= 0.5


def test_resume_continues_the_same_study(tmp_path: Path) -> None:
    config = _config(tmp_path)
    out = tmp_path / "tune"
    args = ["tune", config, "--trials", "6", "--workers", "1", "--seed", "5", "--out", str(out)]
    cli.main(args)
    import optuna

    def trials() -> list[Any]:
        study = optuna.load_study(study_name="sccdc-tune", storage=f"sqlite:///{out / 'study.db'}")
        return study.get_trials(deepcopy=False)

    first = [(t.number, t.params) for t in trials()]
    cli.main([*args, "--resume"])
    after = trials()
    assert len(after) == 12 and _summary(out)["trials"] == 12
    assert [(t.number, t.params) for t in after[:6]] == first
    # resuming with other settings is refused, naming them
    assert cli.main([*args, "--resume", "--robust", "2"]) == 2


@pytest.mark.parametrize(("extra", "code", "words"), [
    (["--fix", "sccdc.k,sccdc.b", "--fix", "sccdc.L", "--fix", "eso.omega"], 2, "nothing to tune"),
    (["--fix", "sccdc.q"], 2, "expected some of"),
    (["--trials", "0"], 2, "--trials 0"),
    (["--u-max", "-1"], 2, "--u-max"),
    (["--u-max", "1e-9"], 1, "input limit"),
])
def test_tune_bad_input_follows_the_exit_code_contract(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                       extra: list[str], code: int, words: str) -> None:
    rc = cli.main(["tune", _config(tmp_path), "--trials", "4", "--workers", "1", "--out", str(tmp_path / "t"),
                   *extra])
    assert rc == code
    captured = capsys.readouterr()
    assert words in captured.out + captured.err
    assert "Traceback" not in captured.out + captured.err


def test_a_start_no_barrier_can_hold_is_a_bad_result_before_any_trial(tmp_path: Path,
                                                                      capsys: pytest.CaptureFixture[str]) -> None:
    # |z1(0)| = |0.9 - 0| is beyond k_c1 - rho0 = 0.8: no L1 holds condition (2)
    rc = cli.main(["tune", _config(tmp_path, **{"plant.x0": [0.9, 0.1]}), "--trials", "4", "--out",
                   str(tmp_path / "t")])
    assert rc == 1
    assert "condition (2) fails for every L1" in capsys.readouterr().err
    assert not (tmp_path / "t" / "study.db").exists()


def test_placed_barriers_hold_condition_2_with_the_full_law(tmp_path: Path) -> None:
    """Against the law's own barrier-checked evaluation: L_i is above |z_i(0)| and below its top."""
    cfg = make_config(chain_params(3, **{"sccdc.b": [1e-3, 1e-2, 1e-1]}))
    loop = build_loop(cfg, "sccdc")
    space = search_space(cfg, loop)
    assert space.top is not None
    rng = np.random.default_rng(0)
    placed_any = 0
    for _ in range(20):
        fractions = rng.uniform(L_FRACTION_LO, 1.0, 3)
        gains = {"sccdc.k": list(rng.uniform(1.0, 10.0, 3)), "sccdc.L": list(space.top)}
        tcfg = cfg.with_values(gains, "test")
        L, violation, why = place_barriers(loop, tcfg, space, fractions)
        if L is None:
            assert violation > 0 and "condition (2)" in why
            continue
        placed_any += 1
        run = cfg.with_values({**gains, "sccdc.L": L}, "test")
        law = build_loop(run, "sccdc").law
        out = law.compute(0.0, loop.x0, loop.q0)  # raises if any |z_i(0)| >= L_i
        z = law.layout.z(out)
        for i in range(3):
            assert abs(z[i]) < L[i] <= space.top[i] * (1 + 1e-15)
            room = space.top[i] - abs(z[i])
            assert L[i] == pytest.approx(abs(z[i]) + fractions[i] * room, rel=1e-12)
    assert placed_any >= 10


def test_a_pruned_run_reports_a_lower_bound_of_the_full_runs_steady_error() -> None:
    # the check comes a chunk of 8192 samples at a time: 40 000 samples give it four chances
    cfg = make_config(chain_params(2, duration_s=4.0, dt_s=1e-4))
    full = simulate(build_loop(cfg, "sccdc"))
    e_full = full.metrics.e_steady_max.get(0)
    assert e_full is not None and e_full > 0
    part = simulate(build_loop(cfg, "sccdc"), stop_steady_above=e_full / 10)
    assert part.stopped is not None and part.stopped.startswith("stopped: steady")
    e_part = part.metrics.e_steady_max.get(0)
    assert e_part is not None and e_full / 10 < e_part <= e_full
    assert part.steps < full.steps


def test_evaluate_refuses_a_run_past_the_input_limit_with_a_graded_constraint() -> None:
    cfg = make_config(chain_params(2, duration_s=1.0))
    loop = build_loop(cfg, "sccdc")
    u_peak = simulate(loop).document("x", True)["u_max_abs"]
    limits = [u_peak / 4, u_peak / 2]
    evs = [evaluate(loop, cfg, {}, lim, (), None) for lim in limits]
    for ev, lim in zip(evs, limits, strict=True):
        assert not ev.feasible and ev.worst == "input limit" and ev.constraints["input limit"] > 0
        assert ev.metrics is not None and ev.metrics["u_max_abs"] > lim
    ok = evaluate(loop, cfg, {}, u_peak * 1.01, (), None)
    assert ok.feasible and math.isfinite(ok.objective)
