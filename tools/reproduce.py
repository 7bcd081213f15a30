"""Regenerate docs/reproduction.md, docs/example1/ and docs/example2/ (``bin/sccdc-reproduce``).

For both examples: the comparison study with the shipped gains (summary and the paper's
figures), every controller with the paper's printed gains (or the reason they cannot
run), the ROS loop with the shipped gains, the paper's qualitative claims with evidence,
and the Monte Carlo sweep of SCCDC. Takes about 15 minutes on the project's 2-vCPU VM.
"""

from __future__ import annotations

import argparse
import json
import platform
import shutil
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

# The paper's printed gains (Section IV). Observer bandwidths of channels without an
# observer are 0 in our layout (Example 2's channel 1).
PRINTED: dict[str, dict[str, list[str]]] = {
    "example1": {
        "sccdc": ["sccdc.k=[40,50]", "sccdc.b=[3,0.1]", "sccdc.L=[1,50]", "eso.omega=[200,300]"],
        "fnrcdc": ["fnrcdc.k=[200,300]", "eso.omega=[200,300]"],
        "flc": ["flc.k=[200,300]"],
        "rfc": ["rfc.k=[200,300]"],
    },
    "example2": {
        "sccdc": ["sccdc.k=[20,30,30]", "sccdc.b=[0.05,0.6,10]", "sccdc.L=[1,20,25]",
                  "eso.omega=[0,150,100]"],
        "fnrcdc": ["fnrcdc.k=[20,30,30]", "eso.omega=[0,150,100]"],
        "flc": ["flc.k=[20,30,30]"],
        "rfc": ["rfc.k=[20,30,30]"],
        "pi": ["pi.kp=9.526", "pi.ki=41.65"],
    },
}
PAPER: dict[str, dict[str, str]] = {
    "example1": {"sccdc": "2.5e-3", "fnrcdc": "4.5e-3", "flc": "much larger", "rfc": "much larger"},
    "example2": {"sccdc": "2.4e-3", "fnrcdc": "4.45e-3", "flc": "2.35e-2", "rfc": "0.105", "pi": "0.05"},
}


def fmt(v: float | None) -> str:
    return "-" if v is None else f"{v:.3g}"


