"""``sccdc compare`` and ``sccdc report``: the paper's comparison study and its figures.

Every controller runs on the same scenario (offline, or through the ROS stack with a bag
per controller); the summary holds, per controller, tracking errors, the largest
``|x_i|/k_ci``, violation counts, time within 5 % of a bound, ``max |u|``, and whether a
barrier was crossed or the run was refused as infeasible (with the reason). The figures
are the paper's for the example, numbered from ``report.first_figure``:

1. reference and tracking errors of all controllers            (paper Figs. 1, 8)
2. per state: ``x_i``, its estimate and the estimation error      (Figs. 2-3, 9-11)
3. per observed channel: ``Delta_i``, its estimate and the error  (Figs. 4-5, 12-13)
4. ``z_i`` of SCCDC with their barriers                         (Figs. 6, 14)
5. the states of SCCDC and FNRCDC with the constraint bands     (Figs. 7, 15)
"""

from __future__ import annotations

import json
import shlex
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .core import config as cfgmod
from .core.errors import SimulationError
from .core.feasibility import check
from .core.simulate import SimResult, Stack, build_stack, metrics, simulate
from .plots import barrier_lines, constraint_band, finish_panel

NEAR_BOUND = 0.05
COLORS = {"sccdc": "tab:blue", "fnrcdc": "tab:orange", "flc": "tab:green", "rfc": "tab:red", "pi": "tab:purple"}


@dataclass
class Outcome:
    """One controller's run in a study (``result`` is None when it was refused)."""

    law: str
    stack: Stack
    result: SimResult | None
    metrics: dict[str, Any] | None
    refused: str | None


def summary_row(o: Outcome, cfg: cfgmod.Config) -> dict[str, Any]:
    """The per-controller figures of ``summary.json``."""
    if o.result is None or o.metrics is None:
        return {"controller": o.law, "refused": o.refused}
    res, m = o.result, o.metrics
    k_c = np.array(cfg["plant.k_c"], dtype=float)
    ratio = np.abs(res.x) / k_c if len(res.t) else np.zeros((0, len(k_c)))
    e = res.x[:, 0] - res.x1d
    te = m["tracking_error"]
    return {
        "controller": o.law,
        "refused": None,
        "tracking": {
            "max_abs": te["max_abs"], "rms": float(np.sqrt(np.mean(e**2))) if e.size else None,
            "max_abs_steady": te["max_abs_steady"], "rms_steady": te["rms_steady"],
            "steady_from_s": te["steady_from_s"],
        },
        "states": [
            {"name": f"x{i + 1}", "max_ratio": float(np.max(ratio[:, i])) if len(res.t) else None,
             "violations": int(np.count_nonzero(ratio[:, i] > 1.0)),
             "near_bound_s": float(np.count_nonzero(ratio[:, i] >= 1.0 - NEAR_BOUND) * cfg.dt_s)}
            for i in range(len(k_c))
        ],
        "u_max_abs": m["u_max_abs"],
        "barrier_crossed": m["barrier_crossed"],
    }


def run_one(cfg: cfgmod.Config, law: str, ros: bool, bag_dir: Path | None, config_path: str,
            sets: Sequence[str], composed: bool = False) -> Outcome:
    stack = build_stack(cfg, law)
    report = check(stack, with_run=False)
    if not report.feasible:
        reason = "; ".join(f"{f.condition}: {f.message}" for f in report.findings if f.level == "error")
        return Outcome(law, stack, None, None, f"refused as infeasible: {reason}")
    if ros:
        from . import analysis
        from .runner import run_stack

        assert bag_dir is not None
        bag = bag_dir / f"bag-{law}"
        info = run_stack(config_path, law, cfg.duration_s, cfg.dt_s, bag, list(sets), composed=composed,
                         quiet=True)
        res = analysis.result_from_bag(stack, bag, info["wall_s"])
    else:
        try:
            res = simulate(stack)
        except SimulationError as exc:
            return Outcome(law, stack, None, None, f"the run failed: {exc}")
    m = metrics(stack, res, cfg.duration_s, config_path, res.barrier_crossed is None)
    return Outcome(law, stack, res, m, None)


