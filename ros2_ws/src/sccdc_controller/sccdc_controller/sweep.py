"""``sccdc sweep``: Monte Carlo robustness study of one controller.

Each run draws, from the ranges of the example YAML (``sweep.*``), the true plant's
constants (disturbance amplitude and frequency, plant-parameter mismatch: the controller
keeps the nominal values), an initial state in ``[sweep.x0_lo, sweep.x0_hi]``, and an
initial disturbance-estimate error in ``[sweep.xe0_lo, sweep.xe0_hi]``. Initial states
outside the feasible set (Theorem 1's condition (2), Assumption 2) are refused and
counted, not run: the promise of zero violations holds inside the assumptions only.
Run ``i`` uses the seed ``S + i``, so any run is re-run alone with
``sccdc sweep CONFIG --runs 1 --seed S+i``. Runs are spread over ``--workers`` processes.
"""

from __future__ import annotations

import json
import os
import shlex
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .core import config as cfgmod
from .core.errors import ConfigError, SimulationError
from .core.feasibility import check
from .core.simulate import Stack, build_stack, simulate

_WORKER: dict[str, Any] = {}


@dataclass(frozen=True)
class Draw:
    seed: int
    constants: dict[str, float]
    x0: tuple[float, ...]
    xe0_error: tuple[float, ...]


def ranges(cfg: cfgmod.Config) -> dict[str, tuple[float, float]]:
    out = {}
    for name, value in cfg.params.items():
        if name.startswith(cfgmod.SWEEP_CONSTANT_PREFIX):
            lo, hi = value
            out[name[len(cfgmod.SWEEP_CONSTANT_PREFIX):]] = (float(min(lo, hi)), float(max(lo, hi)))
    unknown = set(out) - set(cfg.constants)
    if unknown:
        raise ConfigError(f"sweep.constants names {sorted(unknown)} that are not plant constants")
    return out


def draw(cfg: cfgmod.Config, seed: int) -> Draw:
    rng = np.random.default_rng(seed)
    consts = dict(cfg.constants)
    for name, (lo, hi) in ranges(cfg).items():
        consts[name] = float(rng.uniform(lo, hi))
    x0 = tuple(float(rng.uniform(lo, hi)) for lo, hi in zip(cfg["sweep.x0_lo"], cfg["sweep.x0_hi"], strict=True))
    xe = tuple(float(rng.uniform(lo, hi)) for lo, hi in zip(cfg["sweep.xe0_lo"], cfg["sweep.xe0_hi"], strict=True))
    return Draw(seed, consts, x0, xe)


def _init(config_path: str, sets: list[str], law: str) -> None:
    cfg = cfgmod.load(config_path, sets)
    _WORKER.update(cfg=cfg, law=law, stack=build_stack(cfg, law))


def run_draw(seed: int) -> dict[str, Any]:
    cfg: cfgmod.Config = _WORKER["cfg"]
    law: str = _WORKER["law"]
    d = draw(cfg, seed)
    # the controller and observer see the nominal model, the measured x(0), and an
    # initial disturbance estimate off by the drawn error (the true Delta(0, x0) is 0 here
    # only by chance, so the error is relative to it)
    base: Stack = _WORKER["stack"]
    run_cfg = cfg.with_overrides([f"plant.x0={list(d.x0)}", f"eso.xhat0={list(d.x0)}",
                                  f"eso.xe0={[_delta0(base, d, i) + e for i, e in enumerate(d.xe0_error)]}"])
    stack = build_stack(run_cfg, law)
    stack.plant_constants = tuple(d.constants[c] for c in stack.plant.constant_names)
    report = check(stack, with_run=False)
    row: dict[str, Any] = {"seed": seed, "constants": d.constants, "x0": d.x0, "xe0_error": d.xe0_error}
    if not report.feasible:
        row["refused"] = "; ".join(f.condition for f in report.findings if f.level == "error")
        return row
    try:
        res = simulate(stack, float(cfg["sweep.duration_s"]))
    except SimulationError as exc:
        row["error"] = str(exc)
        return row
    k_c = np.array(cfg["plant.k_c"], dtype=float)
    margin = (k_c - np.abs(res.x)) / k_c
    row.update(
        refused=None,
        violations=int(np.count_nonzero(margin < 0.0)),
        min_margin=float(np.min(margin)) if margin.size else None,
        worst_state=int(np.argmin(np.min(margin, axis=0))) + 1 if margin.size else None,
        barrier_crossed=None if res.barrier_crossed is None else str(res.barrier_crossed),
        steady_error=float(np.max(np.abs((res.x[:, 0] - res.x1d)[res.t >= res.t[-1] / 2]))),
    )
    return row


