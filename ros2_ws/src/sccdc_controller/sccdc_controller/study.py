"""``sccdc compare`` and ``sccdc report``: the paper's comparison study and its figures.

Every controller runs on the same scenario (offline, or through the ROS stack with a bag
per controller); the summary holds, per controller, tracking errors, the largest
``|x_i|/k_ci``, violation counts, time within 5 % of a bound, ``max |u|`` and the time
saturated, and whether a barrier was crossed, the run diverged or was refused as
infeasible (with the reason). The figures are those of :func:`.plots.comparison_figures`.
"""

from __future__ import annotations

import json
import shlex
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from . import bags
from .core import config as cfgmod
from .core.config import LawName
from .core.errors import BagError, ConfigError, SimulationError
from .core.feasibility import check
from .core.simulate import Loop, SimResult, build_loop, simulate
from .plots import Curve, comparison_figures


@dataclass
class Outcome:
    """One controller's run in a study (``result`` is None when it was refused or failed)."""

    law: LawName
    loop: Loop
    result: SimResult | None
    metrics: dict[str, Any] | None
    refused: str | None

    def curve(self) -> Curve | None:
        if self.result is None:
            return None
        bank = self.loop.observers.bank
        return Curve(self.law, self.result, bank.state_names, tuple(ch.index for ch in bank.channels),
                     self.loop.law.barriers, self.loop.law.uses_disturbance_estimate)


def summary_row(o: Outcome) -> dict[str, Any]:
    """The per-controller figures of ``summary.json``."""
    if o.result is None or o.metrics is None:
        return {"controller": o.law, "refused": o.refused}
    m = o.metrics
    return {
        "controller": o.law,
        "refused": None,
        "ok": m["ok"],
        "tracking": m["tracking_error"],
        "states": [{k: s[k] for k in ("name", "max_ratio", "min_margin", "violations", "near_bound_s")}
                   for s in m["states"]],
        "u_max_abs": m["u_max_abs"],
        "u_limit": m["u_limit"],
        "u_saturated_s": m["u_saturated_s"],
        "barrier_crossed": m["barrier_crossed"],
        "diverged": m["diverged"],
        "stopped": m["stopped"],
    }


def run_one(cfg: cfgmod.Config, law: LawName, ros: bool, bag_dir: Path | None, config_path: str,
            sets: Sequence[str], composed: bool = False) -> Outcome:
    loop = build_loop(cfg, law)
    report = check(loop, with_run=False)
    if not report.feasible:
        reason = "; ".join(f"{f.condition}: {f.message}" for f in report.errors())
        return Outcome(law, loop, None, None, f"refused as infeasible: {reason}")
    if ros:
        from . import analysis
        from .runner import run_stack

        assert bag_dir is not None
        bag = bag_dir / f"bag-{law}"
        info = run_stack(config_path, law, cfg.duration_s, cfg.dt_s, bag, list(sets), composed=composed,
                         quiet=True)
        res = analysis.result_from_bag(loop, bag, info["wall_s"], run=info["run"])
    else:
        try:
            res = simulate(loop)
        except SimulationError as exc:
            return Outcome(law, loop, None, None, f"the run failed: {exc}")
    m = res.document(config_path, True)
    return Outcome(law, loop, res, m, None)


def compare(config_path: str, laws: Sequence[LawName], sets: Sequence[str], out: Path,
            ros: bool = False, composed: bool = False, with_figures: bool = True) -> list[Outcome]:
    """Run every law on the scenario of ``config_path``; write summary and figures to ``out``."""
    cfg = cfgmod.load(config_path, sets)
    out.mkdir(parents=True, exist_ok=True)  # the command line checked it is new or empty
    outcomes = []
    how = ("ROS stack, one process" if composed else "ROS stack, 3 processes") if ros else "offline"
    for i, law in enumerate(laws, start=1):
        print(f"[{i}/{len(laws)}] {law}: {how} ...", file=sys.stderr, flush=True)
        outcomes.append(run_one(cfg, law, ros, out if ros else None, config_path, sets, composed))
    flags = (["--ros", "--composed"] if composed else ["--ros"]) if ros else []
    command = shlex.join(["bin/sccdc", "compare", config_path, "--controllers", ",".join(laws), *flags,
                          *cfgmod.set_args(sets), "--out", shown(out)])
    write_summary(outcomes, cfg, config_path, sets, out, command)
    if with_figures:
        comparison_figures([c for o in outcomes if (c := o.curve()) is not None], cfg, out, Path(config_path).stem)
    return outcomes


def shown(path: Path) -> str:
    """``path`` relative to the working directory when inside it: a command to copy."""
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def write_summary(outcomes: Sequence[Outcome], cfg: cfgmod.Config, config_path: str,
                  sets: Sequence[str], out: Path, command: str) -> dict[str, Any]:
    """``summary.json`` and ``summary.md``; ``command`` is the one that regenerates them."""
    rows = [summary_row(o) for o in outcomes]
    doc = {"config": config_path, "sets": list(sets), "duration_s": cfg.duration_s, "dt_s": cfg.dt_s,
           "u_limit": cfg.plant.u_max, "command": command, "controllers": rows}
    (out / "summary.json").write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    (out / "summary.md").write_text(summary_markdown(doc), encoding="utf-8")
    return doc


