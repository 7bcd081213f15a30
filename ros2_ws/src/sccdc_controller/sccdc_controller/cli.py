"""``sccdc``: the project's command line.

``sccdc check CONFIG [--controller NAME] [--duration S] [--dt S] [--set NAME=VALUE ...]``
    Feasibility of the configuration (Theorem 1, Assumption 2, input gains, sampling,
    the actuator), with the breakdown of ``u(0)`` by term.
``sccdc simulate CONFIG --controller NAME [--duration S] [--dt S] [--set ...] [--json P] [--out D]``
    Offline sampled-data closed loop; prints a metrics table and its verdict, writes
    metrics JSON and, with ``--out``, the time series (``series.npz``) and plots.
``sccdc run CONFIG [--controller NAME] [--duration S] [--bag DIR] [--composed | --compose NODES] [--json P] [--out D]``
    The closed loop over ROS 2: plant, ESO and controller nodes as separate processes and
    the recorder (in lockstep in the controller's process, in real time in its own, unless
    ``--compose`` says otherwise); metrics and plots from the recorded bag.
``sccdc bag-info BAG`` / ``sccdc replay BAG [--topics ...] [--rate R]``
    What ``ros2 bag info`` says (counted in the storage); republish a bag on its topics.
``sccdc compare CONFIG [--controllers LIST] [--ros [--composed]] [--out DIR]``
    Every controller on one scenario: ``summary.md``/``summary.json`` and the paper's figures.
``sccdc report BAG --out DIR``
    The same figures and metrics from one recorded bag, its run.json checked against the data.
``sccdc sweep CONFIG --runs N [--seed S] [--workers W] [--resume]``
    Monte Carlo robustness study over the ``sweep.*`` ranges of the YAML.
``sccdc params``
    Every parameter with its type, range and description (the names ``--set`` takes).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .app import CONTRACT, Progress, derivation_progress, fresh_dir, fresh_file, guarded, new_run_dir
from .core import config as cfgmod
from .core.errors import InputError
from .core.feasibility import check
from .core.simulate import DEFAULT_MAX_STEPS, build_loop, save_series, simulate, step_budget


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("config", help="example YAML (ROS 2 params-file layout)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="NAME=VALUE",
                   help="override a parameter by its dotted name, value as YAML (repeatable); see `sccdc params`")


def _positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"{text!r}: expected a finite number > 0")
    return v


def _count(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None


def _f(v: float | None) -> str:
    return "-" if v is None else f"{v:.4g}"


def table(m: dict[str, Any]) -> str:
    """The metrics table a run prints (one row per figure of the metrics document)."""
    te = m["tracking_error"]
    rows = [
        ("controller", m["controller"]),
        ("duration / dt", f"{m['duration_s']:g} s / {m['dt_s']:g} s ({m['samples']} samples)"),
        ("tracking |e| max (whole run)", _f(te["max_abs"])),
        (f"tracking |e| max (t >= {te['steady_from_s']:g} s)", _f(te["max_abs_steady"])),
        (f"tracking e rms (t >= {te['steady_from_s']:g} s)", _f(te["rms_steady"])),
    ]
    for s in m["states"]:
        ratio = "" if s["max_ratio"] is None else f" = {s['max_ratio']:.3g} k_c"
        rows.append((f"max |{s['name']}| (k_c = {s['bound']:g})",
                     f"{_f(s['max_abs'])}{ratio}, {s['violations']} violations"))
    for z in m["z"]:
        bar = "" if z["barrier"] is None else f" (barrier L = {z['barrier']:g})"
        rows.append((f"max |{z['name']}|{bar}", _f(z["max_abs"])))
    if m["samples_without_z"]:
        rows.append(("samples without z (safe mode)", str(m["samples_without_z"])))
    rows.append(("max |u| commanded", _f(m["u_max_abs"])))
    if m["u_limit"] is not None or m["du_limit"] is not None:
        rows.append(("max |u| applied (limit)", f"{_f(m['u_applied_max_abs'])} (u_max {_f(m['u_limit'])}, "
                                                 f"du_max {_f(m['du_limit'])})"))
        rows.append(("time saturated", f"{m['u_saturated_s']:.4g} s"))
    if "realtime" in m:
        rt = m["realtime"]
        rows.append(("real time", f"{rt['rate_hz']:g} Hz, {_f(rt['cycles'])} cycles, {_f(rt['late'])} late"))
        rows.append(("  period jitter p50 / p99", f"{_f(rt['jitter_p50_ms'])} / {_f(rt['jitter_p99_ms'])} ms"))
        rows.append(("  sample-to-command p50 / p99", f"{_f(rt['latency_p50_ms'])} / {_f(rt['latency_p99_ms'])} ms"))
        rows.append(("  safe-mode entries", f"{rt['safe_mode_entries']} ({rt['samples_without_status']} samples "
                                            "without a status)"))
    rows += [
        ("pre-run checks", "feasible" if m["feasible"] else "NOT feasible"),
        ("barrier crossed", "no" if m["barrier_crossed"] is None else json.dumps(m["barrier_crossed"])),
        ("diverged", "no" if m["diverged"] is None else
         f"at t = {m['diverged']['t']:.6g} s ({m['diverged']['state']})"),
        ("wall time", f"{m['wall_s']:.3f} s"),
    ]
    width = max(len(r[0]) for r in rows)
    return "\n".join(f"  {k:<{width}}  {v}" for k, v in rows)


def _sets(args: argparse.Namespace) -> list[str]:
    sets = list(args.sets)
    if getattr(args, "dt", None) is not None:
        sets.append(f"dt_s={args.dt!r}")
    if getattr(args, "duration", None) is not None:
        sets.append(f"duration_s={args.duration!r}")
    return sets


def cmd_check(args: argparse.Namespace) -> int:
    cfg = cfgmod.load(args.config, _sets(args))
    law = args.controller or cfg.controller.law
    step_budget(cfg, cfg.duration_s, args.max_steps)
    loop = build_loop(cfg, law, progress=derivation_progress())
    report = check(loop)
    print(f"sccdc check {args.config} --controller {law}")
    print(report.text())
    return 0 if report.feasible else 1


def _verdict_code(m: dict[str, Any]) -> int:
    return 0 if m["ok"] and m["feasible"] else 1


def cmd_simulate(args: argparse.Namespace) -> int:
    cfg = cfgmod.load(args.config, _sets(args))
    json_path = fresh_file(args.json, "--json") if args.json else None
    out = fresh_dir(args.out, "--out") if args.out else None
    duration = cfg.duration_s
    step_budget(cfg, duration, args.max_steps)
    loop = build_loop(cfg, args.controller, progress=derivation_progress())
    report = check(loop, with_run=False)
    for f in report.findings:
        if f.level != "ok":
            print(f"{f.level.upper()}: {f.condition}: {f.message}", file=sys.stderr)
    progress = Progress("simulating", duration, " s")
    res = simulate(loop, duration, progress=progress, max_steps=args.max_steps)
    progress(res.steps * cfg.dt_s)
    progress.close()
    m = res.document(args.config, report.feasible)
    print(f"sccdc simulate {args.config} --controller {loop.name}")
    print(table(m))
    print(f"  steps per second            {res.steps / max(res.wall_s, 1e-12):,.0f}")
    if json_path is not None:
        json_path.write_text(json.dumps(m, indent=2) + "\n", encoding="utf-8")
        print(f"metrics written to {json_path}")
    if out is not None:
        from .plots import plot_run

        save_series(res, str(out / "series.npz"))
        paths = plot_run(res, cfg, loop.law.barriers, out, f"{Path(args.config).stem}: {loop.name}")
        stride = f" (every {res.stride}th sample)" if res.stride > 1 else ""
        print(f"series{stride} and plots written to {out}/: series.npz, " + ", ".join(p.name for p in paths))
    print(res.metrics.verdict(m))
    return _verdict_code(m)


def cmd_run(args: argparse.Namespace) -> int:
    from . import analysis
    from .runner import run_stack

    sets = _sets(args)
    cfg = cfgmod.load(args.config, sets)
    law = args.controller or cfg.controller.law
    step_budget(cfg, cfg.duration_s, args.max_steps)
    out = fresh_dir(args.out, "--out") if args.out else new_run_dir(f"out/{Path(args.config).stem}-{law}")
    json_path = fresh_file(args.json, "--json") if args.json else fresh_file(out / "metrics.json", "--json")
    # the recorder creates the bag itself; here: it does not exist and its directory is writable
    bag = fresh_file(args.bag if args.bag else out / "bag", "--bag")
    loop = build_loop(cfg, law, progress=derivation_progress())
    report = check(loop, with_run=False)
    if not report.feasible:
        print(report.text())
        return 1
    from .runner import chosen_compose, layout_text, process_groups

    compose = chosen_compose(args.compose, cfg.timing.mode)
    groups = process_groups(args.composed, compose)
    mode = "one process (--composed)" if len(groups) == 1 else layout_text(groups)
    print(f"sccdc run {args.config} --controller {law}: {cfg.duration_s:g} s, dt {cfg.dt_s:g} s, {mode}; bag {bag}")
    info = run_stack(args.config, law, cfg.duration_s, cfg.dt_s, bag, sets, args.composed,
                     storage=args.storage, quiet=args.quiet, supervisor=args.supervisor, namespace=args.namespace,
                     compose=compose, handoff=args.handoff == "call")
    res = analysis.result_from_bag(loop, bag, info["wall_s"], run=info["run"])
    m = res.document(args.config, report.feasible)
    if cfg.timing.mode == "realtime":
        m["realtime"] = analysis.realtime_section(bag, cfg.dt_s)
    rec = info["recording"] or {}
    problems = _run_problems(rec)
    if problems:
        m["ok"] = False
        m["stopped"] = "; ".join(problems)
    print(table(m))
    print(f"  loop rate                   {res.steps / info['wall_s']:,.0f} cycles/s (wall, start-up included)")
    if rec:
        verdict = "recorded == published" if rec["recorded_equals_published"] else "MESSAGES LOST"
        print(f"  bag                         {bag} ({rec['splits']} split(s)): {verdict}")
    json_path.write_text(json.dumps(m, indent=2) + "\n", encoding="utf-8")
    from .plots import plot_run

    paths = plot_run(res, cfg, loop.law.barriers, out, f"{Path(args.config).stem}: {law} (ROS)")
    print(f"metrics written to {json_path}; plots to {out}/: " + ", ".join(p.name for p in paths))
    print(res.metrics.verdict(m))
    if rec and not rec["recorded_equals_published"]:
        return 1
    return _verdict_code(m)


def _run_problems(rec: dict[str, Any]) -> list[str]:
    """What the recorder saw that makes a run bad: a stop, an untrusted source."""
    out = []
    for stop in rec.get("stops", []):
        out.append(f"stop on /supervisor/stop ({stop['verdict']}): {stop['reason']}")
    for src in rec.get("untrusted_sources", []):
        out.append(f"untrusted source: {src['topic']} had {src['publishers']} publishers (expected "
                   f"{src['expected']}), seen by {src['node']}")
    return out


def cmd_bag_info(args: argparse.Namespace) -> int:
    from . import bags

    doc = bags.info(args.bag)
    print(json.dumps(doc, indent=2) if args.json else bags.info_text(doc))
    return 1 if doc["mismatches"] else 0


def cmd_replay(args: argparse.Namespace) -> int:
    from .replay import replay

    count = replay(args.bag, args.topics, args.rate)
    print(f"replayed {count} messages from {args.bag}")
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    from .study import compare

    laws = [law.strip() for law in args.controllers.split(",") if law.strip()]
    bad = [law for law in laws if law not in cfgmod.LAWS]
    if bad or not laws:
        raise InputError(f"--controllers {args.controllers!r}: expected a comma list of one or more of "
                         f"{', '.join(cfgmod.LAWS)}" + (f" ({', '.join(bad)} unknown)" if bad else ""))
    if args.composed and not args.ros:
        raise InputError("--composed needs --ros (it chooses how the ROS stack runs)")
    cfg = cfgmod.load(args.config, args.sets)
    step_budget(cfg, cfg.duration_s, args.max_steps)
    out = fresh_dir(args.out, "--out") if args.out else new_run_dir(f"out/compare-{Path(args.config).stem}")
    outcomes = compare(args.config, laws, args.sets, out, ros=args.ros, composed=args.composed)
    print((out / "summary.md").read_text(encoding="utf-8"))
    print(f"summary.md, summary.json and fig*.png written to {out}/")
    failed = [o.law for o in outcomes if o.result is None and not (o.refused or "").startswith("refused")]
    if failed:
        print(f"compare: the runs of {', '.join(failed)} failed (see the summary)", file=sys.stderr)
        return 1
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    from .study import report

    out = fresh_dir(args.out, "--out")
    doc = report(args.bag, out)
    print((out / "summary.md").read_text(encoding="utf-8"))
    print(f"metrics.json, summary.md and fig*.png written to {out}/")
    row = doc["controllers"][0]
    return 0 if row.get("ok") else 1


def cmd_sweep(args: argparse.Namespace) -> int:
    from .sweep import check_args, sweep

    cfg = cfgmod.load(args.config, args.sets)
    law = args.controller or cfg.controller.law
    workers = check_args(args.runs, args.seed, args.workers)
    default = Path(f"out/sweep-{Path(args.config).stem}-{law}")
    if args.resume:
        out = Path(args.out or default)
        if not (out / "runs.jsonl").exists():
            raise InputError(f"--resume: {out} holds no runs.jsonl of an earlier sweep to continue")
        for name in ("sweep.json", "sweep_margins.png"):
            (out / name).unlink(missing_ok=True)  # the summary of the runs so far is remade from them
    else:
        out = fresh_dir(args.out, "--out") if args.out else new_run_dir(default)
    eng = _engine(args, workers)
    try:
        doc = sweep(args.config, list(args.sets), law, args.runs, args.seed, workers, out, resume=args.resume,
                    engine=eng)
    finally:
        eng.close()
    pct = ", ".join(f"p{k} = {v:.4g}" for k, v in doc["min_margin_percentiles"].items() if k in ("0", "5", "50"))
    print(f"sccdc sweep {args.config} --controller {law} --runs {args.runs} --seed {args.seed}: "
          f"{doc['wall_s']:.1f} s on {doc['engine']}")
    print(f"  ran {doc['ran']}, refused as infeasible {doc['refused']} {doc['refused_by_condition'] or ''}, errors "
          f"{doc['errors']}")
    for ex in doc["refusal_examples"][:3]:
        print(f"    refused, seed {ex['seed']}: {ex['reason']}")
    print(f"  runs with constraint violations: {doc['runs_with_violations']}; barrier crossings: "
          f"{doc['barrier_crossings']}; diverged: {doc['diverged']}; saturated: {doc['runs_saturated']}")
    print(f"  smallest margin (k_ci - |x_i|)/k_ci per run: {pct}")
    for name, p in doc["margin_percentiles_per_state"].items():
        if p:
            print(f"    {name}: p0 {p['0']:.4g}, p50 {p['50']:.4g}")
    if doc["steady_error_percentiles"]:
        st, um = doc["steady_error_percentiles"], doc["u_max_abs_percentiles"]
        print(f"  steady tracking error p50 {st['50']:.3g}, p100 {st['100']:.3g}; max |u| p50 {um['50']:.3g}, "
              f"p100 {um['100']:.3g}")
    if doc["worst"] is not None:
        w = doc["worst"]
        print(f"  worst case: seed {w['seed']}, margin {w['min_margin']:.4g} on x{w['worst_state']}; "
              f"rerun with `{doc['rerun_worst']}`")
    written = ", ".join(["sweep.json", "runs.jsonl", *doc["figures"]])
    print(f"{written} written to {out}/")
    return 0 if doc["runs_with_violations"] == 0 and doc["errors"] == 0 else 1


def _engine(args: argparse.Namespace, workers: int) -> Any:
    """The engine of ``--scheduler`` (a Dask cluster) or of ``--workers`` local processes."""
    from .cluster import engine

    if args.scheduler and args.workers:
        raise InputError("--workers and --scheduler: with a cluster its workers run the tasks; give one of them")
    return engine(args.scheduler, workers)


def cmd_tune(args: argparse.Namespace) -> int:
    from .sweep import check_workers
    from .tune import check_resume, parse_fix, tune

    workers = check_workers(args.workers)
    if args.u_max is not None and not (math.isfinite(args.u_max) and args.u_max > 0):
        raise InputError(f"--u-max {args.u_max!r}: expected a finite limit > 0")
    default = Path(f"out/tune-{Path(args.config).stem}")
    if args.resume:
        out = Path(args.out or default)
        check_resume(out)  # its summary, tuned.yaml and figures are remade from the whole study
    else:
        out = fresh_dir(args.out, "--out") if args.out else new_run_dir(default)
    eng = _engine(args, workers)  # after the checks above: a refused command starts no cluster
    try:
        doc = tune(args.config, list(args.sets), out, trials=args.trials, timeout_s=args.timeout,
                   workers=workers, seed=args.seed, robust=args.robust, fixed=parse_fix(args.fix),
                   u_max=args.u_max, resume=args.resume, sampler=args.sampler, engine=eng)
    finally:
        eng.close()
    print(f"sccdc tune {args.config}: {doc['trials']} trials ({doc['feasible_trials']} feasible) in "
          f"{doc['wall_s']:.0f} s on {doc['engine']}, {doc['robust_draws']} robust draws")
    start = doc["start"]
    if "refused" in start:
        print(f"  start: refused: {start['refused']}")
    else:
        print(f"  start: steady max |e| {start['tracking_error']['max_abs_steady']:.4g}, max |u| "
              f"{start['u_max_abs']:.4g}")
    if doc["best"] is not None:
        b = doc["best"]
        print(f"  tuned: steady max |e| {b['tracking_error']['max_abs_steady']:.4g}, max |u| {b['u_max_abs']:.4g}; "
              f"first feasible at trial {doc['trials_to_first_feasible']}, best at trial {doc['trials_to_best']}")
        for key, value in doc["best_values"].items():
            print(f"    {key}: {[float(f'{v:.6g}') for v in value]}")
        print(f"tuned.yaml, summary.json, history.png and tuned_vs_start.png written to {out}/")
    else:
        print(f"summary.json and history.png written to {out}/")
    print(doc["verdict"])
    return 0 if doc["best"] is not None else 1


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
        "cannot change while a node runs. A default in *italics* is derived from other parameters;",
        "`unset` means the feature is off (e.g. no actuator limit).",
        "",
        "| name | type | range | default | description |",
        "|---|---|---|---|---|",
    ]
    for p in (*cfgmod.SCHEMA, *cfgmod.PATTERNS):
        length = "" if p.length is None else f"[{p.length}]"
        rng = p.range_text()
        rng = "-" if rng == p.kind else rng.replace("|", "\\|")
        if p.default is not None:
            default = f"`{list(p.default) if isinstance(p.default, tuple) else p.default}`"
        elif p.derived is not None:
            default = "*derived*"
        elif p.required and "<" not in p.name:
            default = "required"
        else:
            default = "unset" if "<" not in p.name else "-"
        ro = " (read-only)" if p.read_only else ""
        desc = p.description.replace("|", "\\|")
        lines.append(f"| `{p.name}` | {p.kind}{length}{ro} | {rng} | {default} | {desc} |")
    return "\n".join(lines) + "\n"


def cmd_params(args: argparse.Namespace) -> int:
    if args.markdown:
        print(params_markdown(), end="")
        return 0
    for p in (*cfgmod.SCHEMA, *cfgmod.PATTERNS):
        length = "" if p.length is None else f"[{p.length}]"
        rng = "" if p.range_text() == p.kind else f" {p.range_text()}"
        ro = ", read-only" if p.read_only else ""
        default = "" if p.default is None else f", default {p.default}"
        print(f"{p.name:<28} {p.kind}{length}{rng}{default}{ro}\n    {p.description}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="sccdc", description=__doc__.split("\n")[0], epilog=CONTRACT,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)

    def command(name: str, help_text: str) -> argparse.ArgumentParser:
        return sub.add_parser(name, help=help_text, description=help_text, epilog=CONTRACT,
                              formatter_class=argparse.RawDescriptionHelpFormatter)

    def budget(p: argparse.ArgumentParser) -> None:
        p.add_argument("--max-steps", type=_count, default=DEFAULT_MAX_STEPS,
                       help=f"refuse a run of more control periods than this (default {DEFAULT_MAX_STEPS:,})")

    p = command("check", "feasibility of a configuration; exit 0 feasible, 1 not")
    _add_common(p)
    p.add_argument("--controller", choices=cfgmod.LAWS, help="default: controller.law of the config")
    p.add_argument("--duration", type=_positive, help="length of the checked run [s] (default: duration_s)")
    p.add_argument("--dt", type=_positive, help="control period [s] (default: dt_s)")
    budget(p)
    p.set_defaults(func=cmd_check)
    p = command("simulate", "offline closed-loop run; exit 1 on a violation, a crossing or divergence")
    _add_common(p)
    p.add_argument("--controller", choices=cfgmod.LAWS, required=True)
    p.add_argument("--duration", type=_positive, help="run length [s] (default: duration_s)")
    p.add_argument("--dt", type=_positive, help="control period [s] (default: dt_s)")
    p.add_argument("--json", help="write the metrics JSON here (a new file)")
    p.add_argument("--out", help="write series.npz and plots into this new or empty directory")
    budget(p)
    p.set_defaults(func=cmd_simulate)
    p = command("run", "closed loop over ROS 2: nodes as processes, recorded to a bag")
    _add_common(p)
    p.add_argument("--controller", choices=cfgmod.LAWS, help="default: controller.law of the config")
    p.add_argument("--duration", type=_positive, help="run length [s] (default: duration_s)")
    p.add_argument("--bag", help="bag directory to write, new (default: OUT/bag)")
    p.add_argument("--composed", action="store_true", help="all nodes in one process on one executor")
    p.add_argument("--compose", metavar="NODES",
                   help="these nodes in one process, the others each in its own, e.g. eso,controller (a robot's "
                        "control process beside the plant's driver); of recorder, eso, controller, plant; none: a "
                        "process per node. Default: recorder,controller in lockstep (the loop in three processes, "
                        "the recorder a component of the controller's), none in real time")
    p.add_argument("--handoff", choices=("call", "topic"), default="call",
                   help="where the ESO and the controller share a process: the estimate by in-process call "
                        "(default) or over eso/estimate as between processes")
    p.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap")
    p.add_argument("--json", help="metrics JSON, a new file (default: OUT/metrics.json)")
    p.add_argument("--out", help="a new or empty directory for plots and metrics "
                                 "(default: out/<config>-<law>/<date>-<time>, with a link 'latest')")
    p.add_argument("--quiet", action="store_true", help="show only errors of the nodes")
    p.add_argument("--supervisor", action="store_true",
                   help="run the safety supervisor, which stops the plant at a constraint breach")
    p.add_argument("--namespace", default="", help="run every node under this ROS namespace (e.g. /r1); "
                                                   "stacks in different namespaces share a domain")
    budget(p)
    p.set_defaults(func=cmd_run)
    p = command("bag-info", "topics, counts (from the storage), duration and types of a bag; exit 1 on a mismatch")
    p.add_argument("bag")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_bag_info)
    p = command("replay", "republish a bag on its original topics")
    p.add_argument("bag")
    p.add_argument("--topics", nargs="+", help="only these topics (each must be in the bag)")
    p.add_argument("--rate", type=float, default=1.0, help="speed factor > 0; 0 = as fast as possible")
    p.set_defaults(func=cmd_replay)
    p = command("compare", "every controller on one scenario: summary and the paper's figures; exit 1 if a run "
                           "failed (a baseline violating its constraints is a finding, not a failure)")
    _add_common(p)
    p.add_argument("--controllers", default=",".join(cfgmod.LAWS), help="comma list (default: all)")
    p.add_argument("--ros", action="store_true", help="run each through the ROS stack, a bag per controller")
    p.add_argument("--composed", action="store_true", help="with --ros: the nodes in one process (faster)")
    p.add_argument("--out", help="a new or empty directory (default: out/compare-<config>/<date>-<time>)")
    budget(p)
    p.set_defaults(func=cmd_compare)
    p = command("report", "metrics and figures of a recorded run, its run.json checked against the data")
    p.add_argument("bag")
    p.add_argument("--out", required=True, help="a new or empty directory")
    p.set_defaults(func=cmd_report)
    p = command("sweep", "Monte Carlo robustness study over the sweep.* ranges; exit 1 on any violation")
    _add_common(p)
    p.add_argument("--controller", choices=cfgmod.LAWS, help="default: controller.law of the config")
    p.add_argument("--runs", type=_count, required=True, help="number of runs (1 to 10,000,000)")
    p.add_argument("--seed", type=_count, default=1, help="seed of the first run (>= 0)")
    p.add_argument("--workers", type=_count, help="local processes (default: every CPU of this machine)")
    p.add_argument("--out", help="a new or empty directory (default: out/sweep-<config>-<law>/<date>-<time>)")
    p.add_argument("--resume", action="store_true", help="continue the sweep in --out: rerun only the seeds not "
                                                         "in its runs.jsonl")
    p.add_argument("--scheduler", metavar="ADDRESS", help="run on a Dask cluster: tcp://HOST:PORT of its scheduler, "
                                                          "or local (a LocalCluster on this machine); docs/cluster.md")
    p.set_defaults(func=cmd_sweep)
    p = command("tune", "search SCCDC gains that keep the constraints, respect the actuator and track best; exit 0 "
                        "with feasible gains, 1 when none was found in the budget")
    _add_common(p)
    p.add_argument("--trials", type=_count, default=200, help="trials to run (default 200)")
    p.add_argument("--timeout", type=_positive, help="stop starting trials after this many seconds")
    p.add_argument("--workers", type=_count, help="local processes evaluating trials (default: every CPU)")
    p.add_argument("--seed", type=_count, default=1, help="seed of the sampler and of the robust draws")
    p.add_argument("--robust", type=_count, default=0, help="draws of the sweep.* ranges every trial must pass")
    p.add_argument("--fix", action="append", default=[], metavar="NAME",
                   help="hold sccdc.k, sccdc.b, sccdc.L or eso.omega at the config's value (repeatable)")
    p.add_argument("--u-max", type=float, help="the actuator limit |u| <= U (default: plant.u_max)")
    p.add_argument("--sampler", choices=("tpe", "random"), default="tpe", help="Optuna sampler (default tpe)")
    p.add_argument("--out", help="a new or empty directory (default: out/tune-<config>/<date>-<time>)")
    p.add_argument("--resume", action="store_true", help="continue the study in --out (its study.db)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="evaluate trials on a Dask cluster: tcp://HOST:PORT, or "
                                                          "local; the study stays here (docs/cluster.md)")
    p.set_defaults(func=cmd_tune)
    p = command("params", "list every parameter with its range")
    p.add_argument("--markdown", action="store_true", help=f"as the Markdown table of {PARAMS_DOC}")
    p.set_defaults(func=cmd_params)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    return guarded("sccdc", lambda: int(args.func(args)))


if __name__ == "__main__":
    sys.exit(main())