def _delta0(stack: Stack, d: Draw, i: int) -> float:
    consts = tuple(d.constants[c] for c in stack.plant.constant_names)
    return float(stack.funcs.delta((0.0,), d.x0, consts)[i])


def sweep(config_path: str, sets: list[str], law: str, runs: int, seed: int, workers: int,
          out: Path | None) -> dict[str, Any]:
    cfg = cfgmod.load(config_path, sets)
    ranges(cfg)
    start = time.perf_counter()
    seeds = [seed + i for i in range(runs)]
    rows: list[dict[str, Any]] = []
    tty = sys.stderr.isatty()
    if workers <= 1:
        _init(config_path, sets, law)
        iterator: Any = map(run_draw, seeds)
    else:
        pool = ProcessPoolExecutor(max_workers=workers, initializer=_init, initargs=(config_path, sets, law))
        iterator = pool.map(run_draw, seeds, chunksize=max(1, runs // (workers * 20)))
    for k, row in enumerate(iterator, start=1):
        rows.append(row)
        if tty or k == runs or k % max(1, runs // 10) == 0:
            bad = sum(1 for r in rows if r.get("violations"))
            print(f"\r  sweep: {k}/{runs} runs, {bad} with violations, {time.perf_counter() - start:.0f} s",
                  end="\n" if not tty or k == runs else "", file=sys.stderr, flush=True)
    if workers > 1:
        pool.shutdown()
    wall = time.perf_counter() - start
    ran = [r for r in rows if r.get("refused") is None and "error" not in r]
    margins = np.array([r["min_margin"] for r in ran], dtype=float)
    worst = min(ran, key=lambda r: r["min_margin"]) if ran else None
    doc = {
        "config": config_path, "sets": sets, "controller": law, "runs": runs, "seed": seed,
        "workers": workers, "wall_s": wall, "duration_s": float(cfg["sweep.duration_s"]),
        "ran": len(ran), "refused": sum(1 for r in rows if r.get("refused")),
        "errors": sum(1 for r in rows if "error" in r),
        "runs_with_violations": sum(1 for r in ran if r["violations"]),
        "barrier_crossings": sum(1 for r in ran if r["barrier_crossed"]),
        "min_margin_percentiles": {str(p): float(np.percentile(margins, p)) for p in (0, 1, 5, 25, 50)}
        if margins.size else {},
        "worst": worst,
        # with the run's --set values, or the rerun draws from other ranges
        "rerun_worst": None if worst is None else shlex.join(
            ["bin/sccdc", "sweep", config_path, *cfgmod.set_args(sets), "--controller", law, "--runs", "1",
             "--seed", str(worst["seed"])]),
    }
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        (out / "sweep.json").write_text(json.dumps({**doc, "rows": rows}, indent=2) + "\n", encoding="utf-8")
        if margins.size:
            _histogram(margins, out / "sweep_margins.png", doc)
    return doc


def _histogram(margins: np.ndarray, path: Path, doc: dict[str, Any]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.hist(margins, bins=40, color="tab:blue")
    ax.axvline(0.0, color="red", label="constraint")
    ax.set_xlabel("smallest margin min_i,t (k_ci - |x_i|)/k_ci of a run")
    ax.set_ylabel("runs")
    ax.set_title(f"{doc['controller']}: {doc['ran']} runs, {doc['runs_with_violations']} with violations")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def default_workers() -> int:
    return max(1, len(os.sched_getaffinity(0)))
