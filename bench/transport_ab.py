"""Shared memory against UDP only: the three-process loop and ring, interleaved (not a test).

Run: ``python bench/transport_ab.py [--pairs 3]`` (after ``. bin/env.sh``). Under
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (``bin/env.sh``'s default) rmw_fastrtps gives
every participant shared memory + UDPv4 (no profile, as ``bin/env.sh`` sets none there); under
``SUBNET`` the profile ``config/dds/fastdds_udp_only.xml`` holds (UDPv4 only). Each pair
runs the raw three-process ring and the three-process stack once each way, back to back, so
the VM's drift hits both alike. Prints one JSON document: every run and the medians.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import ros_bench
from rt_probe import bounded

from sccdc_controller.app import guarded


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--pairs", type=bounded(int, 1, 20), default=3)
    args = ap.parse_args()
    runs: dict[str, list[float]] = {}
    for _ in range(args.pairs):
        for label, discovery in (("shared memory + UDP (LOCALHOST)", "LOCALHOST"), ("UDP only (SUBNET)", "SUBNET")):
            os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = discovery
            # as bin/env.sh chooses: the UDP-only profile for SUBNET, none (rmw_fastrtps's own) for LOCALHOST
            if discovery == "SUBNET":
                os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(ros_bench.ROOT / "config" / "dds"
                                                                   / "fastdds_udp_only.xml")
            else:
                os.environ.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
            ring = ros_bench.ring(3, 3000, "events")
            stack = ros_bench.stack("", 0.3, "events")
            runs.setdefault(f"ring, {label}", []).append(ring)
            runs.setdefault(f"stack, {label}", []).append(stack)
            print(f"{label:<34} ring {ring:6.0f}  stack {stack:6.0f} cycles/s", flush=True)
    print(json.dumps({"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "runs": runs,
                      "medians": {k: statistics.median(v) for k, v in runs.items()}}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(guarded("bench/transport_ab.py", main))