def compare(config_path: str, laws: Sequence[str], sets: Sequence[str], out: Path,
            ros: bool = False, composed: bool = False, with_figures: bool = True) -> list[Outcome]:
    """Run every law on the scenario of ``config_path``; write summary and figures to ``out``."""
    cfg = cfgmod.load(config_path, sets)
    out.mkdir(parents=True, exist_ok=True)
    outcomes = []
    how = ("ROS stack, one process" if composed else "ROS stack, 3 processes") if ros else "offline"
    for i, law in enumerate(laws, start=1):
        print(f"[{i}/{len(laws)}] {law}: {how} ...", file=sys.stderr, flush=True)
        outcomes.append(run_one(cfg, law, ros, out if ros else None, config_path, sets, composed))
    flags = (["--ros", "--composed"] if composed else ["--ros"]) if ros else []
    command = shlex.join(["bin/sccdc", "compare", config_path, "--controllers", ",".join(laws), *flags,
                          *cfgmod.set_args(sets), "--out", _shown(out)])
    write_summary(outcomes, cfg, config_path, sets, out, command)
    if with_figures:
        figures(outcomes, cfg, out, Path(config_path).stem)
    return outcomes


def _shown(path: Path) -> str:
    """``path`` relative to the working directory when inside it: a command to copy."""
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def write_summary(outcomes: Sequence[Outcome], cfg: cfgmod.Config, config_path: str,
                  sets: Sequence[str], out: Path, command: str) -> dict[str, Any]:
    """``summary.json`` and ``summary.md``; ``command`` is the one that regenerates them."""
    rows = [summary_row(o, cfg) for o in outcomes]
    doc = {"config": config_path, "sets": list(sets), "duration_s": cfg.duration_s, "dt_s": cfg.dt_s,
           "command": command, "controllers": rows}
    (out / "summary.json").write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    (out / "summary.md").write_text(summary_markdown(doc), encoding="utf-8")
    return doc


def _g(v: float | None) -> str:
    return "-" if v is None else f"{v:.3g}"


