"""``sccdc tune``: find SCCDC gains that keep the constraints, respect the actuator, and track best.

Optuna's TPE sampler (multivariate, with its constraints support, a constant liar for
trials in flight) searches ``sccdc.k``, ``sccdc.b``, ``sccdc.L`` and ``eso.omega`` inside
their valid region (:mod:`.core.tuning`); the objective is the steady tracking error, and
a trial is feasible when the pre-run checks pass, the nominal run and every robust draw
keep the constraints and no barrier is crossed, ``|u|`` stays within the limit and the
inner loop gain stays below 2. TPE because the space is mixed-scale (b over ten decades),
most of it infeasible, and constraints must steer the search; Optuna's CMA-ES sampler has
no constraints support and adapts slowly with 8-16 dimensions of very different scales.

The study runs ask/tell: this process asks Optuna for trials and an engine evaluates them
(``--workers`` local processes, or a Dask cluster with ``--scheduler``: :mod:`.cluster`), each trial a pure
function of (config, values, seeds). The study lives in ``DIR/study.db`` (SQLite), so
``--resume`` continues it and another process can share it. Outputs: ``tuned.yaml`` (the
input params file with the tuned values, every other line kept), ``summary.json``,
``history.png``, ``tuned_vs_start.png``.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from collections import Counter
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .app import Progress
from .cluster import LocalEngine
from .core import config as cfgmod
from .core.errors import BadResultError, InputError
from .core.feasibility import check
from .core.simulate import Loop, build_loop, simulate
from .core.tuning import (
    CONSTRAINTS,
    NO_RESULT,
    Dimension,
    Evaluation,
    Space,
    evaluate,
    robust_seeds,
    search_space,
)

SAMPLERS = ("tpe", "random")
STUDY = "sccdc-tune"
MAX_TRIALS = 1_000_000


@dataclass(frozen=True)
class TuneTask:
    """What a worker needs to evaluate any trial: picklable, the same on every engine."""

    config_text: str
    source: str
    sets: tuple[str, ...]
    u_limit: float | None
    seeds: tuple[int, ...]
    space: Space

    @property
    def key(self) -> str:
        return json.dumps([self.config_text, self.sets])


_WORKER: dict[str, tuple[cfgmod.Config, Loop]] = {}


def _loop_of(task: TuneTask) -> tuple[cfgmod.Config, Loop]:
    entry = _WORKER.get(task.key)
    if entry is None:
        cfg = cfgmod.from_text(task.config_text, task.source, task.sets)
        entry = (cfg, build_loop(cfg, "sccdc"))  # derived once per worker; trials swap gains
        _WORKER.clear()
        _WORKER[task.key] = entry
    return entry


def run_trial(task: TuneTask, x: dict[str, float] | None, best: float | None) -> Evaluation:
    """One trial on a worker: a pure function of (task, x); ``best`` only saves work.

    ``x``: the sampler's numbers by dimension name; None runs the config's own values.
    """
    cfg, base = _loop_of(task)
    start = time.perf_counter()
    if x is None:
        ev = evaluate(base, cfg, {}, task.u_limit, task.seeds, best)
    else:
        ev = evaluate(base, cfg, task.space.gains(cfg, x), task.u_limit, task.seeds, best, space=task.space,
                      fractions=task.space.fractions(x))
    ev.wall_s = time.perf_counter() - start
    if ev.metrics is not None:  # what the study keeps of a run: its figures, not its series
        ev.metrics = {k: ev.metrics[k] for k in ("tracking_error", "u_max_abs", "states", "barrier_crossed", "ok")}
    return ev


def _optuna() -> Any:
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna


def _distributions(dims: Sequence[Dimension]) -> dict[str, Any]:
    optuna = _optuna()
    return {d.name: optuna.distributions.FloatDistribution(d.lo, d.hi, log=d.log) for d in dims}


def _constraints(trial: Any) -> list[float]:
    """A finished trial's constraint values (<= 0: satisfied), in :data:`CONSTRAINTS` order."""
    have = trial.constraints
    return [float(have.get(c, 1.0)) for c in CONSTRAINTS]


