"""``sccdc``: the project's command line.

``sccdc check CONFIG [--controller NAME] [--set NAME=VALUE ...]``
    Feasibility of the configuration (Theorem 1, Assumption 2, sampling); exit 0 when
    feasible, 1 when not, 2 on a bad configuration.
``sccdc simulate CONFIG --controller NAME [--duration S] [--dt S] [--set ...] [--json P] [--out D]``
    Offline sampled-data closed loop; prints a metrics table, writes metrics JSON and,
    with ``--out``, the time series (``series.npz``) and plots.
``sccdc run CONFIG [--controller NAME] [--duration S] [--bag DIR] [--composed] [--json P] [--out D]``
    The closed loop over ROS 2 (lockstep sim time): plant, ESO and controller nodes as
    separate processes plus the recorder; metrics and plots from the recorded bag.
``sccdc bag-info BAG`` / ``sccdc replay BAG [--topics ...] [--rate R]``
    What ``ros2 bag info`` says; republish a bag on its original topics.
``sccdc compare CONFIG [--controllers LIST] [--ros [--composed]] [--out DIR]``
    Every controller on one scenario: ``summary.md``/``summary.json`` and the paper's figures.
``sccdc report BAG --out DIR``
    The same figures and metrics from one recorded bag (needs only ``rosbags``).
``sccdc sweep CONFIG --runs N [--seed S] [--workers W]``
    Monte Carlo robustness study over the ``sweep.*`` ranges of the YAML.
``sccdc params``
    Every parameter with its type, range and description (the names ``--set`` takes).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .core import config as cfgmod
from .core.errors import ConfigError, SimulationError
from .core.feasibility import check
from .core.simulate import build_stack, metrics, save_series, simulate
from .runner import RunError, RunInterruptedError


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("config", help="example YAML (ROS 2 params-file layout)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="NAME=VALUE",
                   help="override a parameter by its dotted name, value as YAML (repeatable); "
                        "see `sccdc params`")


def _progress(duration: float) -> Any:
    if not sys.stderr.isatty():
        return None
    state = {"last": -1}

    def show(t: float) -> None:
        pct = int(100 * t / duration) if duration > 0 else 100
        if pct != state["last"]:
            state["last"] = pct
            print(f"\r  simulating: t = {t:7.3f} / {duration:g} s ({pct:3d} %)", end="", file=sys.stderr)

    return show


def _table(m: dict[str, Any]) -> str:
    te = m["tracking_error"]

    def f(v: float | None) -> str:
        return "-" if v is None else f"{v:.4g}"

    rows = [
        ("controller", m["controller"]),
        ("duration / dt", f"{m['duration_s']:g} s / {m['dt_s']:g} s"),
        ("tracking |e| max (whole run)", f(te["max_abs"])),
        (f"tracking |e| max (t >= {te['steady_from_s']:g} s)", f(te["max_abs_steady"])),
        (f"tracking e rms (t >= {te['steady_from_s']:g} s)", f(te["rms_steady"])),
    ]
    for s in m["states"]:
        rows.append((f"max |{s['name']}| / k_c", f"{f(s['max_abs'])} / {s['bound']:g}"
                     f"  ({s['violations']} violations)"))
    for z in m["z"]:
        bar = "" if z["barrier"] is None else f" / L = {z['barrier']:g}"
        rows.append((f"max |{z['name']}|", f(z["max_abs"]) + bar))
    rows += [
        ("max |u|", f(m["u_max_abs"])),
        ("feasible", str(m["feasible"])),
        ("barrier crossed", "no" if m["barrier_crossed"] is None else json.dumps(m["barrier_crossed"])),
        ("wall time", f"{m['wall_s']:.3f} s"),
    ]
    width = max(len(r[0]) for r in rows)
    return "\n".join(f"  {k:<{width}}  {v}" for k, v in rows)


def cmd_check(args: argparse.Namespace) -> int:
    cfg = cfgmod.load(args.config, args.sets)
    law = args.controller or str(cfg["controller.law"])
    report = check(build_stack(cfg, law))
    print(f"sccdc check {args.config} --controller {law}")
    print(report.text())
    return 0 if report.feasible else 1


def cmd_simulate(args: argparse.Namespace) -> int:
    sets = list(args.sets)
    if args.dt is not None:
        sets.append(f"dt_s={args.dt!r}")
    if args.duration is not None:
        sets.append(f"duration_s={args.duration!r}")
    cfg = cfgmod.load(args.config, sets)
    stack = build_stack(cfg, args.controller)
    report = check(stack, with_run=False)
    for f in report.findings:
        if f.level != "ok":
            print(f"{f.level.upper()}: {f.condition}: {f.message}", file=sys.stderr)
    duration = cfg.duration_s
    res = simulate(stack, duration, progress=_progress(duration))
    if sys.stderr.isatty():
        print(file=sys.stderr)
    feasible = report.feasible and res.barrier_crossed is None
    m = metrics(stack, res, duration, args.config, feasible)
    print(f"sccdc simulate {args.config} --controller {stack.law}")
    print(_table(m))
    print(f"  steps per second            {res.steps / max(res.wall_s, 1e-12):,.0f}")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(m, indent=2) + "\n", encoding="utf-8")
        print(f"metrics written to {args.json}")
    if args.out:
        from .plots import plot_run

        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        save_series(res, str(out / "series.npz"))
        paths = plot_run(res, tuple(cfg["plant.k_c"]), stack.controller.barriers, out,
                         f"{Path(args.config).stem}: {stack.law}")
        print(f"series and plots written to {out}/: series.npz, " + ", ".join(p.name for p in paths))
    if res.barrier_crossed is not None:
        print(f"error: {res.barrier_crossed}", file=sys.stderr)
        return 1
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    import time

    from . import analysis
    from .runner import run_stack

    sets = list(args.sets)
    if args.duration is not None:
        sets.append(f"duration_s={args.duration!r}")
    cfg = cfgmod.load(args.config, sets)
    law = args.controller or str(cfg["controller.law"])
    stack = build_stack(cfg, law)
    report = check(stack, with_run=False)
    if not report.feasible:
        print(report.text())
        return 1
    out = Path(args.out or f"out/{Path(args.config).stem}-{law}")
    bag = Path(args.bag) if args.bag else out / time.strftime("bag-%Y%m%d-%H%M%S")
    if bag.exists():
        print(f"error: {bag} exists; the recorder never overwrites a bag", file=sys.stderr)
        return 2
    bag.parent.mkdir(parents=True, exist_ok=True)
    mode = "one process (--composed)" if args.composed else "3 node processes + recorder"
    print(f"sccdc run {args.config} --controller {law}: {cfg.duration_s:g} s, dt {cfg.dt_s:g} s, {mode}; "
          f"bag {bag}")
    info = run_stack(args.config, law, cfg.duration_s, cfg.dt_s, bag, sets, args.composed,
                     storage=args.storage, quiet=args.quiet, supervisor=args.supervisor)
    res = analysis.result_from_bag(stack, bag, info["wall_s"])
    feasible = report.feasible and res.barrier_crossed is None
    m = metrics(stack, res, cfg.duration_s, args.config, feasible)
    print(_table(m))
    print(f"  loop rate                   {info['steps'] / info['wall_s']:,.0f} cycles/s (wall, "
          "start-up included)")
    summary = analysis.recording_summary(bag)
    if summary is not None:
        verdict = "recorded == published" if summary["recorded_equals_published"] else "MESSAGES LOST"
        print(f"  bag                         {bag} ({summary['splits']} split(s)): {verdict}")
    json_path = Path(args.json) if args.json else out / "metrics.json"
    json_path.parent.mkdir(parents=True, exist_ok=True)
    json_path.write_text(json.dumps(m, indent=2) + "\n", encoding="utf-8")
    paths = analysis.plots(res, cfg, stack.controller.barriers, out, f"{Path(args.config).stem}: {law} (ROS)")
    print(f"metrics written to {json_path}; plots to {out}/: " + ", ".join(p.name for p in paths))
    if res.barrier_crossed is not None:
        print(f"error: {res.barrier_crossed}", file=sys.stderr)
        return 1
    return 0 if summary is None or summary["recorded_equals_published"] else 3


def cmd_bag_info(args: argparse.Namespace) -> int:
    from . import bags

    doc = bags.info(args.bag)
    print(json.dumps(doc, indent=2) if args.json else bags.info_text(doc))
    return 0


def cmd_replay(args: argparse.Namespace) -> int:
    from .replay import replay

    count = replay(args.bag, tuple(args.topics) if args.topics else None, args.rate)
    print(f"replayed {count} messages from {args.bag}")
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    from .study import compare

    laws = [law.strip() for law in args.controllers.split(",") if law.strip()]
    bad = [law for law in laws if law not in cfgmod.LAWS]
    if bad:
        raise ConfigError(f"--controllers: unknown {bad}; expected a comma list of {', '.join(cfgmod.LAWS)}")
    out = Path(args.out or f"out/compare-{Path(args.config).stem}")
    if args.composed and not args.ros:
        raise ConfigError("--composed needs --ros (it chooses how the ROS stack runs)")
    outcomes = compare(args.config, laws, args.sets, out, ros=args.ros, composed=args.composed)
    print((out / "summary.md").read_text(encoding="utf-8"))
    print(f"summary.md, summary.json and fig*.png written to {out}/")
    return 0 if all(o.result is not None or o.refused for o in outcomes) else 1


def cmd_report(args: argparse.Namespace) -> int:
    from .study import report

    out = Path(args.out)
    report(args.bag, out)
    print((out / "summary.md").read_text(encoding="utf-8"))
    print(f"metrics.json, summary.md and fig*.png written to {out}/")
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    from .sweep import default_workers, sweep

    workers = args.workers or default_workers()
    cfg = cfgmod.load(args.config, args.sets)
    law = args.controller or str(cfg["controller.law"])
    out = Path(args.out or f"out/sweep-{Path(args.config).stem}-{law}")
    doc = sweep(args.config, list(args.sets), law, args.runs, args.seed, workers, out)
    pct = ", ".join(f"p{k} = {v:.4g}" for k, v in doc["min_margin_percentiles"].items())
    print(f"sccdc sweep {args.config} --controller {law} --runs {args.runs} --seed {args.seed}: "
          f"{doc['wall_s']:.1f} s on {workers} workers")
    print(f"  ran {doc['ran']}, refused as infeasible {doc['refused']}, errors {doc['errors']}")
    print(f"  runs with constraint violations: {doc['runs_with_violations']}; barrier crossings: "
          f"{doc['barrier_crossings']}")
    print(f"  smallest margin (k_ci - |x_i|)/k_ci per run: {pct}")
    if doc["worst"] is not None:
        w = doc["worst"]
        print(f"  worst case: seed {w['seed']}, margin {w['min_margin']:.4g} on x{w['worst_state']}; "
              f"rerun with `{doc['rerun_worst']}`")
    print(f"sweep.json and sweep_margins.png written to {out}/")
    return 0 if doc["runs_with_violations"] == 0 else 1


PARAMS_DOC = "docs/parameters.md"


def params_markdown() -> str:
    """The parameter reference ``docs/parameters.md`` (``sccdc params --markdown``)."""
    lines = [
        "# Parameters",
        "",
        f"Generated by `bin/sccdc params --markdown > {PARAMS_DOC}` from the schema every node and",
        "tool declares (`sccdc_controller/core/config.py`). In a YAML they sit under",
        "`/**: ros__parameters:` with the dots as nesting; `--set NAME=VALUE` and",
        "`-p NAME:=VALUE` take the dotted name. `[n]`: one value per state. Read-only ones",
        "cannot change while a node runs.",
        "",
        "| name | type | range | default | description |",
        "|---|---|---|---|---|",
    ]
    for p in (*cfgmod.SCHEMA, cfgmod.CONSTANT_PARAM, cfgmod.SWEEP_CONSTANT_PARAM):
        length = "" if p.length is None else f"[{p.length}]"
        rng = p.range_text()
        rng = "-" if rng == p.kind else rng.replace("|", "\\|")
        # a pattern (plant.constants.<name>) stands for as many names as a YAML gives, or none
        required = p.required and "<" not in p.name
        default = f"`{p.default}`" if p.default is not None else ("required" if required else "-")
        ro = " (read-only)" if p.read_only else ""
        desc = p.description.replace("|", "\\|")
        lines.append(f"| `{p.name}` | {p.kind}{length}{ro} | {rng} | {default} | {desc} |")
    return "\n".join(lines) + "\n"


def cmd_params(args: argparse.Namespace) -> int:
    if args.markdown:
        print(params_markdown(), end="")
        return 0
    for p in (*cfgmod.SCHEMA, cfgmod.CONSTANT_PARAM, cfgmod.SWEEP_CONSTANT_PARAM):
        length = "" if p.length is None else f"[{p.length}]"
        rng = "" if p.range_text() == p.kind else f" {p.range_text()}"
        ro = ", read-only" if p.read_only else ""
        default = "" if p.default is None else f", default {p.default}"
        print(f"{p.name:<24} {p.kind}{length}{rng}{default}{ro}\n    {p.description}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="sccdc", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("check", help="feasibility of a configuration")
    _add_common(p)
    p.add_argument("--controller", choices=cfgmod.LAWS, help="default: controller.law of the config")
    p.set_defaults(func=cmd_check)
    p = sub.add_parser("simulate", help="offline closed-loop run")
    _add_common(p)
    p.add_argument("--controller", choices=cfgmod.LAWS, required=True)
    p.add_argument("--duration", type=float, help="run length [s] (default: duration_s)")
    p.add_argument("--dt", type=float, help="control period [s] (default: dt_s)")
    p.add_argument("--json", help="write the metrics JSON here")
    p.add_argument("--out", help="write series.npz and plots into this directory")
    p.set_defaults(func=cmd_simulate)
    p = sub.add_parser("run", help="closed loop over ROS 2: nodes as processes, recorded to a bag")
    _add_common(p)
    p.add_argument("--controller", choices=cfgmod.LAWS, help="default: controller.law of the config")
    p.add_argument("--duration", type=float, help="run length [s] (default: duration_s)")
    p.add_argument("--bag", help="bag directory to write (default: OUT/bag-<time>)")
    p.add_argument("--composed", action="store_true", help="all nodes in one process on one executor")
    p.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap")
    p.add_argument("--json", help="metrics JSON (default: OUT/metrics.json)")
    p.add_argument("--out", help="directory of plots and metrics (default: out/<config>-<law>)")
    p.add_argument("--quiet", action="store_true", help="show only errors of the nodes")
    p.add_argument("--supervisor", action="store_true",
                   help="run the safety supervisor, which stops the plant at a constraint breach")
    p.set_defaults(func=cmd_run)
    p = sub.add_parser("bag-info", help="topics, counts, duration and types of a bag")
    p.add_argument("bag")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_bag_info)
    p = sub.add_parser("replay", help="republish a bag on its original topics")
    p.add_argument("bag")
    p.add_argument("--topics", nargs="+", help="only these topics")
    p.add_argument("--rate", type=float, default=1.0, help="speed factor; 0 = as fast as possible")
    p.set_defaults(func=cmd_replay)
    p = sub.add_parser("compare", help="every controller on one scenario: summary and the paper's figures")
    _add_common(p)
    p.add_argument("--controllers", default=",".join(cfgmod.LAWS), help="comma list (default: all)")
    p.add_argument("--ros", action="store_true", help="run each through the ROS stack, a bag per controller")
    p.add_argument("--composed", action="store_true", help="with --ros: the nodes in one process (faster)")
    p.add_argument("--out", help="directory (default: out/compare-<config>)")
    p.set_defaults(func=cmd_compare)
    p = sub.add_parser("report", help="metrics and figures of a recorded run")
    p.add_argument("bag")
    p.add_argument("--out", required=True)
    p.set_defaults(func=cmd_report)
    p = sub.add_parser("sweep", help="Monte Carlo robustness study over the sweep.* ranges")
    _add_common(p)
    p.add_argument("--controller", choices=cfgmod.LAWS, help="default: controller.law of the config")
    p.add_argument("--runs", type=int, required=True)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--workers", type=int, help="processes (default: every CPU of this machine)")
    p.add_argument("--out", help="directory (default: out/sweep-<config>-<law>)")
    p.set_defaults(func=cmd_sweep)
    p = sub.add_parser("params", help="list every parameter with its range")
    p.add_argument("--markdown", action="store_true", help=f"as the Markdown table of {PARAMS_DOC}")
    p.set_defaults(func=cmd_params)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except ConfigError as exc:
        print(f"config error: {exc}", file=sys.stderr)
        return 2
    except SimulationError as exc:
        print(f"simulation error: {exc}", file=sys.stderr)
        return 1
    except RunInterruptedError as exc:
        print(f"run error: {exc}", file=sys.stderr)
        # the shell's convention for a command ended by a signal: 128 + its number
        return 128 + exc.signum
    except RunError as exc:
        print(f"run error: {exc}", file=sys.stderr)
        return 1
    except ValueError as exc:  # BagError of the bag commands
        if type(exc).__name__ != "BagError":
            raise
        print(f"bag error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
