"""``sccdc sweep``: Monte Carlo robustness study of one controller.

Each run draws, from the ranges of the example YAML (``sweep.*``), the true plant's
constants (disturbance amplitude and frequency, plant-parameter mismatch: the controller
keeps the nominal values), an initial state in ``[sweep.x0_lo, sweep.x0_hi]``, and an
initial disturbance-estimate error in ``[sweep.xe0_lo, sweep.xe0_hi]``. Initial states
outside the feasible set (the initial state outside a constraint, Theorem 1's condition
(2)) are refused and counted with the condition, the value and the bound, not run: the
promise of zero violations holds inside the assumptions only.

A run is a pure function of ``(config, law, seed)`` (:func:`run_draw`); run ``i`` uses the
seed ``S + i``, so any run is rerun alone with ``sccdc sweep CONFIG --runs 1 --seed S+i``.
Results are written to ``DIR/runs.jsonl`` as they arrive, in any order, so memory stays
bounded for large studies and ``--resume`` reruns only what is not on disk; the summary
(``sweep.json``) comes from the file. Runs go to ``--workers`` local processes (or a Dask
cluster, :mod:`.cluster`).
"""

from __future__ import annotations

import json
import os
import shlex
import time
from array import array
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .app import Progress
from .cluster import DaskEngine, LocalEngine
from .core import config as cfgmod
from .core.config import LawName
from .core.draws import draw, draw_loop
from .core.errors import BadResultError, InputError, SimulationError
from .core.feasibility import check
from .core.simulate import Loop, build_loop, simulate, step_budget

MAX_RUNS = 10_000_000
MAX_SEED = 2**62


@dataclass(frozen=True)
class SweepTask:
    """What a worker needs to run any draw: picklable, and the same on every engine."""

    config_text: str
    source: str
    sets: tuple[str, ...]
    law: LawName

    @property
    def key(self) -> str:
        return json.dumps([self.config_text, self.sets, self.law])


#: per worker process: the config and the loop of each task, built (and derived) once
_WORKER: dict[str, tuple[cfgmod.Config, Loop]] = {}


def _loop_of(task: SweepTask) -> tuple[cfgmod.Config, Loop]:
    entry = _WORKER.get(task.key)
    if entry is None:
        cfg = cfgmod.from_text(task.config_text, task.source, task.sets)
        entry = (cfg, build_loop(cfg, task.law))
        _WORKER.clear()  # one task at a time per worker: keep memory flat
        _WORKER[task.key] = entry
    return entry


def run_draw(task: SweepTask, seed: int) -> dict[str, Any]:
    """One run of the sweep: a pure function of ``(task, seed)``."""
    cfg, base = _loop_of(task)
    d = draw(cfg, seed)
    loop, refused = draw_loop(base, cfg, seed)
    row: dict[str, Any] = {"seed": seed, "constants": d.constants, "x0": d.x0, "xe0_error": d.xe0_error}
    if refused:
        row["refused"] = refused
        return row
    try:
        res = simulate(loop, cfg.sweep.duration_s)
    except SimulationError as exc:
        row["error"] = str(exc)
        return row
    m = res.document(task.source, True)
    margins = [s["min_margin"] for s in m["states"]]
    finite = [v for v in margins if v is not None]
    row.update(
        refused=None,
        violations=res.metrics.violation_total,
        margins=margins,
        min_margin=min(finite) if finite else None,
        worst_state=(margins.index(min(finite)) + 1) if finite else None,
        barrier_crossed=None if res.barrier_crossed is None else str(res.barrier_crossed),
        diverged=res.diverged,
        steady_error=m["tracking_error"]["max_abs_steady"],
        u_max_abs=m["u_max_abs"],
        u_saturated_s=m["u_saturated_s"],
    )
    return row


def default_workers() -> int:
    return max(1, len(os.sched_getaffinity(0)))


def check_args(runs: int, seed: int, workers: int | None) -> int:
    """Validate the sweep's numbers (InputError naming the option and what is valid)."""
    if not 1 <= runs <= MAX_RUNS:
        raise InputError(f"--runs {runs}: expected 1 to {MAX_RUNS:,} runs")
    if not 0 <= seed <= MAX_SEED - runs:
        raise InputError(f"--seed {seed}: expected 0 to {MAX_SEED - runs} (the seeds S .. S + runs - 1 must be "
                         "non-negative 62-bit integers)")
    return check_workers(workers)