def _sampler(name: str, seed: int) -> Any:
    optuna = _optuna()
    if name == "random":
        return optuna.samplers.RandomSampler(seed=seed)
    # the constraints come with each trial (Trial.set_constraint), which TPE reads
    return optuna.samplers.TPESampler(seed=seed, multivariate=True, constant_liar=True, n_startup_trials=20)


def _start_point(cfg: cfgmod.Config, loop: Loop, space: Space) -> dict[str, float] | None:
    """The config's own values as the sampler's numbers, when they lie inside the space."""
    x: dict[str, float] = {}
    z0: list[float] = []
    if space.top is not None:
        try:
            out = loop.law.compute(0.0, loop.x0, loop.q0)
        except ArithmeticError:  # the start crosses a barrier at t = 0: outside the space
            return None
        z0 = [space.z1_floor, *(abs(v) for v in loop.law.layout.z(out)[1:])]
    for d in space.dims:
        v = float(cfg.params[d.key][d.index])
        if d.key == "sccdc.L":
            assert space.top is not None
            v = (v - z0[d.index]) / (space.top[d.index] - z0[d.index])
        if not d.lo <= v <= d.hi:
            return None
        x[d.name] = v
    return x


def feasible_trials(study: Any) -> Iterator[Any]:
    """The trials that ran to the end within every constraint (not the pruned ones)."""
    optuna = _optuna()
    for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,)):
        if all(c <= 0.0 for c in _constraints(t)) and not t.user_attrs.get("pruned"):
            yield t


def tune(config_path: str, sets: Sequence[str], out: Path, *, trials: int, timeout_s: float | None, workers: int,
         seed: int, robust: int, fixed: Sequence[str], u_max: float | None, resume: bool, sampler: str = "tpe",
         engine: Any = None) -> dict[str, Any]:
    """Run (or continue) the study in ``out``; write tuned.yaml, summary.json and the figures."""
    if not 1 <= trials <= MAX_TRIALS:
        raise InputError(f"--trials {trials}: expected 1 to {MAX_TRIALS:,}")
    if not 0 <= robust <= 1000:
        raise InputError(f"--robust {robust}: expected 0 to 1000 draws")
    if sampler not in SAMPLERS:
        raise InputError(f"--sampler {sampler!r}: expected one of {', '.join(SAMPLERS)}")
    if timeout_s is not None and not (math.isfinite(timeout_s) and timeout_s > 0):
        raise InputError(f"--timeout {timeout_s!r}: expected a number of seconds > 0")
    if not 1 <= workers <= 1024:
        raise InputError(f"--workers {workers}: expected 1 to 1024")
    all_sets = [*sets, *([f"plant.u_max={u_max!r}"] if u_max is not None else [])]
    cfg = cfgmod.load(config_path, all_sets)
    loop = build_loop(cfg, "sccdc")
    space = search_space(cfg, loop, fixed, robust > 0)
    searched = {"condition (2)", *(("Assumption 2",) if "sccdc.L" not in fixed else ())}
    static = [f for f in check(loop, with_run=False).errors() if f.condition not in searched]
    if static:
        raise BadResultError("the config fails checks no gain of the search can change: "
                             + "; ".join(f"{f.condition}: {f.message}" for f in static))
    text = cfgmod.read_text_file(config_path, "params file")
    task = TuneTask(text, config_path, tuple(all_sets), cfg.plant.u_max, tuple(robust_seeds(seed, robust)), space)
    optuna = _optuna()
    storage = optuna.storages.RDBStorage(f"sqlite:///{out / 'study.db'}",
                                         engine_kwargs={"connect_args": {"timeout": 60}})
    description = {"config": config_path, "sets": all_sets, "dims": space.names, "robust": robust,
                   "seed": seed, "sampler": sampler}
    if resume:
        try:
            study = optuna.load_study(study_name=STUDY, storage=storage, sampler=_sampler(sampler, seed))
        except KeyError:
            raise InputError(f"--resume: {out / 'study.db'} holds no study to continue") from None
        if study.user_attrs.get("description") != description:
            raise InputError(f"--resume: the study in {out} was started with {study.user_attrs.get('description')}; "
                             "resume it with the same config, --set, --u-max, --fix, --robust, --seed and --sampler")
    else:
        study = optuna.create_study(study_name=STUDY, storage=storage, direction="minimize",
                                    sampler=_sampler(sampler, seed))
        study.set_user_attr("description", description)
    start_eval = run_trial(task, None, None)  # the config as given: its metrics, or why it is refused
    x0 = _start_point(cfg, loop, space)
    if not resume and x0 is not None:
        study.enqueue_trial(x0, user_attrs={"start": True})
    eng = engine or LocalEngine(workers)
    slots = max(1, getattr(eng, "workers", workers))  # trials in flight: one per worker of the engine
    done_before = len(study.trials)
    progress = Progress("tune", trials, " trials")
    dist = _distributions(space.dims)
    begin = time.monotonic()
    best = _best_value(study)
    feasible = sum(1 for _ in feasible_trials(study))
    in_flight: dict[Any, Any] = {}
    told = pruned = 0
    failures: Counter[str] = Counter()
    try:
        while told < trials:
            out_of_time = timeout_s is not None and time.monotonic() - begin > timeout_s
            while not out_of_time and len(in_flight) < slots and told + len(in_flight) < trials:
                trial = study.ask(dist)
                in_flight[eng.submit(run_trial, task, dict(trial.params), best)] = trial
            if not in_flight:
                break
            for fut in eng.wait_any(set(in_flight)):
                trial = in_flight.pop(fut)
                ev = eng.result(fut)
                if not isinstance(ev, Evaluation):  # the trial raised: told as failed, the study goes on
                    optuna = _optuna()
                    trial.set_user_attr("reason", f"internal error: {ev.get('internal_error')}"[:300])
                    study.tell(trial, state=optuna.trial.TrialState.FAIL)
                    told += 1
                    failures["internal error"] += 1
                    print(f"tune: trial {trial.number + 1} raised {ev.get('internal_error')}", file=sys.stderr)
                    continue
                _tell(study, trial, ev)
                told += 1
                if ev.feasible and ev.extra.get("pruned"):
                    pruned += 1
                elif ev.feasible:
                    feasible += 1
                    best = ev.objective if best is None else min(best, ev.objective)
                else:
                    failures[ev.worst] += 1
                progress(told, f"best {best:.4g} ({feasible} feasible, {pruned} pruned)" if best is not None else
                         "no feasible trial yet")
    finally:
        if engine is None:  # an engine passed in is its caller's to close, as in sweep()
            eng.close()
    progress.close()
    wall = time.monotonic() - begin
    return _finish(study, cfg, config_path, text, task, out, start_eval, wall, failures, eng.name, sampler,
                   done_before)