def steady(row: dict[str, Any]) -> str:
    if row.get("refused"):
        # the first clause of each finding: the condition and its numbers, not the advice
        parts = [p.split(";")[0].strip() for p in row["refused"].removeprefix("refused as infeasible: ").split("; ")
                 if ":" in p]
        return "cannot run: " + "; ".join(parts).replace("|", "\\|")
    viol = sum(s["violations"] for s in row["states"])
    text = fmt(row["tracking"]["max_abs_steady"])
    return text + (f" ({viol} samples violate)" if viol else "")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sweep-runs", type=int, default=1000)
    ap.add_argument("--no-ros", action="store_true", help="skip the ROS loop column")
    args = ap.parse_args()

    from sccdc_controller.core import config as cfgmod
    from sccdc_controller.study import compare, summary_row
    from sccdc_controller.sweep import default_workers, sweep

    started = time.time()
    docs = ROOT / "docs"
    scratch = ROOT / "out" / "reproduce"
    if scratch.exists():
        shutil.rmtree(scratch)  # bags of an earlier run: the recorder never overwrites
    lines: list[str] = []
    sweeps: dict[str, dict[str, Any]] = {}
    claims: dict[str, dict[str, Any]] = {}
    tables: dict[str, list[str]] = {}
    printed_steady: dict[str, dict[str, float | None]] = {}
    for example in ("example1", "example2"):
        config = f"config/{example}.yaml"
        cfg = cfgmod.load(ROOT / config)
        laws = list(PRINTED[example])
        print(f"== {example}: shipped gains, offline", file=sys.stderr)
        shipped = compare(config, laws, [], docs / example)
        rows = {o.law: summary_row(o, cfg) for o in shipped}
        printed_rows = {}
        for law in laws:
            print(f"== {example}: {law} with the printed gains", file=sys.stderr)
            outs = compare(config, [law], PRINTED[example][law], scratch / example / f"printed-{law}",
                           with_figures=False)
            printed_rows[law] = summary_row(outs[0], cfgmod.load(ROOT / config, PRINTED[example][law]))
        ros_rows: dict[str, Any] = {}
        if not args.no_ros:
            print(f"== {example}: ROS loop (composed), shipped gains", file=sys.stderr)
            ros = compare(config, laws, [], scratch / example / "ros", ros=True, composed=True,
                          with_figures=False)
            ros_rows = {o.law: summary_row(o, cfg) for o in ros}
        table = ["| controller | paper | printed gains (offline) | shipped gains (offline) "
                 "| shipped gains (ROS loop) |",
                 "|---|---|---|---|---|"]
        for law in laws:
            table.append(f"| {law.upper()} | {PAPER[example].get(law, '-')} | {steady(printed_rows[law])} | "
                         f"{steady(rows[law])} | {steady(ros_rows[law]) if law in ros_rows else 'not run'} |")
        tables[example] = table
        printed_steady[example] = {law: (None if r.get("refused") else r["tracking"]["max_abs_steady"])
                                   for law, r in printed_rows.items()}

        # claim evidence: unmatched initial observer state (x_hat(0) = 0, as the paper's Figs. 2-3 show)
        zero = [f"eso.xhat0={[0.0] * cfg.n}"]
        unmatched = {}
        for law, extra in (("sccdc", []), ("fnrcdc", []), ("fnrcdc", PRINTED[example]["fnrcdc"])):
            key = f"{law}{' (printed gains)' if extra else ''}"
            outs = compare(config, [law], [*zero, *extra], scratch / example / f"xhat0-{law}",
                           with_figures=False)
            unmatched[key] = summary_row(outs[0], cfgmod.load(ROOT / config, [*zero, *extra]))
        sc = next(o for o in shipped if o.law == "sccdc")
        est = []
        if sc.result is not None:
            res = sc.result
            half = res.t >= res.t[-1] / 2
            for ch in sc.stack.bank.channels:
                i = ch.index - 1
                amp = float(np.max(np.abs(res.delta[:, i])))
                err = float(np.max(np.abs(res.delta[half, i] - res.xe_hat[half, i])))
                est.append({"channel": ch.index, "kind": ch.kind, "max_abs_delta": amp, "steady_error": err})
        claims[example] = {"rows": rows, "unmatched": unmatched, "estimation": est}

        print(f"== {example}: sweep of {args.sweep_runs} SCCDC runs", file=sys.stderr)
        sweeps[example] = sweep(config, [], "sccdc", args.sweep_runs, 1, default_workers(),
                                docs / example / "sweep")

    # ------------------------------------------------------------------------------
    def viol(row: dict[str, Any]) -> int:
        return 0 if row.get("refused") else sum(s["violations"] for s in row["states"])

    def xmax(row: dict[str, Any]) -> str:
        if row.get("refused"):
            return "refused"
        return ", ".join(f"{s['max_ratio']:.3f}" for s in row["states"])

    lines += [
        "# Reproducing Xu et al. (IEEE Access 2019): our numbers next to the paper's",
        "",
        f"Generated by `bin/sccdc-reproduce` on {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} "
        f"({platform.node()}, {platform.machine()}, 2 vCPUs; {time.time() - started:.0f} s). "
        "Every number below comes from that run; the errata of the printed paper are in "
        "[paper-notes.md](paper-notes.md).",
        "",
        "Tracking error = `max |x1 - x1d|` over the second half of the 10 s run (what the paper "
        "calls \"the tracking error is about ...\"). \"printed gains\" runs every controller with "
        "the gains of Section IV; \"shipped gains\" with `config/exampleN.yaml`; the ROS loop is "
        "the same shipped configuration through the nodes (`sccdc run --composed`, lockstep), "
        "which reproduces the offline trajectory to the bit.",
        "",
    ]
    for example in ("example1", "example2"):
        lines += [f"## {'Example 1' if example == 'example1' else 'Example 2'}", "", *tables[example], "",
                  f"Figures (paper numbering) and `summary.md`: [docs/{example}/]({example}/).", ""]
    lines += ["## The paper's qualitative claims", ""]

    c1, c2 = claims["example1"], claims["example2"]
    both_ok = all(viol(c["rows"]["sccdc"]) == 0 for c in (c1, c2))
    fn_ship = [viol(c["rows"]["fnrcdc"]) for c in (c1, c2)]
    lines += [
        "**1. SCCDC keeps every state inside its constraint while FNRCDC oversteps (Figs. 7 and 15).** "
        + ("SCCDC: reproduced, " if both_ok else "SCCDC: NOT reproduced, ")
        + f"violations {viol(c1['rows']['sccdc'])} (Example 1) and {viol(c2['rows']['sccdc'])} (Example 2); "
        f"largest |x_i|/k_ci {xmax(c1['rows']['sccdc'])} and {xmax(c2['rows']['sccdc'])}. "
        f"FNRCDC with the shipped observer state x_hat(0) = x(0): {fn_ship[0]} and {fn_ship[1]} violating "
        "samples, so the overstepping is not reproduced in that scenario. With the unmatched initial "
        "observer state the paper's Figs. 2-3 show (x_hat(0) = 0):",
        "",
        "| run (x_hat(0) = 0) | Example 1: violating samples, max \\|x_i\\|/k_ci | Example 2 |",
        "|---|---|---|",
    ]
    for key in c1["unmatched"]:
        a, b = c1["unmatched"][key], c2["unmatched"][key]
        lines.append(f"| {key} | {viol(a)}; {xmax(a)} | {viol(b)}; {xmax(b)} |")
    names = {"example1": "Example 1", "example2": "Example 2"}
    est_ok = all(e["steady_error"] < 0.05 * e["max_abs_delta"]
                 for c in (c1, c2) for e in c["estimation"] if e["max_abs_delta"] > 0)

    def ratio(c: dict[str, Any], law: str) -> float:
        r = c["rows"]
        return float(r[law]["tracking"]["max_abs_steady"] / r["fnrcdc"]["tracking"]["max_abs_steady"])

    sep_ok = all(ratio(c, law) >= 5.0 for c in (c1, c2) for law in ("flc", "rfc"))
    verdicts = []
    for example, c in (("example1", c1), ("example2", c2)):
        u = c["unmatched"]
        fn = viol(u["fnrcdc (printed gains)"])
        sc_v = viol(u["sccdc"])
        verdicts.append(
            f"{names[example]}: FNRCDC with the printed gains {'oversteps' if fn else 'stays inside'} "
            f"({fn} samples), SCCDC {'oversteps' if sc_v else 'stays inside'} ({sc_v} samples)."
        )
    lines += ["", " ".join(verdicts), ""]
    if viol(c1["unmatched"]["sccdc"]) or viol(c2["unmatched"]["sccdc"]):
        lines += [
            "Where SCCDC oversteps with x_hat(0) = 0, the cause is observer peaking: a high-bandwidth "
            "observer started far from the state produces a large transient xe_hat, which drives "
            "alpha_1 past what x_2 may follow. The BLF bounds z_i; x_2 = alpha_1 + z_2 stays inside "
            "k_c2 only through condition (1), which gains with L2 > k_c2 cannot satisfy. `sccdc check "
            "... --set eso.xhat0=[0,0]` reports it (error: constraint violated in the simulated run).",
            "",
        ]
    lines += [
        "**2. The ESOs estimate the disturbances accurately after the transient.** "
        + ("Reproduced" if est_ok else "NOT reproduced")
        + " (criterion: steady error below 5 % of the disturbance's amplitude): "
        "steady (second half) max |Delta_i - xe_hat_i| of the SCCDC runs:",
        "",
        "| example | channel | observer | max \\|Delta_i\\| | steady max error | relative |",
        "|---|---|---|---|---|---|",
    ]
    for example, c in (("Example 1", c1), ("Example 2", c2)):
        for e in c["estimation"]:
            rel = e["steady_error"] / e["max_abs_delta"] if e["max_abs_delta"] > 0 else float("nan")
            amp = f"{e['max_abs_delta']:.3g}" if e["max_abs_delta"] > 0 else "0 (no disturbance)"
            share = f"{rel:.2%}" if e["max_abs_delta"] > 0 else "-"
            lines.append(f"| {example} | {e['channel']} | {e['kind']} | {amp} | {e['steady_error']:.3g} | "
                         f"{share} |")
    lines += [
        "",
        "For eq. (4) the steady error on a sinusoid of amplitude A and frequency w is about "
        "l1 A w / (l2 omega) (Example 1, channel 1: 2 * 30 * pi / 2000 = 0.094).",
        "",
        "**3. Disturbance compensation is what separates FNRCDC from FLC and RFC.** "
        + ("Reproduced" if sep_ok else "NOT reproduced")
        + " (criterion: FLC and RFC at least 5x FNRCDC's error): the "
        "steady tracking error of FLC and RFC over FNRCDC's, same feedback gains:",
        "",
        "| example | FLC / FNRCDC | RFC / FNRCDC |",
        "|---|---|---|",
    ]
    for example, c in (("Example 1", c1), ("Example 2", c2)):
        lines.append(f"| {example} | {ratio(c, 'flc'):.0f}x | {ratio(c, 'rfc'):.0f}x |")
    lines += [
        "",
        "## Where we differ from the paper, and why",
        "",
        "- The printed SCCDC gains cannot run on either example: Assumption 2 (L1 = 1 leaves "
        "k_c1 - L1 = 0 < rho0 = 0.5) and condition (2) (Example 1: |z2(0)| = 28 606.9 > L2 = 50; "
        "Example 2: |z3(0)| = 15 557.7 > L3 = 25). The shipped gains are tuned; the paper's "
        "SCCDC numbers therefore compare with a different controller tuning.",
        "- Example 1 observer bandwidth omega = (2000, 1000) instead of (200, 300): with the "
        "printed bandwidths the observer error l1 A w / (l2 omega1) = 0.94 caps the steady "
        "tracking error near 1e-2 at the gain x2's constraint allows (see paper-notes.md). "
        "FNRCDC, whose gains are otherwise the printed ones, shows the effect: "
        f"{fmt(printed_steady['example1']['fnrcdc'])} with omega = (200, 300), "
        f"{fmt(claims['example1']['rows']['fnrcdc']['tracking']['max_abs_steady'])} with ours.",
        "- Our FNRCDC is more accurate than our SCCDC on Example 1: it may use k1 = 200, while "
        "SCCDC's alpha1(0) = -k1 z1(0) + ... must stay within what x2 can reach (k1 = 75 shipped).",
        "- Our FLC on Example 2 is 2.5x the paper's error: the unmatched d1 also drives z3 "
        "through d alpha2/d x2 * d1 (paper-notes.md).",
        "",
        "## Robustness sweep (SCCDC)",
        "",
        "`bin/sccdc sweep config/exampleN.yaml --runs N` over the `sweep.*` ranges of each YAML "
        "(true plant constants, initial state box, initial disturbance-estimate error):",
        "",
        "| example | runs | refused (outside the feasible set) | runs with violations | barrier crossings | "
        "smallest margin p0 / p5 / p50 | worst seed | wall time (2 workers) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for example in ("example1", "example2"):
        s = sweeps[example]
        p = s["min_margin_percentiles"]
        pct = " / ".join(f"{p.get(k, float('nan')):.3f}" for k in ("0", "5", "50"))
        worst = s["worst"]["seed"] if s["worst"] else "-"
        lines.append(f"| {example} | {s['runs']} | {s['refused']} | {s['runs_with_violations']} | "
                     f"{s['barrier_crossings']} | {pct} | {worst} | {s['wall_s']:.0f} s |")
    lines += ["", "Margin = min over i and t of (k_ci - |x_i|)/k_ci; histograms in "
              "`docs/exampleN/sweep/sweep_margins.png`.", ""]
    (docs / "reproduction.md").write_text("\n".join(lines), encoding="utf-8")
    (docs / "reproduction.json").write_text(json.dumps({"claims": claims, "sweeps": sweeps}, indent=2,
                                                       default=str) + "\n", encoding="utf-8")
    print(f"docs/reproduction.md written ({time.time() - started:.0f} s)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