def _g(v: float | None) -> str:
    return "-" if v is None else f"{v:.3g}"


def summary_markdown(doc: dict[str, Any]) -> str:
    limit = "" if doc.get("u_limit") is None else f"; actuator limit |u| <= {doc['u_limit']:g}"
    lines = [
        f"# Comparison on {doc['config']}",
        "",
        f"{doc['duration_s']:g} s at dt = {doc['dt_s']:g} s; steady = t >= {doc['duration_s'] / 2:g} s{limit}. "
        f"Regenerate: `{doc['command']}`.",
        "",
        "| controller | steady max \\|e\\| | steady rms e | whole max \\|e\\| | whole rms e | "
        "max \\|x_i\\|/k_ci | violations | within 5 % of a bound [s] | max \\|u\\| | saturated [s] | outcome |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in doc["controllers"]:
        if r["refused"]:
            lines.append(f"| {r['controller']} | {r['refused'][:300]} ||||||||||")
            continue
        tr = r["tracking"]
        ratios = ", ".join(_g(s["max_ratio"]) for s in r["states"])
        viol = ", ".join(str(s["violations"]) for s in r["states"])
        near = ", ".join(f"{s['near_bound_s']:.3g}" for s in r["states"])
        if r.get("stopped"):
            outcome = str(r["stopped"])[:200]
        elif r["diverged"] is not None:
            outcome = f"diverged at t = {r['diverged']['t']:.4g} s"
        elif r["barrier_crossed"] is not None:
            outcome = f"z{r['barrier_crossed']['i']} crossed its barrier at t = {r['barrier_crossed']['t']:.4g} s"
        else:
            outcome = "ok" if r["ok"] else "constraint violated"
        lines.append(f"| {r['controller']} | {_g(tr['max_abs_steady'])} | {_g(tr['rms_steady'])} | "
                     f"{_g(tr['max_abs'])} | {_g(tr['rms'])} | {ratios} | {viol} | {near} | "
                     f"{_g(r['u_max_abs'])} | {r['u_saturated_s']:.3g} | {outcome} |")
    return "\n".join(lines) + "\n"


def load_run_description(bag: Path) -> tuple[dict[str, Any], cfgmod.Config]:
    """A bag's ``run.json`` and the config it describes, both checked (size, YAML budgets, schema)."""
    meta_path = bag / "run.json"
    if not meta_path.exists():
        raise BagError(f"{meta_path}: missing; `sccdc report` needs the run description the recorder's runner "
                       "writes beside the splits")
    meta = bags.read_json(meta_path, "run description")
    for key, kind in (("config_text", str), ("controller", str), ("sets", list), ("duration_s", (int, float))):
        if not isinstance(meta.get(key), kind):
            raise BagError(f"{meta_path}: {key!r} is missing or not a {getattr(kind, '__name__', 'number')}")
    if meta["controller"] not in cfgmod.LAWS:
        raise BagError(f"{meta_path}: controller {meta['controller']!r:.50} is not one of {', '.join(cfgmod.LAWS)}")
    if not all(isinstance(s, str) for s in meta["sets"]):
        raise BagError(f"{meta_path}: sets must be NAME=VALUE strings")
    try:
        cfg = cfgmod.from_text(meta["config_text"], f"{meta_path} (config_text)",
                               [*meta["sets"], f"duration_s={meta['duration_s']!r}"])
    except ConfigError as exc:
        raise BagError(f"{meta_path}: its config is invalid: {exc}") from None
    return meta, cfg


def report(bag: str | Path, out: Path) -> dict[str, Any]:
    """Metrics and figures of one recorded run, its ``run.json`` checked against the data."""
    from . import analysis

    bag = Path(bag)
    meta, cfg = load_run_description(bag)
    loop = build_loop(cfg, meta["controller"])
    res = analysis.result_from_bag(loop, bag, 0.0, run=meta)
    out.mkdir(parents=True, exist_ok=True)
    rec = analysis.recording_summary(bag) or {}
    if meta.get("ended") == "stopped" or rec.get("stopped"):
        res.stopped = f"stopped by the supervisor: {rec.get('stopped') or 'see recording.json'}"
    m = res.document(str(meta.get("config", "")), True)
    o = Outcome(meta["controller"], loop, res, m, None)
    command = shlex.join(["bin/sccdc", "report", shown(Path(bag)), "--out", shown(out)])
    (out / "config.yaml").write_text(meta["config_text"], encoding="utf-8")
    doc = write_summary([o], cfg, str(meta.get("config", "")), meta["sets"], out, command)
    (out / "metrics.json").write_text(json.dumps(m, indent=2) + "\n", encoding="utf-8")
    curve = o.curve()
    comparison_figures([curve] if curve else [], cfg, out, f"{Path(str(meta.get('config', 'run'))).stem} "
                       f"(bag {bag.name})")
    return doc
