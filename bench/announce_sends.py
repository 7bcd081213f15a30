"""How many datagrams one participant announcement of a node sends, under this environment (not a test).

Run: ``python bench/announce_sends.py [--seconds 7]`` (after ``. bin/env.sh``; needs
``strace``). It starts the plant node of Example 2 in real time on a domain of its own (it
waits for the stack, which never comes, announcing its participant every 3 s), attaches
``strace`` to it for ``--seconds``, and counts the ``sendto`` calls of Fast DDS's event
thread (``dds.ev.0``, where the announcements are sent) per announcement (a burst of sends),
and the ports they went to. Prints one JSON document. The durations strace reports are its own
(it stops the thread at every call) and are not printed; how long an announcement holds
the loop is what ``bench/trace_rt.py`` measures.

Why: every late sample of a 3 s period in ``bench/trace_rt.py`` lay on an announcement, and
under ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` rmw_fastrtps (Jazzy) sends each one to the
discovery ports of 32 participant ids on 127.0.0.1 from every UDPv4 transport it has.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from rt_probe import bounded

from sccdc_controller import runner
from sccdc_controller.app import guarded

ROOT = Path(__file__).resolve().parents[1]
SENDTO = re.compile(r"^\[pid\s+(\d+)\] (\d\d):(\d\d):(\d\d\.\d+) sendto\(.*sin_port=htons\((\d+)\)")
#: sends further apart than this belong to different announcements (they come 3 s apart)
GAP_S = 0.5


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=bounded(float, 4.0, 120.0), default=7.0,
                    help="how long strace watches the node (an announcement every 3 s)")
    args = ap.parse_args()
    strace = shutil.which("strace")
    if strace is None:
        print("announce_sends: strace is not on PATH (valid: a machine with strace, e.g. apt install strace)",
              file=sys.stderr)
        return 2
    argv = [str(runner.executable(*runner.EXECUTABLES["plant"])),
            *runner.ros_args(str(ROOT / "config" / "example2.yaml"), ["timing.mode=realtime"], {})]
    env = dict(os.environ, ROS_DOMAIN_ID=str(100 + os.getpid() % 100))
    node = subprocess.Popen(argv, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 30.0
        names: dict[str, str] = {}
        while "dds.ev.0" not in names.values():  # its participant is up
            if node.poll() is not None or time.monotonic() > deadline:
                print(f"announce_sends: the plant node ended or made no dds.ev.0 thread (exit {node.poll()})",
                      file=sys.stderr)
                return 1
            time.sleep(0.2)
            names = {}
            for tid in os.listdir(f"/proc/{node.pid}/task"):
                try:
                    names[tid] = Path(f"/proc/{node.pid}/task/{tid}/comm").read_text().strip()
                except OSError:  # a thread that ended meanwhile
                    continue
        events = {tid for tid, name in names.items() if name == "dds.ev.0"}
        proc = subprocess.run(["timeout", str(args.seconds), strace, "-f", "-tt", "-e", "trace=sendto",
                               "-p", str(node.pid)], capture_output=True, text=True, check=False)
    finally:
        node.terminate()
        node.wait(timeout=30)
    bursts: list[int] = []
    ports: set[int] = set()
    last_s = -1e9
    for line in proc.stderr.splitlines():
        m = SENDTO.match(line)
        if m and m.group(1) in events:
            t_s = int(m.group(2)) * 3600 + int(m.group(3)) * 60 + float(m.group(4))
            if abs(t_s - last_s) > GAP_S:  # a new announcement (abs: a run across midnight)
                bursts.append(0)
            bursts[-1] += 1
            last_s = t_s
            ports.add(int(m.group(5)))
    if not bursts:
        print(f"announce_sends: strace saw no send of dds.ev.0 (strace said: {proc.stderr.strip()[-500:]})",
              file=sys.stderr)
        return 1
    print(json.dumps({"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
                      "ROS_AUTOMATIC_DISCOVERY_RANGE": os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", ""),
                      "FASTRTPS_DEFAULT_PROFILES_FILE": os.environ.get("FASTRTPS_DEFAULT_PROFILES_FILE", ""),
                      # strace attaches once the participant is up, amid its start-up announcements
                      "sends_first_burst_with_start_up": bursts[0], "sends_per_announcement_after": bursts[1:],
                      "ports": len(ports), "port_range": [min(ports), max(ports)]}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(guarded("bench/announce_sends.py", main))
