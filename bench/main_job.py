"""The README's main command against the raw ring of its own hour, and against offline (not a test).

Run: ``python bench/main_job.py`` (after ``. bin/env.sh``; about 2-5 minutes on the
project's 2-vCPU VM). It runs the raw three-process ring (``bench/ring.py``, as
``bench/ros_bench.py`` does) ``--repeats`` times, then ``sccdc run config/example1.yaml``
(the main job: 100 000 lockstep cycles in ``sccdc run``'s lockstep layout, the plant, the ESO and the
controller each in a process, the recorder in the controller's), then the ring
again, so the job's loop rate is set beside rings of the same minutes: this VM's speed
moves several-fold from one hour to the next, and a ring of another hour says nothing about
the job. Issue 16's target for the job is the lockstep one, 0.8x the ring. Last it runs
``sccdc simulate config/example1.yaml --controller sccdc --json`` and compares the two
metrics documents field by field (all but ``wall_s``): the job's claim is that the ROS loop
is the offline loop. Prints a table and writes ``docs/bench-main-job.json``. Exit 0 when
the metrics agree, 1 when the job failed or its metrics differ from offline. ``--compose
none`` runs the same job with the recorder in a process of its own (``sccdc run``'s layout
until 2026-12-23), and any other layout as ``sccdc run --compose`` does.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from ros_bench import loop_rate, ring, stack_env
from rt_probe import bounded, json_file

from sccdc_controller import runner
from sccdc_controller.app import guarded
from sccdc_controller.core.errors import InputError

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "config" / "example1.yaml"
TARGET = 0.8  # issue 16: the three-process lockstep loop at 0.8x the raw ring


def _sccdc(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "sccdc_controller.cli", *args], env=env, capture_output=True,
                          text=True, check=False, timeout=3600)


def _layout(text: str) -> tuple[str, ...]:
    """An argparse type: nodes for ``sccdc run --compose``, checked as ``sccdc run`` checks them (exit 2)."""
    nodes = runner.compose_nodes(text)
    try:
        runner.process_groups(False, nodes)
    except InputError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return nodes


def differing_fields(ros: dict[str, Any], offline: dict[str, Any]) -> list[str]:
    """The fields of two metrics documents that differ, but the wall time's."""
    keys = (set(ros) | set(offline)) - {"wall_s"}
    return sorted(k for k in keys if ros.get(k) != offline.get(k))


def main_job(duration: list[str], out: Path, compose: list[str]) -> dict[str, Any]:
    """``sccdc run`` of Example 1 as the README gives it (its outputs in ``out``): times and metrics.

    ``compose``: ``sccdc run`` options of another layout (``["--compose", "none"]``), or none for its default.
    """
    env = stack_env("events")  # the nodes' default executor
    bag = out / "bag"
    t0 = time.monotonic()
    proc = _sccdc("run", str(CONFIG), *duration, *compose, "--out", str(out), "--bag", str(bag), "--quiet",
                  env=env)
    wall_s = time.monotonic() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"sccdc run exited {proc.returncode}:\n{proc.stdout[-2000:]}\n{proc.stderr[-3000:]}")
    rate, loop_s, samples = loop_rate(bag)
    return {"wall_s": round(wall_s, 1), "loop_s": round(loop_s, 1), "cycles_per_s": round(rate, 1),
            "samples": samples, "metrics": json.loads((out / "metrics.json").read_text())}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=bounded(int, 1, 20), default=3, help="rings before and after the job")
    ap.add_argument("--ring-cycles", type=bounded(int, 100, 10**6), default=5000)
    ap.add_argument("--duration", type=bounded(float, 0.01, 3600.0),
                    help="a shorter job than the config's 10 s (a quick look; the figures are the full job's)")
    ap.add_argument("--compose", type=_layout,
                    help="nodes to run in one process, as `sccdc run --compose` (default: sccdc run's, the README's "
                         "job: recorder,controller in lockstep); none: a process per node")
    # a string default: argparse checks it with the type, as it does a given one
    ap.add_argument("--json", type=json_file, default=str(ROOT / "docs" / "bench-main-job.json"))
    args = ap.parse_args()
    duration = ["--duration", str(args.duration)] if args.duration else []
    compose = [] if args.compose is None else ["--compose", ",".join(args.compose) or runner.SEPARATE]
    nodes = runner.chosen_compose(None, "lockstep") if args.compose is None else args.compose
    when = time.strftime("%Y-%m-%d %H:%M", time.gmtime())
    try:
        print(f"raw three-process ring, {args.repeats} x {args.ring_cycles} cycles", flush=True)
        before = [ring(3, args.ring_cycles, "events") for _ in range(args.repeats)]
        print(f"   {', '.join(f'{r:.0f}' for r in before)} cycles/s", flush=True)
        print(f"sccdc run {CONFIG.relative_to(ROOT)} {' '.join(duration + compose)}".rstrip(), flush=True)
        with tempfile.TemporaryDirectory() as tmp:
            job = main_job(duration, Path(tmp), compose)
        print(f"   {job['wall_s']:.1f} s in all, {job['loop_s']:.1f} s of loop at {job['cycles_per_s']:.0f} cycles/s",
              flush=True)
        after = [ring(3, args.ring_cycles, "events") for _ in range(args.repeats)]
        print(f"raw three-process ring again: {', '.join(f'{r:.0f}' for r in after)} cycles/s", flush=True)
        with tempfile.TemporaryDirectory() as tmp:
            doc = Path(tmp) / "offline.json"
            sim = _sccdc("simulate", str(CONFIG), "--controller", "sccdc", *duration, "--json", str(doc))
            if sim.returncode not in (0, 1):
                raise RuntimeError(f"sccdc simulate exited {sim.returncode}:\n{sim.stderr[-3000:]}")
            offline = json.loads(doc.read_text())
    except (RuntimeError, subprocess.SubprocessError, OSError, KeyError, ValueError) as exc:
        print(f"main_job: failed: {exc}", file=sys.stderr)
        return 1
    ring_median = statistics.median(before + after)
    ratio = job["cycles_per_s"] / ring_median
    differ = differing_fields(job.pop("metrics"), offline)
    result = {"when_utc": when, "machine": f"{platform.node()} {platform.machine()}, {os.cpu_count()} CPUs",
              "python": platform.python_version(), "duration": args.duration or "config",
              "layout": runner.layout_text(runner.process_groups(False, nodes)), "job": job,
              "ring_before": before, "ring_after": after, "ring_median": ring_median,
              "job_over_ring": round(ratio, 3), "target": TARGET, "target_met": ratio >= TARGET,
              "metrics_fields": len(set(offline) - {"wall_s"}), "metrics_differing": differ}
    agree = f"yes, {result['metrics_fields']} fields but wall_s" if not differ else "NO: " + ", ".join(differ)
    print(f"\nlayout: {result['layout']}")
    print(f"\n| main job in all | loop | cycles/s | ring (median of {2 * args.repeats}) | job / ring | "
          f"metrics = sccdc simulate |\n|---|---|---|---|---|---|\n"
          f"| {job['wall_s']:.1f} s | {job['loop_s']:.1f} s | {job['cycles_per_s']:.0f} | {ring_median:.0f} "
          f"(runs {min(before + after):.0f}-{max(before + after):.0f}) | {ratio:.2f}x "
          f"({'met' if ratio >= TARGET else 'missed'}: {TARGET}x) | "
          f"{agree} |")
    args.json.write_text(json.dumps(result, indent=1) + "\n")
    print(f"written to {args.json}")
    return 1 if differ else 0


if __name__ == "__main__":
    raise SystemExit(guarded("bench/main_job.py", main))
