"""ROS lockstep loop speed against a raw ring of the same messages (not a test).

Run: ``bin/sccdc-bench-ros``. For each executor, in one run: the raw three-hop ring
(``bench/ring.py``) in three processes and in one, and the stack (``sccdc run`` on
Example 1: 3 node processes + recorder (``--compose none``), ``--compose eso,controller``, and ``--composed``,
the last two with the estimate handed over by call and by topic, ``--handoff``; with EventsExecutor also
``--compose recorder,controller``, the ring's three processes and ``sccdc run``'s lockstep default, and
``--compose recorder,eso,controller``); then
EventsExecutor again with
every CPU polling when idle (the PM QoS request of ``realtime.cpu_dma_latency_us = 0``,
held by the bench for ring and stack alike; skipped where not permitted). The stack's rate is its
recorder's first-to-last-sample wall time (start-up excluded). Prints a table and writes
``docs/bench-ros.json``. Medians of ``--repeats`` runs, made in rounds of every case once.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from sccdc_controller import runner
from sccdc_controller.app import guarded
from sccdc_controller.core.errors import ConfigError
from sccdc_controller.pmqos import hold_cpu_latency, release_cpu_latency

ROOT = Path(__file__).resolve().parents[1]
RING = ROOT / "bench" / "ring.py"
# a domain per run: a stopped run's endpoints stay in the graph until their lease ends, and
# the controller counts them as forged sources (a stack after a ring on one domain failed)
_DOMAINS = iter(range(int(os.environ.get("BENCH_DOMAIN", "60")), 10**6))


def _domain() -> str:
    return str(60 + (next(_DOMAINS) - 60) % 40)  # 60..99: below Linux's ephemeral ports


def ring(processes: int, cycles: int, executor: str) -> float:
    env = dict(os.environ, ROS_DOMAIN_ID=_domain())
    if processes == 1:
        out = subprocess.run([sys.executable, str(RING), "all", str(cycles), executor], env=env,
                             capture_output=True, text=True, timeout=300, check=True).stdout
        return float(out.split("RING ")[1])
    others = [subprocess.Popen([sys.executable, str(RING), r, str(cycles), executor], env=env,
                               stderr=subprocess.PIPE, text=True) for r in ("b", "c")]
    try:
        out = subprocess.run([sys.executable, str(RING), "a", str(cycles), executor], env=env,
                             capture_output=True, text=True, timeout=300, check=True).stdout
    finally:
        for p in others:
            p.terminate()  # b and c answer until stopped: their SIGTERM exit (143) and its line are the normal end
            err = p.communicate()[1]
            if p.returncode != 128 + signal.SIGTERM:
                print(f"bench/ring.py {p.args[2]}: exit {p.returncode}: {err.strip()[-2000:]}", file=sys.stderr)
    return float(out.split("RING ")[1])


def stack_env(executor: str) -> dict[str, str]:
    """The environment of one ``sccdc run`` of a bench: its executor and a domain of its own."""
    env = dict(os.environ, SCCDC_EXECUTOR=executor, ROS_DOMAIN_ID=_domain())
    env.pop("SCCDC_DOMAIN_PER_RUN", None)
    return env


def loop_rate(bag: Path) -> tuple[float, float, int]:
    """A run's loop from its recorder's books: cycles/s first sample to last, those seconds, samples."""
    audit = json.loads((bag / "recording.json").read_text())
    samples = int(audit["topics"]["/plant/state"]["recorded"])
    loop_s = float(audit["loop_wall_s"])
    return (samples - 1) / loop_s, loop_s, samples


def stack(layout: str, duration_s: float, executor: str, handoff: str = "call", sets: tuple[str, ...] = ()) -> float:
    """``layout``: "" (a process per node), "composed", or nodes to compose ("eso,controller").

    ``handoff``: ``sccdc run --handoff`` (the estimate by call, or by topic, where the ESO and
    the controller share a process); ``sets``: ``--set`` overrides.
    """
    env = stack_env(executor)
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / "bag"
        cmd = [sys.executable, "-m", "sccdc_controller.cli", "run", str(ROOT / "config" / "example1.yaml"),
               "--duration", str(duration_s), "--bag", str(bag), "--out", tmp, "--quiet", "--handoff", handoff]
        for override in sets:
            cmd += ["--set", override]
        if layout == "composed":
            cmd.append("--composed")
        else:  # "": a process per node, which is not sccdc run's lockstep default (runner.LOCKSTEP_COMPOSE)
            cmd += ["--compose", layout or runner.SEPARATE]
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600, check=False)
        if proc.returncode != 0:
            raise RuntimeError(f"sccdc run failed ({proc.returncode}):\n{proc.stdout[-2000:]}\n{proc.stderr[-3000:]}")
        return loop_rate(bag)[0]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--cycles", type=int, default=5000)
    ap.add_argument("--json", default=str(ROOT / "docs" / "bench-ros.json"))
    args = ap.parse_args()
    duration = args.cycles * 1e-4
    doc: dict[str, object] = {"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
                              "machine": f"{platform.node()} {platform.machine()} {os.cpu_count()} CPUs",
                              "cycles": args.cycles, "results": {}}
    results: dict[str, dict[str, float]] = {}
    # the third pass: EventsExecutor again, every CPU polling when idle for the whole pass, ring and stack
    # alike (the PM QoS request realtime.cpu_dma_latency_us = 0 makes; here the bench holds it)
    for executor, polling in (("events", False), ("single", False), ("events", True)):
        if polling:
            try:
                hold_cpu_latency(0, "the polling pass (PM QoS)")
            except ConfigError as exc:
                print(f"no polling pass: {exc}", flush=True)
                break
        row = {}
        cases: list[tuple[str, Any, tuple[Any, ...]]] = [
            ("ring_3proc", ring, (3, args.cycles, executor)),
            ("stack_3proc", stack, ("", duration, executor)),
            ("stack_eso_controller", stack, ("eso,controller", duration, executor)),
            ("stack_eso_controller_topic", stack, ("eso,controller", duration, executor, "topic")),
            ("ring_1proc", ring, (1, args.cycles, executor)),
            ("stack_composed", stack, ("composed", duration, executor)),
            ("stack_composed_topic", stack, ("composed", duration, executor, "topic"))]
        if executor == "events" and not polling:
            # the recorder woken by each message, as before it took them every bag.take_period_s; next to
            # the loop it is compared with, as the machine's speed drifts over minutes
            each = ("bag.take_period_s=0",)
            cases.insert(2, ("stack_3proc_take_each", stack, ("", duration, executor, "call", each)))
            # the control process holding the recorder too: the estimate, command and status reach it by
            # call, so only the state and /clock cross to it from the plant's process
            cases.insert(5, ("stack_recorder_eso_controller", stack, ("recorder,eso,controller", duration, executor)))
        if executor == "events":
            # three processes with the ring's three hops, sccdc run's lockstep layout: the recorder in the
            # controller's process, as rosbag2's recorder runs as a component in another node's process
            cases.insert(3 if not polling else 2, ("stack_3proc_recorder_in_controller", stack,
                                                   ("recorder,controller", duration, executor)))
        # in rounds, each case once a round: this VM's speed drifts over minutes, and a ratio of
        # two medians is fair only where both cases ran across the same minutes (all of one
        # case's runs before the next's put a ratio's two sides minutes apart)
        runs: dict[str, list[float]] = {label: [] for label, _, _ in cases}
        for k in range(args.repeats):
            for label, fn, fargs in cases:
                runs[label].append(fn(*fargs))
            print(f"{executor + ('+poll' if polling else ''):>11} round {k + 1} of {args.repeats}: "
                  + ", ".join(f"{label} {r[-1]:.0f}" for label, r in runs.items()), flush=True)
        for label, got in runs.items():
            row[label] = statistics.median(got)
            row[label + "_spread"] = max(got) - min(got)
            print(f"{executor + ('+poll' if polling else ''):>11} {label:<36} {row[label]:9.0f} cycles/s  (runs: "
                  + ", ".join(f"{r:.0f}" for r in got) + ")", flush=True)
        row["stack_3proc_over_ring"] = row["stack_3proc"] / row["ring_3proc"]
        row["composed_over_3proc"] = row["stack_composed"] / row["stack_3proc"]
        row["composed_over_ring_1proc"] = row["stack_composed"] / row["ring_1proc"]
        row["eso_controller_call_over_topic"] = row["stack_eso_controller"] / row["stack_eso_controller_topic"]
        row["composed_call_over_topic"] = row["stack_composed"] / row["stack_composed_topic"]
        results[executor + (", CPUs polling" if polling else "")] = row
    release_cpu_latency()
    doc["results"] = results
    print(json.dumps(results, indent=2))
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(doc, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(guarded("bench/ros_bench.py", main))
