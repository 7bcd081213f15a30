"""Benchmark of the numerical core (not a test): per-step cost, derivation time, sim speed.

Run: ``bin/sccdc-bench`` (or ``python bench/core_bench.py [--json PATH]`` in the env).
Prints, for n = 2..5 on the chain plant of the test suite, the per-call cost of the ESO
step and of the SCCDC law against a bare Python function call with the same arguments
(the floor), the one-off derivation time (fresh, then from the disk cache), and the
offline simulator's controller steps per second on Example 1. Medians of repeats.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "ros2_ws" / "src" / "sccdc_controller"))
sys.path.insert(0, str(ROOT / "tests"))

from sccdc_controller.app import guarded  # noqa: E402
from sccdc_controller.core import config as cfgmod  # noqa: E402
from sccdc_controller.core.eso import build_eso  # noqa: E402
from sccdc_controller.core.laws import derive_cached  # noqa: E402
from sccdc_controller.core.model import build_plant  # noqa: E402
from sccdc_controller.core.simulate import build_loop, simulate  # noqa: E402
from sccdc_controller.examples import chain_params, make_config  # noqa: E402


def per_call_ns(fn: Any, args: tuple[Any, ...], repeats: int = 5, number: int = 20000) -> float:
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(number):
            fn(*args)
        samples.append((time.perf_counter() - start) / number * 1e9)
    return statistics.median(samples)


def floor_fn(t: Any, x: Any, q: Any, p: Any) -> Any:
    return t


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", help="also write the figures here")
    args = ap.parse_args()
    rows: dict[str, Any] = {"machine": f"{platform.node()} {platform.machine()} "
                                       f"Python {platform.python_version()}",
                            "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "orders": []}
    print(f"# sccdc core benchmark, {rows['date']}, {rows['machine']}")
    print(f"{'n':>2} {'nodes':>7} {'derive s':>9} {'cached s':>9} {'floor ns':>9} "
          f"{'eso ns':>8} {'sccdc ns':>9} {'sccdc/floor':>11}")
    with tempfile.TemporaryDirectory() as cache:
        os.environ["SCCDC_CACHE_DIR"] = cache
        for n in range(2, 6):
            # wide barriers: the point is the cost per call, not a feasible start
            wide = [0.8] + [1e4] * (n - 1)
            cfg = make_config(chain_params(n, **{"sccdc.L": wide,
                                                 "sccdc.b": [1e-5 * (w / 0.8) ** 2 for w in wide]}))
            plant = build_plant(cfg)
            bank = build_eso(cfg, plant)
            d = derive_cached(cfg, plant, bank, "sccdc")
            plant2 = build_plant(cfg)
            d2 = derive_cached(cfg, plant2, build_eso(cfg, plant2), "sccdc")
            assert d2.from_cache
            loop = build_loop(cfg, "sccdc")
            x, q = loop.x0, loop.q0
            law_args = ((0.1,), x, q, loop.law.params)
            floor = per_call_ns(floor_fn, law_args)
            law = per_call_ns(loop.law.fn, law_args)
            eso = per_call_ns(loop.observers.step, (x, x, (0.0,), q, loop.constants))
            row = {"n": n, "nodes": d.node_count(), "derive_s": d.derive_s, "cached_load_s": d2.derive_s,
                   "floor_ns": floor, "eso_ns": eso, "sccdc_ns": law, "sccdc_over_floor": law / floor}
            rows["orders"].append(row)
            print(f"{n:>2} {row['nodes']:>7} {d.derive_s:>9.3f} {d2.derive_s:>9.3f} {floor:>9.0f} "
                  f"{eso:>8.0f} {law:>9.0f} {law / floor:>11.1f}")
        sims = []
        for example in ("example1", "example2"):
            cfg = cfgmod.load(ROOT / "config" / f"{example}.yaml")
            loop = build_loop(cfg, "sccdc")
            res = [simulate(loop) for _ in range(3)]
            rate = statistics.median(r.steps / r.wall_s for r in res)
            sims.append({"example": example, "steps": res[0].steps, "steps_per_s": rate})
            print(f"offline simulator, {example} SCCDC: {rate:,.0f} controller steps/s "
                  f"(median of 3 runs of {res[0].steps} steps)")
        rows["simulator"] = sims
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(guarded("bench/core_bench.py", main))