def check_workers(workers: int | None) -> int:
    """``--workers`` (default: every CPU this process may use), checked against those CPUs."""
    cpus = default_workers()
    w = cpus if workers is None else workers
    if not 1 <= w <= cpus:
        raise InputError(f"--workers {w}: this machine has {cpus} CPUs for this process; expected 1 to {cpus} "
                         "local workers (more needs a cluster: --scheduler)")
    return w


# ------------------------------------------------------------------------------------
# the study
# ------------------------------------------------------------------------------------
RESULTS = "runs.jsonl"


def _ends_mid_line(path: Path) -> bool:
    with path.open("rb") as f:
        if f.seek(0, 2) == 0:
            return False
        f.seek(-1, 2)
        return f.read(1) != b"\n"


def _done_seeds(path: Path, lo: int, hi: int) -> set[int]:
    done: set[int] = set()
    if not path.exists():
        return done
    with path.open(encoding="utf-8") as f:
        for line in f:
            try:
                seed = int(json.loads(line)["seed"])
            except (ValueError, KeyError, TypeError):
                continue  # a line cut by a kill: that run is rerun
            if lo <= seed < hi:
                done.add(seed)
    return done


def read_rows(path: Path, lo: int, hi: int) -> Iterator[dict[str, Any]]:
    """The rows of ``runs.jsonl`` for seeds in ``[lo, hi)``, each once (the first written)."""
    seen: set[int] = set()
    with path.open(encoding="utf-8") as f:
        for line in f:
            try:
                row = json.loads(line)
                seed = int(row["seed"])
            except (ValueError, KeyError, TypeError):
                continue
            if lo <= seed < hi and seed not in seen:
                seen.add(seed)
                yield row


