"""Where the 1 kHz real-time path spends its time: a traced copy of the stack (not a test).

Run: ``python bench/trace_rt.py [--cycles 5000] [--set NAME=VALUE ...]`` (after ``. bin/env.sh``; about 2
minutes).
It clones this repository's HEAD into a temporary folder, adds time stamps
(``time.time_ns()``, one clock for every process) at the stages of a sample in the plant,
the ESO and the controller, bootstraps the clone, runs the perf suite's 1 kHz
row (plant | ESO+controller | recorder, pinned, SCHED_FIFO 50, CPUs polling) and prints the
median, p90 and p99 of each stage over the samples every stage saw. Then the late samples
(their command reached the plant after its next tick): for each, every stage of its path,
the slowest, and the garbage collector's runs in any traced process that overlapped it;
counted by slowest stage; the 20 longest paths by sample number, where a cause that
recurs shows as a period; and, for periods of 10, 100, 1 000 and 3 000 samples, the phases whose
median paths are longest (:func:`recurring`), which shows a recurring cause in a noisy
hour too. Nothing of the repository itself is changed: the stamps exist
only in the clone.
"""

from __future__ import annotations

import argparse
import collections
import heapq
import json
import os
import shlex
import struct
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from rt_probe import bounded

from sccdc_controller.app import guarded
from sccdc_controller.core import config as cfgmod

ROOT = Path(__file__).resolve().parents[1]
SRC = "ros2_ws/src"
# The stamps go to a bytearray, 24 bytes each, written to the role's file every 1000 samples
# in one append (a node's atexit does not run when the runner ends it), where the JSON of the
# whole list so far was rewritten inside a period. The garbage collector's runs are
# recorded too (point 100 + generation, its start, its duration as the third field), once
# per process whichever patched module is imported first.
HEADER = """_B = bytearray()
_F: list = []
import gc as _gc, os as _os, struct as _st, sys as _sy, time as _tm
def _rec(point: int, t_ns: int, k: int) -> None:
    _B.extend(_st.pack('<iqq', point, t_ns, k))
def _dump(role: str, k: int) -> None:
    if k % 1000 == 999:
        if not _F:
            _F.append(_os.open(f"{_os.environ['SCCDC_TRACE_DIR']}/{role}_{_os.getpid()}.bin",
                               _os.O_WRONLY | _os.O_CREAT | _os.O_APPEND))
        _os.write(_F[0], _B)
        _B.clear()
if not getattr(_sy, '_sccdc_trace_gc', False):
    _sy._sccdc_trace_gc = True
    _gc_t0 = [0]
    def _on_gc(phase: str, info: dict) -> None:
        if phase == 'start':
            _gc_t0[0] = _tm.time_ns()
        else:
            _rec(100 + info['generation'], _gc_t0[0], _tm.time_ns() - _gc_t0[0])
    _gc.callbacks.append(_on_gc)


"""
RECORD = struct.Struct("<iqq")
GC_POINT = 100
#: (file, role, the class the header goes before, [(anchor, replacement)])
PATCHES = [
    ("plant_sim/plant_sim/plant_node.py", "plant", "class PlantSimNode(", [
        ("        self.plant.advance(self.actuator_input())\n        msg = self.publish_sample()",
         "        _rec(0, _tm.time_ns(), self.plant.k + 1); _dump('plant', self.plant.k + 1)\n"
         "        self.plant.advance(self.actuator_input())\n        msg = self.publish_sample()"),
        ("        self.state_pub.publish(msg)\n        if self.joints",
         "        _rec(1, _tm.time_ns(), k)\n        self.state_pub.publish(msg)\n"
         "        _rec(2, _tm.time_ns(), k)\n        if self.joints"),
        ("    def on_command_rt(self, msg: Any) -> None:\n        cmd = self.read_command(msg)\n",
         "    def on_command_rt(self, msg: Any) -> None:\n        cmd = self.read_command(msg)\n"
         "        if cmd is not None:\n            _rec(3, _tm.time_ns(), cmd[1])\n"),
    ]),
    ("sccdc_controller/sccdc_controller/nodes/eso_node.py", "eso", "class EsoNode(", [
        ("    def on_state(self, msg: PlantState) -> None:\n",
         "    def on_state(self, msg: PlantState) -> None:\n"
         "        _rec(10, _tm.time_ns(), msg.seq); _dump('eso', msg.seq)\n"),
        ("            self.handoff.sample(msg, self.q)  # the command first",
         "            _rec(11, _tm.time_ns(), msg.seq)\n"
         "            self.handoff.sample(msg, self.q)  # the command first"),
    ]),
    ("sccdc_controller/sccdc_controller/nodes/controller_node.py", "controller", "class ControllerNode(", [
        ("    def send(self, cmd: common.CommandOut) -> None:\n        self.sink.publish(cmd)\n",
         "    def send(self, cmd: common.CommandOut) -> None:\n"
         "        _rec(12, _tm.time_ns(), cmd.state_seq); _dump('controller', cmd.state_seq)\n"
         "        self.sink.publish(cmd)\n        _rec(13, _tm.time_ns(), cmd.state_seq)\n"),
    ]),
]
STAGES = {0: "plant tick", 1: "state publish starts", 2: "state publish returns", 10: "ESO callback",
          11: "handed to the controller", 12: "command publish starts", 13: "command publish returns",
          3: "plant callback"}