def _tell(study: Any, trial: Any, ev: Evaluation) -> None:
    """Tell Optuna a trial's outcome; the values it ran are kept, so tuned.yaml is exactly them."""
    for name in CONSTRAINTS:
        trial.set_constraint(name, ev.constraints[name])
    trial.set_user_attr("values", ev.values)
    trial.set_user_attr("reason", ev.reason[:300])
    trial.set_user_attr("robust_evaluated", ev.robust_evaluated)
    trial.set_user_attr("wall_s", ev.wall_s)
    trial.set_user_attr("pruned", bool(ev.extra.get("pruned")))
    trial.set_user_attr("robust_skipped", bool(ev.extra.get("robust_skipped")))
    if ev.metrics is not None:
        trial.set_user_attr("u_max_abs", ev.metrics["u_max_abs"])
    study.tell(trial, ev.objective)


def _best_value(study: Any) -> float | None:
    vals = [t.value for t in feasible_trials(study) if t.value is not None]
    return min(vals) if vals else None


def _start_doc(ev: Evaluation) -> dict[str, Any]:
    if ev.feasible and ev.metrics is not None:
        return ev.metrics
    return {"refused": ev.reason or f"constraint violated: {ev.worst}", "constraints": ev.constraints}


def _finish(study: Any, cfg: cfgmod.Config, config_path: str, text: str, task: TuneTask, out: Path,
            start_eval: Evaluation, wall: float, failures: Counter[str], engine: str, sampler: str,
            done_before: int) -> dict[str, Any]:
    feas = sorted(feasible_trials(study), key=lambda t: t.number)
    trials = study.get_trials(deepcopy=False)
    doc: dict[str, Any] = {
        "config": config_path, "sets": list(task.sets), "sampler": sampler, "engine": engine,
        "trials": len(trials), "trials_this_run": len(trials) - done_before, "feasible_trials": len(feas),
        "wall_s": wall, "robust_draws": len(task.seeds), "searched": task.space.names,
        "u_limit": task.u_limit, "start": _start_doc(start_eval),
        "pruned_trials": sum(1 for t in trials if t.user_attrs.get("pruned")),
        "robust_checked_trials": sum(1 for t in feas if t.user_attrs.get("robust_evaluated")),
        "trials_to_first_feasible": (feas[0].number + 1) if feas else None,
        "failed_constraints": dict(failures.most_common()),
    }
    if not feas:
        doc["best"] = None
        worst = failures.most_common(1)[0][0] if failures else "none"
        doc["verdict"] = f"no feasible gains in {len(trials)} trials; the constraint failed most: {worst}"
        _write_json(out / "summary.json", doc)
        _history(study, out)
        return doc
    best = min(feas, key=lambda t: (t.value, t.number))
    doc["trials_to_best"] = best.number + 1
    values: dict[str, list[float]] = best.user_attrs["values"]
    moved = {}
    if cfg.plant.engine == "mujoco" and not Path(cfg.plant.mjcf).is_absolute():
        # tuned.yaml lives elsewhere: its model path, relative to it, still names the same file
        from .core.mujoco_plant import resolve_mjcf

        moved["plant.mjcf"] = os.path.relpath(resolve_mjcf(cfg), out.resolve())
    tuned_text = cfgmod.rewrite_params_text(text, {**_overrides(task.sets), **moved, **values},
                                            str(out / "tuned.yaml"))
    header = (f"# Tuned by `sccdc tune` ({sampler}, {len(trials)} trials, {len(task.seeds)} robust draws) on "
              f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} from {config_path}"
              + (f" with {' '.join(task.sets)}" if task.sets else "")
              + f": steady max |e| {best.value:.4g} (trial {best.number + 1}).\n"
              f"# Searched: {', '.join(task.space.names)}.\n")
    (out / "tuned.yaml").write_text(header + tuned_text, encoding="utf-8")
    tuned_cfg = cfgmod.load(out / "tuned.yaml")
    tuned_loop = build_loop(tuned_cfg, "sccdc")
    res = simulate(tuned_loop)
    report = check(tuned_loop, with_run=False)
    doc["best"] = res.document(str(out / "tuned.yaml"), report.feasible)
    doc["best_values"] = values
    doc["verdict"] = (f"feasible gains found: steady max |e| {best.value:.4g} at max |u| "
                      f"{doc['best']['u_max_abs']:.4g} (trial {best.number + 1} of {len(trials)})")
    _write_json(out / "summary.json", doc)
    _history(study, out)
    start_res = simulate(build_loop(cfg, "sccdc")) if start_eval.feasible else None
    from .plots import tuned_vs_start

    tuned_vs_start(res, start_res, tuned_cfg, out / "tuned_vs_start.png")
    return doc


def _write_json(path: Path, doc: dict[str, Any]) -> None:
    path.write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")


def _overrides(sets: Sequence[str]) -> dict[str, Any]:
    """The ``--set`` values of a study, parsed (they go into tuned.yaml too)."""
    out = {}
    for text in sets:
        name, value = cfgmod.parse_override(text)
        out[name] = value
    return out


def _history(study: Any, out: Path) -> None:
    from .plots import tune_history

    rows = [(t.number, t.value if t.value is not None else NO_RESULT, all(c <= 0 for c in _constraints(t)))
            for t in study.get_trials(deepcopy=False) if t.value is not None]
    tune_history(rows, out / "history.png")


def check_resume(out: Path) -> None:
    if not (out / "study.db").exists():
        raise InputError(f"--resume: {out} holds no study.db of an earlier tune to continue")


def parse_fix(fixed: Sequence[str]) -> list[str]:
    """``--fix sccdc.b --fix eso.omega`` or ``--fix sccdc.b,eso.omega`` (checked by the search space)."""
    return [n.strip() for item in fixed for n in item.split(",") if n.strip()]
