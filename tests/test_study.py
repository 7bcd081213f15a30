"""compare, report and sweep: their figures agree with the individual runs they summarise."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from sccdc_controller import cli
from sccdc_controller.core import config as cfgmod
from sccdc_controller.core.simulate import build_loop, simulate
from sccdc_controller.study import compare
from sccdc_controller.sweep import draw, sweep

from conftest import EXAMPLES, ROOT


def test_compare_summary_holds_the_figures_of_each_runs_own_series(tmp_path: Path) -> None:
    """The summary against numbers computed here from each run's saved series (not its metrics code)."""
    config = str(EXAMPLES / "example2.yaml")
    sets = ["duration_s=0.6"]
    compare(config, ["sccdc", "fnrcdc", "pi"], sets, tmp_path / "cmp")
    summary = json.loads((tmp_path / "cmp" / "summary.json").read_text())
    k_c = np.array([1.0, 10.0, 10.0])
    for row in summary["controllers"]:
        out = tmp_path / row["controller"]
        assert cli.main(["simulate", config, "--controller", row["controller"], "--set", sets[0],
                         "--out", str(out)]) == 0
        s = np.load(out / "series.npz")
        assert int(s["stride"]) == 1  # every sample kept: the numbers below are exact
        e = s["x"][:, 0] - s["x1d"]
        steady = s["t"] >= 0.3 - 1e-12
        tr = row["tracking"]
        assert tr["max_abs_steady"] == pytest.approx(float(np.max(np.abs(e[steady]))), rel=1e-14)
        assert tr["rms_steady"] == pytest.approx(float(np.sqrt(np.mean(e[steady] ** 2))), rel=1e-12)
        assert tr["max_abs"] == pytest.approx(float(np.max(np.abs(e))), rel=1e-14)
        assert row["u_max_abs"] == pytest.approx(float(np.max(np.abs(s["u"]))), rel=1e-14)
        ratio = np.abs(s["x"]) / k_c
        for i, st in enumerate(row["states"]):
            assert st["violations"] == int(np.count_nonzero(ratio[:, i] > 1.0))
            assert st["max_ratio"] == pytest.approx(float(np.max(ratio[:, i])), rel=1e-14)
    # the paper's Figs. 8-15 for Example 2 (tracking, 3 states, 2 observed disturbances, z, states) and u
    figs = sorted(p.name for p in (tmp_path / "cmp").glob("fig*.png"))
    assert [f[:5] for f in figs] == [f"fig{k:02d}" for k in range(8, 17)]


def test_the_regenerate_command_of_a_summary_reproduces_it(tmp_path: Path) -> None:
    import shlex

    first = tmp_path / "first"
    compare(str(EXAMPLES / "example1.yaml"), ["sccdc", "flc"], ["duration_s=0.2", "flc.k=[150,250]"], first)
    doc = json.loads((first / "summary.json").read_text())
    assert f"`{doc['command']}`" in (first / "summary.md").read_text()
    argv = shlex.split(doc["command"])
    assert argv[0] == "bin/sccdc"
    again = tmp_path / "again"
    argv[argv.index("--out") + 1] = str(again)
    assert cli.main(argv[1:]) == 0
    rerun = json.loads((again / "summary.json").read_text())
    assert rerun["controllers"] == doc["controllers"]


def test_compare_refuses_the_printed_sccdc_gains_with_the_reason(tmp_path: Path) -> None:
    compare(str(EXAMPLES / "example1.yaml"), ["sccdc"],
            ["sccdc.b=[3,0.1]", "sccdc.L=[0.5,50]", "eso.omega=[200,300]", "duration_s=0.1"], tmp_path)
    row = json.loads((tmp_path / "summary.json").read_text())["controllers"][0]
    assert row["refused"].startswith("refused as infeasible: condition (2)")
    assert "refused as infeasible" in (tmp_path / "summary.md").read_text()


def test_report_on_a_golden_bag_gives_the_offline_metrics_and_figures(tmp_path: Path) -> None:
    pytest.importorskip("rclpy", reason="needs the workspace environment (bin/test)")
    bag = ROOT / "tests" / "data" / "example1_sccdc"
    assert cli.main(["report", str(bag), "--out", str(tmp_path)]) == 0
    m = json.loads((tmp_path / "metrics.json").read_text())
    run = json.loads((bag / "run.json").read_text())
    cfg_file = tmp_path / "cfg.yaml"
    cfg_file.write_text(run["config_text"])
    cfg = cfgmod.load(cfg_file, [f"duration_s={run['duration_s']!r}"])
    res = simulate(build_loop(cfg, "sccdc"))
    e = res.x[:, 0] - res.x1d
    steady = res.t >= cfg.duration_s / 2 - 1e-12
    assert m["tracking_error"]["max_abs_steady"] == pytest.approx(float(np.max(np.abs(e[steady]))), abs=1e-12)
    assert m["u_max_abs"] == pytest.approx(float(np.max(np.abs(res.u))), rel=1e-12)
    assert len(list(tmp_path.glob("fig*.png"))) == 8