PAIRS = [(0, 1), (1, 2), (2, 10), (10, 11), (11, 12), (12, 13), (13, 3), (1, 3)]
#: the stages of one sample's path, in order (the last pair of PAIRS is their sum)
PATH = PAIRS[:-1]


def patch(clone: Path) -> None:
    for rel, _role, before, edits in PATCHES:
        path = clone / SRC / rel
        text = path.read_text()
        for anchor, replacement in edits:
            if anchor not in text:
                raise SystemExit(f"trace_rt: {rel} no longer has the line the trace hooks into:\n{anchor}")
            text = text.replace(anchor, replacement, 1)
        path.write_text(text.replace(before, HEADER + before, 1))


def read_traces(trace_dir: Path) -> tuple[dict[int, dict[int, int]], list[tuple[str, int, int, int]]]:
    """Each sample's stamps by point, and the collector's runs: (process role, generation, start ns, ns)."""
    at: dict[int, dict[int, int]] = collections.defaultdict(dict)
    gcs: list[tuple[str, int, int, int]] = []
    for f in trace_dir.glob("*.bin"):
        role = f.name.split("_")[0]
        for point, t_ns, k in RECORD.iter_unpack(f.read_bytes()):
            if point >= GC_POINT:
                gcs.append((role, point - GC_POINT, t_ns, k))
            else:
                at[k].setdefault(point, t_ns)
    return at, gcs


#: the periods looked for (samples at 1 kHz): the recorder's takes (``bag.take_period_s``, 10 ms),
#: the diagnostics (0.1 s), the bag's split rotation (1 s), Fast DDS's announcements (3 s)
RECURRING_PERIODS = (10, 100, 1000, 3000)


def _traced(at: dict[int, dict[int, int]]) -> list[int]:
    """The samples past start-up (k > 100) that every stage saw."""
    return [k for k, seen in at.items() if k > 100 and all(p in seen for p in STAGES)]