def sweep(config_path: str, sets: list[str], law: LawName, runs: int, seed: int, workers: int | None,
          out: Path, *, resume: bool = False, engine: Any = None,
          on_row: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """Run the study; rows go to ``out/runs.jsonl`` as they come, the summary to ``out/sweep.json``."""
    w = check_args(runs, seed, workers)
    cfg = cfgmod.load(config_path, sets)
    step_budget(cfg, cfg.sweep.duration_s, 10**8)
    loop = build_loop(cfg, law)
    base_report = check(loop, with_run=False)
    static_errors = [f for f in base_report.errors() if f.condition not in ("initial state", "condition (2)")]
    if static_errors:
        raise BadResultError("the sweep's config fails checks that no draw can change: "
                             + "; ".join(f"{f.condition}: {f.message}" for f in static_errors))
    task = SweepTask(Path(config_path).read_text(encoding="utf-8"), config_path, tuple(sets), law)
    eng = engine or LocalEngine(w)
    rerun = ["bin/sccdc", "sweep", config_path, *cfgmod.set_args(sets), "--controller", law, "--runs", "1", "--seed"]
    # short runs go to a cluster in batches: a Dask task costs about a millisecond of its own
    batch = 1 if round(cfg.sweep.duration_s / cfg.dt_s) >= 5000 else 10
    results = out / RESULTS
    done = _done_seeds(results, seed, seed + runs) if resume else set()
    todo = (s for s in range(seed, seed + runs) if s not in done)
    start = time.perf_counter()
    progress = Progress("sweep", runs, " runs", already=len(done))
    bad = 0
    count = len(done)
    runs_of = eng.run(run_draw, task, todo, batch) if isinstance(eng, DaskEngine) else eng.run(run_draw, task, todo)
    with results.open("a", encoding="utf-8") as f:
        if _ends_mid_line(results):
            f.write("\n")  # a kill cut the last row: the next must not be glued to it
        for s, out_row in runs_of:
            # a run that raised: said with its seed and the command that reruns it; the sweep goes on
            row = out_row if "internal_error" not in out_row else {
                "seed": s, "error": f"internal error: {out_row['internal_error']}",
                "rerun": shlex.join([*rerun, str(s)])}
            f.write(json.dumps(row) + "\n")
            f.flush()
            count += 1
            bad += bool(row.get("violations"))
            if on_row is not None:
                on_row(row)
            progress(count, f"{bad} with violations")
    progress.close()
    if engine is None:
        eng.close()
    wall = time.perf_counter() - start
    doc = summarize(results, config_path, sets, law, runs, seed, eng.name, wall, len(done), cfg.n)
    doc["figures"] = []
    flat = array("d")  # every run's per-state margins, 8 bytes each (a 10^6-run study: 16 MB at n = 2)
    for r in read_rows(results, seed, seed + runs):
        if r.get("margins"):
            flat.extend(np.nan if v is None else v for v in r["margins"][:cfg.n])
    margins = np.frombuffer(flat, dtype=float).reshape(-1, cfg.n) if len(flat) else np.zeros((0, cfg.n))
    if len(margins):
        from .plots import sweep_margins

        sweep_margins(margins, out / "sweep_margins.png", law, doc["ran"], doc["runs_with_violations"])
        doc["figures"].append("sweep_margins.png")
    (out / "sweep.json").write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    return doc


def _pct(values: Sequence[float]) -> dict[str, float]:
    if not len(values):
        return {}
    arr = np.frombuffer(values, dtype=float) if isinstance(values, array) else np.asarray(values, dtype=float)
    return {str(p): float(np.percentile(arr, p)) for p in (0, 1, 5, 25, 50, 75, 95, 99, 100)}


def summarize(results: Path, config_path: str, sets: list[str], law: LawName, runs: int, seed: int, engine: str,
              wall_s: float, resumed: int, n: int) -> dict[str, Any]:
    """The summary of the rows on disk for the seeds ``S .. S + runs - 1`` (order-independent)."""
    ran = refused = errors = violated = crossings = diverged = 0
    reasons: dict[str, int] = {}
    refusals: list[dict[str, Any]] = []
    error_rows: list[dict[str, Any]] = []
    worst: dict[str, Any] | None = None
    # 8 bytes a value, not a Python float's 32: a 10^6-run summary holds a few tens of MB
    mins = array("d")
    per_state = [array("d") for _ in range(n)]
    steady = array("d")
    umax = array("d")
    saturated = 0
    for r in read_rows(results, seed, seed + runs):
        if r.get("refused"):
            refused += 1
            cond = str(r["refused"]).split(":")[0]
            reasons[cond] = reasons.get(cond, 0) + 1
            if len(refusals) < 10:
                refusals.append({"seed": r["seed"], "reason": r["refused"]})
            continue
        if "error" in r:
            errors += 1
            if len(error_rows) < 10:
                error_rows.append({"seed": r["seed"], "error": r["error"], "rerun": r.get("rerun")})
            continue
        ran += 1
        violated += bool(r["violations"])
        crossings += bool(r["barrier_crossed"])
        diverged += bool(r.get("diverged"))
        if r["min_margin"] is not None:
            mins.append(r["min_margin"])
            if worst is None or r["min_margin"] < worst["min_margin"]:
                worst = r
        for i, v in enumerate(r["margins"][:n]):
            if v is not None:
                per_state[i].append(v)
        if r["steady_error"] is not None:
            steady.append(r["steady_error"])
        if r["u_max_abs"] is not None:
            umax.append(r["u_max_abs"])
        saturated += bool(r.get("u_saturated_s"))
    rerun = shlex.join(["bin/sccdc", "sweep", config_path, *cfgmod.set_args(sets), "--controller", law,
                        "--runs", "1", "--seed", str(worst["seed"])]) if worst else None
    return {
        "config": config_path, "sets": sets, "controller": law, "runs": runs, "seed": seed, "engine": engine,
        "wall_s": wall_s, "resumed_from_disk": resumed, "results": RESULTS,
        "ran": ran, "refused": refused, "errors": errors, "missing": runs - ran - refused - errors,
        "refused_by_condition": reasons, "refusal_examples": refusals, "error_examples": error_rows,
        "runs_with_violations": violated, "barrier_crossings": crossings, "diverged": diverged,
        "runs_saturated": saturated,
        "min_margin_percentiles": _pct(mins),
        "margin_percentiles_per_state": {f"x{i + 1}": _pct(v) for i, v in enumerate(per_state)},
        "steady_error_percentiles": _pct(steady),
        "u_max_abs_percentiles": _pct(umax),
        "worst": worst,
        # with the run's --set values, or the rerun draws from other ranges
        "rerun_worst": rerun,
    }
