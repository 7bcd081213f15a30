"""The machine's own real-time floor: a cyclictest-like probe, one process per CPU (not a test).

Each probe pins itself to one CPU, takes SCHED_FIFO at the stack's priority, sleeps to
each period boundary and records how late it woke. Nothing of the stack runs: no ROS, no
DDS, no recorder. A wake-up more than half a period late on the control CPU is a stall the
stack could not have answered in time either, so the probe's count is the floor under the
stack's late commands on this machine.

Run: ``python bench/rt_probe.py --cycles 100000`` (``bin/sccdc-perf`` runs it beside the
real-time cases). Prints one JSON document: per CPU, wake-ups late by more than 0.1, 0.5, 1
and 2 ms, the p99 and the largest lateness. ``--cpu-dma-latency-us 0`` holds the kernel's
PM QoS request while the probes run (idle CPUs poll instead of halting), as
``realtime.cpu_dma_latency_us`` does for the stack.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from sccdc_controller.app import guarded, writable_dir
from sccdc_controller.core.errors import ConfigError, InputError
from sccdc_controller.pmqos import hold_cpu_latency


def probe(cpu: int, priority: int, cycles: int, dt_s: float) -> dict[str, Any]:
    """Wake at ``cycles`` period boundaries on ``cpu``; how late each wake-up came.

    Raises PermissionError where SCHED_FIFO is not permitted (``main`` says so in one line).
    """
    os.sched_setaffinity(0, {cpu})
    if priority > 0:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    period_ns = round(dt_s * 1e9)
    late_us: list[float] = []
    due = time.monotonic_ns() + period_ns
    for _ in range(cycles):
        wait = due - time.monotonic_ns()
        if wait > 0:
            time.sleep(wait / 1e9)
        late_us.append((time.monotonic_ns() - due) / 1e3)
        due += period_ns
    late_us.sort()
    return {"cpu": cpu, "priority": priority, "cycles": cycles, "dt_s": dt_s,
            "late_over_0.1ms": sum(v > 100 for v in late_us), "late_over_0.5ms": sum(v > 500 for v in late_us),
            "late_over_1ms": sum(v > 1000 for v in late_us), "late_over_2ms": sum(v > 2000 for v in late_us),
            "p99_us": late_us[int(0.99 * (len(late_us) - 1))], "max_us": late_us[-1]}


def bounded(kind: type, lo: float, hi: float) -> Any:
    """An argparse type: ``kind`` within [lo, hi], else an error naming the range (exit 2); shared by bench scripts."""
    def parse(text: str) -> Any:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a {kind.__name__}") from None
        if not lo <= value <= hi:  # a NaN fails this too
            raise argparse.ArgumentTypeError(f"{text} is outside [{lo:g}, {hi:g}]")
        return value
    return parse


def json_file(text: str) -> Path:
    """An argparse type: a file to write a bench's JSON to, in a writable folder, else exit 2 before any run."""
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text} is a folder; expected a file in a writable folder")
    if not path.parent.is_dir():
        raise argparse.ArgumentTypeError(f"{text}: no folder {path.parent}; expected a file in a writable folder")
    try:
        writable_dir(path.parent, "the folder")
    except InputError as exc:
        raise argparse.ArgumentTypeError(f"{text}: {exc}; expected a file in a writable folder") from None
    return path


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cycles", type=bounded(int, 1, 10**9), default=100_000)
    ap.add_argument("--dt-s", type=bounded(float, 1e-5, 10.0), default=1e-3)
    ap.add_argument("--priority", type=bounded(int, 0, 99), default=50,
                    help="SCHED_FIFO priority (0: the normal scheduler)")
    ap.add_argument("--cpus", default="0,1", help="one probe per CPU, all at once (comma-separated)")
    ap.add_argument("--cpu-dma-latency-us", type=bounded(int, -1, 1_000_000), default=-1,
                    help="a PM QoS request held while the probes run (0: idle CPUs poll; -1: none)")
    ap.add_argument("--one", type=int, help=argparse.SUPPRESS)  # a single probe, as a child
    args = ap.parse_args()
    allowed = sorted(os.sched_getaffinity(0))
    try:
        if args.one is not None:
            try:
                print(json.dumps(probe(args.one, args.priority, args.cycles, args.dt_s)))
            except PermissionError as exc:
                print(f"rt_probe: SCHED_FIFO {args.priority} on CPU {args.one}: {exc} (it needs CAP_SYS_NICE or "
                      "an rtprio limit; valid without them: --priority 0)", file=sys.stderr)
                return 2
            return 0
        cpus = [c.strip() for c in args.cpus.split(",")]
        if not all(c.isdigit() and int(c) in allowed for c in cpus) or len(set(cpus)) != len(cpus):
            print(f"rt_probe: --cpus {args.cpus!r}: expected distinct CPUs of this process, of {allowed}",
                  file=sys.stderr)
            return 2
        if args.cpu_dma_latency_us >= 0:
            hold_cpu_latency(args.cpu_dma_latency_us, "--cpu-dma-latency-us")
        children = [subprocess.Popen([sys.executable, __file__, "--one", c, "--cycles", str(args.cycles),
                                      "--dt-s", str(args.dt_s), "--priority", str(args.priority)],
                                     stdout=subprocess.PIPE, text=True) for c in cpus]
        outs = [child.communicate()[0] for child in children]
    except ConfigError as exc:
        print(f"rt_probe: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 128 + 2
    except OSError as exc:  # a probe that could not be started
        print(f"rt_probe: internal error: {exc}", file=sys.stderr)
        return 3
    failed = [child.returncode for child in children if child.returncode != 0]
    if failed:
        return failed[0]  # the child said why
    print(json.dumps([{**json.loads(out), "cpu_dma_latency_us": args.cpu_dma_latency_us} for out in outs]))
    return 0


if __name__ == "__main__":
    raise SystemExit(guarded("bench/rt_probe.py", main))