def stages(at: dict[int, dict[int, int]]) -> dict[str, dict[str, float]]:
    ks = _traced(at)
    out = {"samples": {"n": float(len(ks))}}
    for a, b in PAIRS:
        d = sorted((at[k][b] - at[k][a]) / 1e3 for k in ks)
        out[f"{STAGES[a]} -> {STAGES[b]}"] = {"p50_us": d[len(d) // 2], "p90_us": d[int(0.9 * len(d))],
                                               "p99_us": d[int(0.99 * len(d))]}
    return out


def _path(seen: dict[int, int]) -> dict[str, float]:
    """Each stage of one sample's path, in us."""
    return {f"{STAGES[a]} -> {STAGES[b]}": (seen[b] - seen[a]) / 1e3 for a, b in PATH}


def _slowest(seen: dict[int, int]) -> dict[str, Any]:
    """The slowest stage of one sample's path and its us: what a recurring long path shares."""
    path = _path(seen)
    worst = max(path, key=lambda name: path[name])
    return {"slowest": worst, "slowest_us": round(path[worst], 1)}


def recurring(at: dict[int, dict[int, int]], periods: tuple[int, ...], shown: int = 3) -> list[dict[str, Any]]:
    """What recurs every period of ``periods``: the phases (sample number mod period) of longest median path.

    A cause with a fixed period (Fast DDS's announcements every 3 s are 3 000 samples at
    1 kHz) lengthens the same phase every time; the host's stalls fall on any phase. Over
    10^5 cycles each phase is ~33 samples of a 3 000-sample period, so its median stands out
    where a few of the longest paths, which a noisy hour fills with stalls, do not show it.
    The median, not the mean: one burst of 10-25 ms stalls (a trace at 19:17 UTC on
    2026-12-23) made the longest means of 1 000-sample phases the phases it fell on. The
    path is the state's publish to the plant's callback.
    """
    ks = _traced(at)
    if not ks:
        return [{"period": period, "samples": 0} for period in periods]
    path_us = {k: (at[k][3] - at[k][1]) / 1e3 for k in ks}
    median_path_us = _median(list(path_us.values()))
    # where a phase's extra time goes: each stage's median there against its median over all samples
    paths = {k: _path(at[k]) for k in ks}
    medians_us = {name: _median([path[name] for path in paths.values()]) for name in paths[ks[0]]}

    def extra(phase_ks: list[int]) -> dict[str, float]:
        here = {name: _median([paths[k][name] for k in phase_ks]) for name in medians_us}
        worst = max(here, key=lambda name: here[name] - medians_us[name])
        return {"stage": worst, "over_its_median_us": round(here[worst] - medians_us[worst], 1)}

    out = []
    for period in periods:
        by_phase: dict[int, list[int]] = collections.defaultdict(list)
        for k in ks:
            by_phase[k % period].append(k)
        medians = {phase: _median([path_us[k] for k in phase_ks]) for phase, phase_ks in by_phase.items()}
        top = heapq.nlargest(shown, medians, key=lambda phase: medians[phase])
        out.append({"period": period, "samples": len(ks), "median_path_us": round(median_path_us, 1),
                    "phases": [{"phase": phase, "median_path_us": round(medians[phase], 1),
                                "samples": len(by_phase[phase]), "most_over_its_median": extra(by_phase[phase])}
                               for phase in top]})
    return out


def _median(values: list[float]) -> float:
    """The upper median (an element, as the stages' medians above have always been)."""
    return sorted(values)[len(values) // 2]


def late_samples(at: dict[int, dict[int, int]], gcs: list[tuple[str, int, int, int]],
                 shown: int = 30) -> dict[str, Any]:
    """The samples whose command reached the plant after its next tick, the plant's own test of late.

    For each: how late, each stage of its path, the slowest stage, and the collector's runs
    (any process) that overlapped the path. A stage that is missing (a stamp of the block not
    yet written when the run ended) leaves the sample out.
    """
    late = sorted(k for k, seen in at.items() if 3 in seen and 0 in at.get(k + 1, {}) and seen[3] > at[k + 1][0]
                  and all(p in seen for p in STAGES))
    rows = []
    slowest: collections.Counter[str] = collections.Counter()
    with_gc = 0
    for k in late:
        seen = at[k]
        path = _path(seen)
        worst = max(path, key=lambda name: path[name])
        slowest[worst] += 1
        overlapping = [{"process": role, "generation": gen, "us": round(dur / 1e3, 1)}
                       for role, gen, t0, dur in gcs if t0 < seen[3] and t0 + dur > seen[0]]
        with_gc += bool(overlapping)
        rows.append({"sample": k, "late_us": round((seen[3] - at[k + 1][0]) / 1e3, 1), "slowest": worst,
                     "stages_us": {name: round(v, 1) for name, v in path.items()}, "collections": overlapping})
    longest = heapq.nlargest(5, gcs, key=lambda g: g[3])
    whole = [k for k, seen in at.items() if all(p in seen for p in STAGES)]
    worst_paths = heapq.nlargest(20, whole, key=lambda k: at[k][3] - at[k][1])  # state publish to the plant's callback
    return {"late": len(late), "slowest_stage": dict(slowest.most_common()), "with_a_collection": with_gc,
            "longest_paths": [{"sample": k, "us": round((at[k][3] - at[k][1]) / 1e3, 1), **_slowest(at[k])}
                              for k in sorted(worst_paths)],
            "collections": {"runs": len(gcs), "over_0.1ms": sum(g[3] > 100_000 for g in gcs),
                            "longest": [{"process": r, "generation": g, "us": round(d / 1e3, 1)}
                                        for r, g, _, d in longest]},
            "first": rows[:shown]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cycles", type=bounded(int, 1000, 100_000), default=5000)
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="a parameter of the row's run, as `sccdc run --set` takes it (repeatable)")
    args = ap.parse_args()
    # checked as the run will check them, before the clone and its bootstrap (exit 2, naming the parameter)
    cfgmod.load(ROOT / "config" / "example2.yaml", args.set)
    with tempfile.TemporaryDirectory() as tmp:
        clone, trace_dir = Path(tmp) / "repo", Path(tmp) / "trace"
        trace_dir.mkdir()
        subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True)
        patch(clone)
        subprocess.run([str(clone / "bin" / "bootstrap")], check=True, stdout=subprocess.DEVNULL)
        # under the exit-code contract too: a --set the run refuses is exit 2 with its one line
        code = (f"import sys, json; sys.path.insert(0, {str(clone / 'bench')!r}); import perf; "
                "from sccdc_controller.app import guarded; "
                "raise SystemExit(guarded('bench/trace_rt.py', lambda: print('ROW ' + json.dumps(perf.realtime("
                f"{args.cycles}, 1e-3, ('eso', 'controller'), True, extra={tuple(args.set)!r}))) or 0))")
        env = dict(os.environ, SCCDC_TRACE_DIR=str(trace_dir))
        shell = f". {shlex.quote(str(clone))}/bin/env.sh && exec python -c {shlex.quote(code)}"
        run = subprocess.run(["bash", "-c", shell], env=env, capture_output=True, text=True, check=False)
        if run.returncode == 2:  # the run refused its input and said why
            print(run.stderr.strip()[-2000:], file=sys.stderr)
            return 2
        if run.returncode != 0 or "ROW " not in run.stdout:
            print(f"trace_rt: the traced run failed ({run.returncode}):\n{run.stderr[-2000:]}", file=sys.stderr)
            return 1
        row = json.loads(run.stdout.split("ROW ", 1)[1])
        at, gcs = read_traces(trace_dir)
        doc = {"row": {k: row[k] for k in ("label", "late", "latency_p50_ms", "latency_p99_ms") if k in row},
               "stages": stages(at), "late": late_samples(at, gcs),
               "recurring": recurring(at, RECURRING_PERIODS)}
    print(json.dumps(doc, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(guarded("bench/trace_rt.py", main))
