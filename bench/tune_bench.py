"""Benchmark of ``sccdc tune`` (not a test): the targets of issue 13, TPE against random search.

Run: ``bin/sccdc-bench-tune`` (or ``python bench/tune_bench.py [--cases ex1,ex2,flex]`` in the
env). For every case it runs ``bin/sccdc tune`` twice with the same budget (trials,
timeout, workers, robust draws, seed), once with Optuna's TPE and once with random search,
then checks the tuned config on fresh draws (``bin/sccdc sweep --runs 100``: seeds the
tune never saw). Writes ``docs/tuning.json`` (every figure), ``docs/tuning-history.png``
(best feasible steady error against trial, both samplers, every case) and prints the
Markdown table docs/tuning.md shows. The runs stay in ``out/tune-bench/<case>-<sampler>``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from sccdc_controller.app import guarded

ROOT = Path(__file__).resolve().parents[1]
SCCDC = str(ROOT / "bin" / "sccdc")
PRINTED1 = ["--set", "sccdc.k=[40,50]", "--set", "sccdc.b=[3,0.1]", "--set", "sccdc.L=[1,50]",
            "--set", "eso.omega=[200,300]"]
PRINTED2 = ["--set", "sccdc.b=[0.05,0.6,10]", "--set", "sccdc.L=[1,20,25]"]
#: name -> (what, config, tune arguments, target steady error or None, the reference it is judged against)
CASES: dict[str, tuple[str, str, list[str], float | None, str]] = {
    "ex1": ("Example 1 from the paper's printed gains, |u| <= 1e4", "config/example1.yaml",
            [*PRINTED1, "--u-max", "1e4"], 7.91e-4, "our FNRCDC's 7.91e-4 (shipped SCCDC: 1.37e-3 at |u| 1.05e5)"),
    "ex2": ("Example 2 from the paper's printed b and L, |u| <= 14.48 (the shipped run's peak)",
            "config/example2.yaml", [*PRINTED2, "--u-max", "14.48"], 3.95e-4, "the shipped SCCDC's 3.95e-4"),
    "flex": ("flexible joint (order 4, not shipped) from a first guess, |u| <= 2 (plant.u_max)",
             "bench/plants/flexjoint.yaml", ["--set", "reference.fade_s=1.0"], 1.14e-3,
             "by hand, ten check/simulate rounds: 1.14e-3 at |u| 0.246"),
}


def run(cmd: list[str], log: Path) -> int:
    with log.open("w", encoding="utf-8") as f:
        return subprocess.run(cmd, cwd=ROOT, stdout=f, stderr=subprocess.STDOUT, check=False).returncode


def history(db: Path) -> list[tuple[int, float | None]]:
    """Best feasible objective after each trial (None before the first feasible)."""
    import optuna

    study = optuna.load_study(study_name="sccdc-tune", storage=f"sqlite:///{db}")
    best: float | None = None
    out = []
    for t in study.get_trials(deepcopy=False):
        ok = t.value is not None and all(v <= 0 for v in t.constraints.values()) and not t.user_attrs.get("pruned")
        if ok and (best is None or t.value < best):
            best = t.value
        out.append((t.number + 1, best))
    return out


def verify(case_dir: Path, runs: int, workers: int) -> dict[str, Any]:
    """The tuned config on ``runs`` fresh draws of its sweep.* ranges (seeds 10^6 on)."""
    out = case_dir / "sweep"
    shutil.rmtree(out, ignore_errors=True)
    rc = run([SCCDC, "sweep", str(case_dir / "tuned.yaml"), "--runs", str(runs), "--seed", "1000000",
              "--workers", str(workers), "--out", str(out)], case_dir / "sweep.log")
    doc = json.loads((out / "sweep.json").read_text(encoding="utf-8")) if (out / "sweep.json").exists() else {}
    return {"exit": rc, "runs": runs, "violating_runs": doc.get("runs_with_violations"),
            "refused": doc.get("refused"), "barrier_crossings": doc.get("barrier_crossings"),
            "saturated_runs": doc.get("runs_saturated"),
            "steady_median": (doc.get("steady_error_percentiles") or {}).get("50"),
            "steady_worst": (doc.get("steady_error_percentiles") or {}).get("100"),
            "u_max_worst": (doc.get("u_max_abs_percentiles") or {}).get("100")}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", default=",".join(CASES), help=f"comma-separated, of {', '.join(CASES)}")
    ap.add_argument("--trials", type=int, default=400)
    ap.add_argument("--timeout", type=float, default=900.0, help="seconds per tune (the issue's 15 minutes)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--robust", type=int, default=20)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--verify-runs", type=int, default=100)
    ap.add_argument("--json", default=str(ROOT / "docs" / "tuning.json"))
    ap.add_argument("--reverify", metavar="DIR",
                    help="only check the tuned configs of an earlier run under DIR (its <case>-<sampler> folders) "
                         "on fresh draws again, and update --json")
    args = ap.parse_args()
    if args.reverify:
        return reverify(Path(args.reverify), Path(args.json), args.verify_runs, args.workers)
    cases = [c for c in args.cases.split(",") if c]
    unknown = [c for c in cases if c not in CASES]
    if unknown:
        print(f"--cases {','.join(unknown)}: expected some of {', '.join(CASES)}", file=sys.stderr)
        return 2
    base = ROOT / "out" / "tune-bench"
    doc: dict[str, Any] = {
        "machine": f"{platform.node()} {platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}",
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "budget": {"trials": args.trials, "timeout_s": args.timeout, "workers": args.workers,
                   "robust": args.robust, "seed": args.seed},
        "cases": {},
    }
    old = Path(args.json)
    if old.exists():  # keep the cases not rerun
        doc["cases"] = json.loads(old.read_text(encoding="utf-8")).get("cases", {})
    for name in cases:
        what, config, extra, target, reference = CASES[name]
        entry: dict[str, Any] = {"what": what, "config": config, "args": extra, "target": target,
                                 "reference": reference}
        for sampler in ("tpe", "random"):
            case_dir = base / f"{name}-{sampler}"
            shutil.rmtree(case_dir, ignore_errors=True)
            case_dir.parent.mkdir(parents=True, exist_ok=True)
            cmd = [SCCDC, "tune", config, *extra, "--trials", str(args.trials), "--timeout", str(args.timeout),
                   "--workers", str(args.workers), "--robust", str(args.robust), "--seed", str(args.seed),
                   "--sampler", sampler, "--out", str(case_dir)]
            print(f"{name} {sampler}: {' '.join(cmd[1:])}", flush=True)
            start = time.monotonic()
            rc = run(cmd, case_dir.parent / f"{name}-{sampler}.log")
            wall = time.monotonic() - start
            s = json.loads((case_dir / "summary.json").read_text(encoding="utf-8"))
            best = s.get("best") or {}
            row = {
                "exit": rc, "wall_s": wall, "tune_wall_s": s["wall_s"], "trials": s["trials"],
                "feasible_trials": s["feasible_trials"], "pruned_trials": s.get("pruned_trials"),
                "trials_to_first_feasible": s["trials_to_first_feasible"], "trials_to_best": s.get("trials_to_best"),
                "steady": (best.get("tracking_error") or {}).get("max_abs_steady"),
                "u_max_abs": best.get("u_max_abs"), "values": s.get("best_values"),
                "start": s["start"].get("refused") or s["start"].get("tracking_error"),
                "failed_constraints": s["failed_constraints"],
                "history": history(case_dir / "study.db"),
                "command": "bin/sccdc " + " ".join(cmd[1:]),
            }
            if rc == 0:
                row["verify"] = verify(case_dir, args.verify_runs, args.workers)
            entry[sampler] = row
            print(f"  exit {rc}, {wall:.0f} s, best {row['steady']}, |u| {row['u_max_abs']}, first feasible at "
                  f"{row['trials_to_first_feasible']}, best at {row['trials_to_best']}, verify {row.get('verify')}",
                  flush=True)
        doc["cases"][name] = entry
        Path(args.json).write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    figure(doc, ROOT / "docs" / "tuning-history.png")
    print(table(doc))
    return 0


def reverify(base: Path, json_path: Path, runs: int, workers: int) -> int:
    doc = json.loads(json_path.read_text(encoding="utf-8"))
    for name, entry in doc["cases"].items():
        for sampler in ("tpe", "random"):
            row = entry.get(sampler)
            case_dir = base / f"{name}-{sampler}"
            if row and row["exit"] == 0 and (case_dir / "tuned.yaml").exists():
                row["verify"] = verify(case_dir, runs, workers)
                print(f"{name} {sampler}: {row['verify']}", flush=True)
    json_path.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    print(table(doc))
    return 0


def figure(doc: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cases = list(doc["cases"].items())
    fig, axes = plt.subplots(1, len(cases), figsize=(5 * len(cases), 3.8), squeeze=False)
    for ax, (_name, entry) in zip(axes[0], cases, strict=True):
        for sampler, color in (("tpe", "tab:blue"), ("random", "tab:orange")):
            row = entry.get(sampler)
            if not row:
                continue
            pts = [(n, b) for n, b in row["history"] if b is not None]
            if pts:
                ax.step([p[0] for p in pts], [p[1] for p in pts], where="post", color=color,
                        label=f"{sampler} ({row['trials']} trials, {row['tune_wall_s'] / 60:.1f} min)")
        if entry.get("target"):
            ax.axhline(entry["target"], color="k", ls="--", lw=1, label=f"reference {entry['target']:.3g}")
        ax.set_yscale("log")
        ax.set_xlabel("trial")
        ax.set_title(entry["what"], fontsize=8)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    axes[0][0].set_ylabel("best feasible steady max |x1 - x1d|")
    fig.suptitle(f"sccdc tune: TPE against random search, same budget ({doc['date']}, {doc['machine']})",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _g(v: Any) -> str:
    return "-" if v is None else (f"{v:.3g}" if isinstance(v, float) else str(v))


def table(doc: dict[str, Any]) -> str:
    lines = ["| case | sampler | steady max e | max u | reference | first feasible / best at trial | trials | "
             "wall | fresh draws: violating / saturating |", "|---|---|---|---|---|---|---|---|---|"]
    for entry in doc["cases"].values():
        for sampler in ("tpe", "random"):
            r = entry.get(sampler)
            if not r:
                continue
            v = r.get("verify") or {}
            lines.append(f"| {entry['what']} | {sampler} | {_g(r['steady'])} | {_g(r['u_max_abs'])} | "
                         f"{_g(entry['target'])} | {_g(r['trials_to_first_feasible'])} / {_g(r['trials_to_best'])} | "
                         f"{r['trials']} | {r['tune_wall_s'] / 60:.1f} min | "
                         f"{_g(v.get('violating_runs'))} / {_g(v.get('saturated_runs'))} of {_g(v.get('runs'))} |")
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(guarded("bench/tune_bench.py", main))