def _rows(out: Path) -> dict[int, dict]:
    return {r["seed"]: r for r in map(json.loads, (out / "runs.jsonl").read_text().splitlines())}


def test_sweep_draws_are_reproducible_by_seed_and_mismatch_only_the_plant(tmp_path: Path) -> None:
    config = str(EXAMPLES / "example1.yaml")
    sets = ["sweep.duration_s=0.3"]
    first = tmp_path / "first"
    first.mkdir()
    doc = sweep(config, sets, "sccdc", 3, 7, 1, first)
    rows = _rows(first)
    alone = tmp_path / "alone"
    alone.mkdir()
    sweep(config, sets, "sccdc", 1, 8, 1, alone)
    assert _rows(alone)[8] == rows[8]  # run 8 alone is run 8 of the study, to the bit
    # the printed rerun command, sets included, reproduces the worst case
    import shlex

    argv = shlex.split(doc["rerun_worst"])
    assert cli.main([*argv[1:], "--workers", "1", "--out", str(tmp_path / "rerun")]) == 0
    rerun = json.loads((tmp_path / "rerun" / "sweep.json").read_text())
    assert rerun["worst"]["min_margin"] == doc["worst"]["min_margin"]
    assert doc["runs"] == 3 and doc["ran"] + doc["refused"] == 3
    cfg = cfgmod.load(config, sets)
    d = draw(cfg, 8)
    lo_hi = {k: tuple(v) for k, v in cfg.params.items() if k.startswith("sweep.constants.")}
    for name, value in d.constants.items():
        rng = lo_hi.get(f"sweep.constants.{name}")
        if rng is not None:
            assert min(rng) <= value <= max(rng)
        else:
            assert value == cfg.plant.constants[name]


def test_a_resumed_sweep_reruns_only_what_is_missing_and_equals_an_uninterrupted_one(tmp_path: Path) -> None:
    config = str(EXAMPLES / "example1.yaml")
    sets = ["sweep.duration_s=0.2"]
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    whole.mkdir()
    cut.mkdir()
    sweep(config, sets, "sccdc", 4, 1, 1, whole)
    lines = (whole / "runs.jsonl").read_text().splitlines()
    # as a kill leaves it: two whole rows, the third cut mid-line
    (cut / "runs.jsonl").write_text(lines[0] + "\n" + lines[1] + "\n" + lines[2][: len(lines[2]) // 2])
    doc = sweep(config, sets, "sccdc", 4, 1, 1, cut, resume=True)
    assert doc["resumed_from_disk"] == 2
    text = (cut / "runs.jsonl").read_text().splitlines()
    assert text[2] == lines[2][: len(lines[2]) // 2]  # the cut line stays (readers skip it)
    rerun = {r["seed"]: r for r in map(json.loads, text[:2] + text[3:])}  # none glued to the cut line
    assert len(text) == 5 and rerun == _rows(whole)


def test_sweep_refuses_initial_states_outside_the_feasible_set_naming_the_condition_and_numbers(
        tmp_path: Path) -> None:
    # x1(0) = 0.55 puts |z1(0)| = 0.55 beyond L1 = 0.5: condition (2) fails, the run is refused
    doc = sweep(str(EXAMPLES / "example1.yaml"),
                ["sweep.x0_lo=[0.55,20]", "sweep.x0_hi=[0.56,20]", "sweep.duration_s=0.1"], "sccdc", 2, 1, 1,
                tmp_path)
    assert doc["refused"] == 2 and doc["ran"] == 0 and doc["runs_with_violations"] == 0
    assert doc["refused_by_condition"] == {"condition (2)": 2}
    reason = doc["refusal_examples"][0]["reason"]
    assert "|z1(0)| = |x1(0) - x1d(0)| = 0.55" in reason and "is not < L1 = 0.5" in reason
    assert doc["figures"] == [] and not (tmp_path / "sweep_margins.png").exists()


def test_plant_parameter_mismatch_changes_the_plant_not_the_controller() -> None:
    cfg = cfgmod.load(EXAMPLES / "example1.yaml", ["duration_s=0.2"])
    nominal = simulate(build_loop(cfg, "sccdc"))
    loop = build_loop(cfg, "sccdc")
    loop.truth_constants = tuple(2.0 * cfg.plant.constants[c] if c == "A1" else cfg.plant.constants[c]
                                 for c in loop.plant.constant_names)
    mismatched = simulate(loop)
    # the true plant's d1 is doubled, the controller's model is not: the same first command
    # (same x(0), same observer state), then a different trajectory
    assert mismatched.u[0] == nominal.u[0]
    np.testing.assert_allclose(mismatched.delta[:, 0], 2.0 * nominal.delta[:, 0], rtol=1e-12, atol=1e-12)
    assert np.max(np.abs(mismatched.x - nominal.x)) > 1e-6
