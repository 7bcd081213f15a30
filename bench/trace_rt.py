"""Where the 1 kHz real-time path spends its time: a traced copy of the stack (not a test).

Run: ``python bench/trace_rt.py [--cycles 5000]`` (after ``. bin/env.sh``; about 2 minutes).
It clones this repository's HEAD into a temporary folder, adds time stamps
(``time.time_ns()``, one clock for every process) at the stages of a sample in the plant,
the ESO, the controller and the recorder, bootstraps the clone, runs the perf suite's 1 kHz
row (plant | ESO+controller | recorder, pinned, SCHED_FIFO 50, CPUs polling) and prints the
median, p90 and p99 of each stage over the samples every stage saw. Nothing of the
repository itself is changed: the stamps exist only in the clone.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from rt_probe import bounded

from sccdc_controller.app import guarded

ROOT = Path(__file__).resolve().parents[1]
SRC = "ros2_ws/src"
# each trace list is written every 1000 samples: a node's atexit does not run when the
# runner ends it
HEADER = """_T: list = []
import json as _js, os as _os, time as _tm
def _dump(role: str) -> None:
    if _T[-1][2] % 1000 == 999:
        open(f"{_os.environ['SCCDC_TRACE_DIR']}/{role}_{_os.getpid()}.json", "w").write(_js.dumps(_T))


"""
#: (file, role, the class the header goes before, [(anchor, replacement)])
PATCHES = [
    ("plant_sim/plant_sim/plant_node.py", "plant", "class PlantSimNode(", [
        ("        self.plant.advance(self.actuator_input())\n        msg = self.publish_sample()",
         "        _T.append((0, _tm.time_ns(), self.plant.k + 1)); _dump('plant')\n"
         "        self.plant.advance(self.actuator_input())\n        msg = self.publish_sample()"),
        ("        self.state_pub.publish(msg)\n        if self.joints",
         "        _T.append((1, _tm.time_ns(), k))\n        self.state_pub.publish(msg)\n"
         "        _T.append((2, _tm.time_ns(), k))\n        if self.joints"),
        ("    def on_command_rt(self, msg: Any) -> None:\n        cmd = self.read_command(msg)\n",
         "    def on_command_rt(self, msg: Any) -> None:\n        cmd = self.read_command(msg)\n"
         "        if cmd is not None:\n            _T.append((3, _tm.time_ns(), cmd[1]))\n"),
    ]),
    ("sccdc_controller/sccdc_controller/nodes/eso_node.py", "eso", "class EsoNode(", [
        ("    def on_state(self, msg: PlantState) -> None:\n",
         "    def on_state(self, msg: PlantState) -> None:\n"
         "        _T.append((10, _tm.time_ns(), msg.seq)); _dump('eso')\n"),
        ("            self.handoff.sample(msg, self.q)  # the command first",
         "            _T.append((11, _tm.time_ns(), msg.seq))\n"
         "            self.handoff.sample(msg, self.q)  # the command first"),
    ]),
    ("sccdc_controller/sccdc_controller/nodes/controller_node.py", "controller", "class ControllerNode(", [
        ("    def send(self, cmd: common.CommandOut) -> None:\n        self.sink.publish(cmd)\n",
         "    def send(self, cmd: common.CommandOut) -> None:\n"
         "        _T.append((12, _tm.time_ns(), cmd.state_seq)); _dump('controller')\n"
         "        self.sink.publish(cmd)\n        _T.append((13, _tm.time_ns(), cmd.state_seq))\n"),
    ]),
]
STAGES = {0: "plant tick", 1: "state publish starts", 2: "state publish returns", 10: "ESO callback",
          11: "handed to the controller", 12: "command publish starts", 13: "command publish returns",
          3: "plant callback"}
PAIRS = [(0, 1), (1, 2), (2, 10), (10, 11), (11, 12), (12, 13), (13, 3), (1, 3)]


def patch(clone: Path) -> None:
    for rel, _role, before, edits in PATCHES:
        path = clone / SRC / rel
        text = path.read_text()
        for anchor, replacement in edits:
            if anchor not in text:
                raise SystemExit(f"trace_rt: {rel} no longer has the line the trace hooks into:\n{anchor}")
            text = text.replace(anchor, replacement, 1)
        path.write_text(text.replace(before, HEADER + before, 1))


def stages(trace_dir: Path) -> dict[str, dict[str, float]]:
    at: dict[int, dict[int, int]] = collections.defaultdict(dict)
    for f in trace_dir.glob("*.json"):
        for point, t_ns, k in json.loads(f.read_text()):
            at[k].setdefault(point, t_ns)
    ks = [k for k, seen in at.items() if k > 100 and all(p in seen for p in STAGES)]
    out = {"samples": {"n": float(len(ks))}}
    for a, b in PAIRS:
        d = sorted((at[k][b] - at[k][a]) / 1e3 for k in ks)
        out[f"{STAGES[a]} -> {STAGES[b]}"] = {"p50_us": d[len(d) // 2], "p90_us": d[int(0.9 * len(d))],
                                               "p99_us": d[int(0.99 * len(d))]}
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cycles", type=bounded(int, 1000, 100_000), default=5000)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        clone, trace_dir = Path(tmp) / "repo", Path(tmp) / "trace"
        trace_dir.mkdir()
        subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True)
        patch(clone)
        subprocess.run([str(clone / "bin" / "bootstrap")], check=True, stdout=subprocess.DEVNULL)
        code = (f"import sys, json; sys.path.insert(0, {str(clone / 'bench')!r}); import perf; "
                f"row = perf.realtime({args.cycles}, 1e-3, ('eso', 'controller'), True); "
                "print('ROW ' + json.dumps(row))")
        env = dict(os.environ, SCCDC_TRACE_DIR=str(trace_dir))
        run = subprocess.run(["bash", "-c", f". {clone}/bin/env.sh && exec python -c {json.dumps(code)}"],
                             env=env, capture_output=True, text=True, check=False)
        if run.returncode != 0 or "ROW " not in run.stdout:
            print(f"trace_rt: the traced run failed ({run.returncode}):\n{run.stderr[-2000:]}", file=sys.stderr)
            return 1
        row = json.loads(run.stdout.split("ROW ", 1)[1])
        doc = {"row": {k: row[k] for k in ("label", "late", "latency_p50_ms", "latency_p99_ms") if k in row},
               "stages": stages(trace_dir)}
    print(json.dumps(doc, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(guarded("bench/trace_rt.py", main))
