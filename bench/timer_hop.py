"""What a deferred call costs on the nodes' executor: one EventsExecutor timer reset per hop.

Run: ``python bench/timer_hop.py [--hops N]`` (after ``. bin/env.sh``; not a test). A node's
timer cancels itself in its callback and is reset for the next hop, ``N`` times, the way a
composed plant would defer its next sample if state and command were handed over by call
instead of by topic (a plant that published inside the command's call would recurse).
rclpy's guard conditions would be the usual tool, but the EventsExecutor refuses them.
Prints one JSON document: microseconds per hop, for comparison with a DDS hop of the raw
one-process ring (``bench/ring.py``).
"""

from __future__ import annotations

import argparse
import json
import time

import rclpy
from rclpy.utilities import try_shutdown

from sccdc_controller.app import guarded
from sccdc_controller.nodes.common import make_executor


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--hops", type=int, default=20_000)
    args = ap.parse_args()
    if args.hops < 1:
        ap.error(f"--hops {args.hops}: valid: 1 or more")
    rclpy.init()
    try:
        node = rclpy.create_node("timer_hop")
        done = [0]

        def hop() -> None:
            timer.cancel()
            done[0] += 1
            if done[0] < args.hops:
                timer.reset()

        timer = node.create_timer(1e-9, hop)
        ex = make_executor("events")  # the nodes' executor
        ex.add_node(node)
        start = time.perf_counter()
        while done[0] < args.hops:
            ex.spin_once(timeout_sec=0.1)
        per_hop_us = (time.perf_counter() - start) / args.hops * 1e6
        ex.shutdown()
        node.destroy_node()
    finally:
        try_shutdown()
    print(json.dumps({"hops": args.hops, "timer_reset_hop_us": round(per_hop_us, 2)}))
    return 0


if __name__ == "__main__":
    raise SystemExit(guarded("bench/timer_hop.py", main))
