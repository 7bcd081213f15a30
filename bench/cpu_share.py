"""Where the lockstep loop's CPU goes: each node process's CPU time per cycle (not a test).

Run: ``python bench/cpu_share.py`` (after ``. bin/env.sh``). Runs the three-process stack
(``sccdc run config/example1.yaml``, as ``bench/ros_bench.py`` does) for 10^4 and for
3x10^4 cycles, reads each node process's user + system CPU time from ``/proc`` while it
runs, and divides the difference between the two runs by the difference in cycles, so
start-up and teardown cancel. ``--set NAME=VALUE`` overrides a parameter in both runs
(``--set bag.take_period_s=0``: the recorder woken per message). ``--polling`` holds the PM
QoS request ``realtime.cpu_dma_latency_us = 0`` makes (idle CPUs poll) for both runs.
Prints one JSON document: cycles per second of each run, and microseconds of CPU per cycle
per process and in all, against the machine's CPUs.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import ros_bench

from sccdc_controller.app import guarded
from sccdc_controller.core.errors import ConfigError
from sccdc_controller.pmqos import hold_cpu_latency, release_cpu_latency

NODES = ("plant_sim", "eso_node", "controller_node", "recorder_node")


def _node_cpu_s() -> dict[str, tuple[str, float]]:
    """pid -> (node, CPU seconds so far) for every running node process of a stack."""
    tick = os.sysconf("SC_CLK_TCK")
    out = {}
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:  # ended meanwhile
            continue
        m = re.search("|".join(NODES), cmd)
        if m and "--ros-args" in cmd:
            out[pid] = (m.group(0), (int(fields[11]) + int(fields[12])) / tick)
    return out


def run(cycles: int, sets: tuple[str, ...] = ()) -> tuple[float, dict[str, float]]:
    """The stack's cycles per second over ``cycles``, and each node's CPU seconds in all."""
    last: dict[str, tuple[str, float]] = {}
    stop = threading.Event()

    def watch() -> None:
        while not stop.is_set():
            last.update(_node_cpu_s())
            stop.wait(0.1)

    watcher = threading.Thread(target=watch)
    watcher.start()
    try:
        rate = ros_bench.stack("", cycles * 1e-4, "events", "call", sets)
    finally:
        stop.set()
        watcher.join()
    per_node = dict.fromkeys(NODES, 0.0)
    for node, cpu_s in last.values():
        per_node[node] += cpu_s
    return rate, per_node


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--polling", action="store_true", help="every CPU polling when idle (PM QoS 0)")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="NAME=VALUE",
                    help="an override for both runs, as sccdc run --set (e.g. bag.take_period_s=0)")
    args = ap.parse_args()
    if args.polling:
        try:
            hold_cpu_latency(0, "--polling (PM QoS)")
        except ConfigError as exc:
            print(f"cpu_share: {exc}", file=sys.stderr)
            return 2
    try:
        short, long = 10_000, 30_000
        rate_short, cpu_short = run(short, tuple(args.sets))
        rate_long, cpu_long = run(long, tuple(args.sets))
    finally:
        release_cpu_latency()
    per_cycle = {n: 1e6 * (cpu_long[n] - cpu_short[n]) / (long - short) for n in NODES}
    total = sum(per_cycle.values())
    print(json.dumps({"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "polling": args.polling,
                      "sets": args.sets,
                      "cycles_per_s": {str(short): rate_short, str(long): rate_long},
                      "cpu_us_per_cycle": {**per_cycle, "all": total},
                      "cpus_busy_at_the_long_rate": total * 1e-6 * rate_long, "cpus": os.cpu_count()}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(guarded("bench/cpu_share.py", main))