def summary_markdown(doc: dict[str, Any]) -> str:
    lines = [
        f"# Comparison on {doc['config']}",
        "",
        f"{doc['duration_s']:g} s at dt = {doc['dt_s']:g} s; steady = t >= "
        f"{doc['duration_s'] / 2:g} s. Regenerate: `{doc['command']}`.",
        "",
        "| controller | steady max \\|e\\| | steady rms e | whole max \\|e\\| | whole rms e | "
        "max \\|x_i\\|/k_ci | violations | within 5 % of a bound [s] | max \\|u\\| | barrier crossed |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in doc["controllers"]:
        if r["refused"]:
            lines.append(f"| {r['controller']} | {r['refused'][:300]} |||||||||")
            continue
        tr = r["tracking"]
        ratios = ", ".join(f"{s['max_ratio']:.3f}" for s in r["states"])
        viol = ", ".join(str(s["violations"]) for s in r["states"])
        near = ", ".join(f"{s['near_bound_s']:.3g}" for s in r["states"])
        bc = "no" if r["barrier_crossed"] is None else (
            f"z{r['barrier_crossed']['i']} at t = {r['barrier_crossed']['t']:.4g} s")
        lines.append(f"| {r['controller']} | {_g(tr['max_abs_steady'])} | {_g(tr['rms_steady'])} | "
                     f"{_g(tr['max_abs'])} | {_g(tr['rms'])} | {ratios} | {viol} | {near} | "
                     f"{_g(r['u_max_abs'])} | {bc} |")
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------------------
# figures
# ------------------------------------------------------------------------------------
def _estimate_of_state(stack: Stack, res: SimResult, i: int) -> np.ndarray | None:
    names = stack.bank.state_names
    name = f"xh{i + 1}"
    return res.q[:, names.index(name)] if name in names else None


def figures(outcomes: Sequence[Outcome], cfg: cfgmod.Config, out: Path, title: str) -> list[Path]:
    """The paper's figures for this example from the runs that were not refused."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ran = [o for o in outcomes if o.result is not None and len(o.result.t)]
    if not ran:
        return []
    n = cfg.n
    k_c = [float(v) for v in cfg["plant.k_c"]]
    units = [f" [{u}]" if u else "" for u in cfg["plant.units"]]
    rate = [f" [{u}/s]" if u else " [1/s]" for u in cfg["plant.units"]]
    number = int(cfg["report.first_figure"])
    paths: list[Path] = []

    def save(fig: Any, stem: str) -> None:
        nonlocal number
        path = out / f"fig{number:02d}_{stem}.png"
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
        number += 1

    observed = [o for o in ran if o.law in ("sccdc", "fnrcdc")] or ran[:1]

    # 1. tracking
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    axes[0].plot(ran[0].result.t, ran[0].result.x1d, "k", label="x1d")  # type: ignore[union-attr]
    axes[0].set_ylabel(f"x1d{units[0]}")
    axes[0].legend(loc="upper right")
    steady = 0.0
    for o in ran:
        r = o.result
        assert r is not None
        e = r.x[:, 0] - r.x1d
        axes[1].plot(r.t, e, color=COLORS.get(o.law), label=o.law.upper(), lw=1)
        half = r.t >= r.t[-1] / 2
        steady = max(steady, float(np.max(np.abs(e[half]))) if np.any(half) else 0.0)
    axes[1].set_yscale("symlog", linthresh=max(steady / 10, 1e-6))
    axes[1].set_ylabel(f"tracking error x1 - x1d{units[0]} (symlog)")
    axes[1].set_xlabel("t [s]")
    axes[1].legend(loc="upper right", ncol=len(ran), fontsize=8)
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.suptitle(f"{title}: desired trajectory and tracking errors")
    save(fig, "tracking")

    def finish_estimate(fig: Any, axes: Any, top: str, error: str, linthresh: float, suptitle: str,
                        name: str) -> None:
        """A quantity and its estimate above, the estimation error (symlog) below."""
        axes[0].set_ylabel(top)
        axes[0].legend(loc="upper right", fontsize=8)
        axes[1].set_ylabel(error)
        axes[1].set_yscale("symlog", linthresh=linthresh)
        axes[1].set_xlabel("t [s]")
        for ax in axes:
            ax.grid(alpha=0.3)
        fig.suptitle(suptitle)
        save(fig, name)

    # 2. states and their estimates
    for i in range(n):
        fig, axes = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
        for o in observed:
            r = o.result
            assert r is not None
            xh = _estimate_of_state(o.stack, r, i)
            axes[0].plot(r.t, r.x[:, i], color=COLORS.get(o.law), label=f"x{i + 1} ({o.law.upper()})")
            if xh is not None:
                axes[0].plot(r.t, xh, "--", color=COLORS.get(o.law), label=f"x̂{i + 1} ({o.law.upper()})")
                axes[1].plot(r.t, r.x[:, i] - xh, color=COLORS.get(o.law), label=o.law.upper())
        finish_estimate(fig, axes, f"x{i + 1} and estimate{units[i]}", f"error x{i + 1} - x̂{i + 1}{units[i]}",
                        1e-4, f"{title}: x{i + 1}, its estimate and the estimation error", f"x{i + 1}_estimate")

    # 3. disturbances of observed channels
    channels = [ch.index for ch in ran[0].stack.bank.channels]
    for ch in channels:
        fig, axes = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
        for j, o in enumerate(observed):
            r = o.result
            assert r is not None
            if j == 0:
                axes[0].plot(r.t, r.delta[:, ch - 1], "k", label=f"Delta{ch} (true)")
            axes[0].plot(r.t, r.xe_hat[:, ch - 1], "--", color=COLORS.get(o.law),
                         label=f"xe_hat{ch} ({o.law.upper()})")
            axes[1].plot(r.t, r.delta[:, ch - 1] - r.xe_hat[:, ch - 1], color=COLORS.get(o.law),
                         label=o.law.upper())
        finish_estimate(fig, axes, f"Delta{ch}{rate[ch - 1]}", f"estimation error{rate[ch - 1]}", 1e-2,
                        f"{title}: disturbance of channel {ch}, its ESO estimate and the error", f"d{ch}_estimate")

    # 4. z of SCCDC with barriers
    sc = next((o for o in ran if o.law == "sccdc"), None)
    if sc is not None:
        r = sc.result
        assert r is not None
        barriers = sc.stack.controller.barriers or ()
        fig, axes = plt.subplots(n, 1, figsize=(8, 2.3 * n), sharex=True, squeeze=False)
        for i in range(n):
            ax = axes[i, 0]
            ax.plot(r.t, r.z[:, i], color=COLORS["sccdc"], label=f"z{i + 1}")
            barrier_lines(ax, barriers[i], i)
            finish_panel(ax, f"z{i + 1}{units[i]}")
        axes[-1, 0].set_xlabel("t [s]")
        fig.suptitle(f"{title}: z_i of SCCDC and their barriers")
        save(fig, "z_barriers")

    # 5. states of SCCDC and FNRCDC with constraint bands
    fig, axes = plt.subplots(n, 1, figsize=(8, 2.3 * n), sharex=True, squeeze=False)
    for i in range(n):
        ax = axes[i, 0]
        top = k_c[i]
        for o in observed:
            r = o.result
            assert r is not None
            ax.plot(r.t, r.x[:, i], color=COLORS.get(o.law), label=o.law.upper(), lw=1)
            top = max(top, float(np.max(np.abs(r.x[:, i]))))
        constraint_band(ax, k_c[i], top * 1.05, i)
        finish_panel(ax, f"x{i + 1}{units[i]}")
    axes[-1, 0].set_xlabel("t [s]")
    fig.suptitle(f"{title}: states with their constraints")
    save(fig, "states_constraints")
    return paths


def report(bag: str | Path, out: Path) -> dict[str, Any]:
    """Metrics and figures of one recorded run, rebuilt from the bag's ``run.json``."""
    from . import analysis, bags

    bag = Path(bag)
    meta_path = bag / "run.json"
    if not meta_path.exists():
        raise bags.BagError(f"{meta_path}: missing; `sccdc report` needs the run description the "
                            "recorder's runner writes beside the splits")
    meta = json.loads(meta_path.read_text(encoding="utf-8"))
    out.mkdir(parents=True, exist_ok=True)
    cfg_file = out / "config.yaml"
    cfg_file.write_text(meta["config_text"], encoding="utf-8")
    sets = [*meta["sets"], f"duration_s={meta['duration_s']!r}"]
    cfg = cfgmod.load(cfg_file, sets)
    stack = build_stack(cfg, meta["controller"])
    res = analysis.result_from_bag(stack, bag, 0.0)
    m = metrics(stack, res, cfg.duration_s, meta["config"], res.barrier_crossed is None)
    o = Outcome(meta["controller"], stack, res, m, None)
    command = shlex.join(["bin/sccdc", "report", _shown(Path(bag)), "--out", _shown(out)])
    doc = write_summary([o], cfg, meta["config"], meta["sets"], out, command)
    (out / "metrics.json").write_text(json.dumps(m, indent=2) + "\n", encoding="utf-8")
    figures([o], cfg, out, f"{Path(meta['config']).stem} (bag {bag.name})")
    return doc
