"""What a halted CPU costs the next work on it: rclpy's publish and serialize, hot and after a sleep.

Run: ``python bench/wake_probe.py`` (after ``. bin/env.sh``; not a test). Each case is
timed 2000 times back to back ("hot"), then 2000 times each after a 2 ms sleep, as a
lockstep or real-time node waits for its next sample; then the same with every CPU
polling when idle (the PM QoS request ``realtime.cpu_dma_latency_us = 0`` makes, held
here by the probe). No subscriber is matched: the figures are the writer's own work.
Prints one JSON document of medians in microseconds.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable

import rclpy
from rclpy.node import Node
from rclpy.serialization import serialize_message
from rclpy.utilities import try_shutdown

from sccdc_controller.app import guarded
from sccdc_controller.core.errors import ConfigError
from sccdc_controller.nodes.common import STACK_QOS
from sccdc_controller.pmqos import hold_cpu_latency, release_cpu_latency
from sccdc_msgs.msg import PlantState


def median_us(fn: Callable[[], object], sleep_s: float, n: int = 2000) -> float:
    times = []
    for _ in range(n):
        if sleep_s:
            time.sleep(sleep_s)
        t0 = time.perf_counter_ns()
        fn()
        times.append(time.perf_counter_ns() - t0)
    times.sort()
    return times[n // 2] / 1e3


def main() -> int:
    rclpy.init()
    node = Node("wake_probe")
    pub = node.create_publisher(PlantState, "wake_probe/state", STACK_QOS)
    msg = PlantState(x=[0.4, 20.0], delta=[0.0, 0.0])
    raw = serialize_message(msg)
    cases: dict[str, Callable[[], object]] = {
        "publish": lambda: pub.publish(msg), "publish_bytes": lambda: pub.publish(raw),
        "serialize": lambda: serialize_message(msg)}
    out: dict[str, dict[str, float]] = {}
    try:
        for idle in ("halt", "poll"):
            if idle == "poll":
                try:
                    hold_cpu_latency(0, "the polling pass (PM QoS)")
                except ConfigError as exc:
                    print(f"wake_probe: no polling pass: {exc}", file=sys.stderr)
                    break
            for name, fn in cases.items():
                out[f"{name}, hot"] = out.get(f"{name}, hot", {}) | {idle: median_us(fn, 0.0)}
                out[f"{name}, after 2 ms asleep"] = out.get(f"{name}, after 2 ms asleep", {}) | {
                    idle: median_us(fn, 2e-3)}
    finally:
        release_cpu_latency()
        node.destroy_node()
        try_shutdown()
    print(json.dumps({"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "median_us": out}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(guarded("bench/wake_probe.py", main))
