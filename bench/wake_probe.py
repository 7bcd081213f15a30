"""What a halted CPU costs the next work on it: rclpy's calls, hot and after a sleep.

Run: ``python bench/wake_probe.py`` (after ``. bin/env.sh``; not a test). Each case is
timed 2000 times back to back ("hot"), then 2000 times each after a 2 ms sleep, as a
lockstep or real-time node waits for its next sample; then the same with every CPU
polling when idle (the PM QoS request ``realtime.cpu_dma_latency_us = 0`` makes, held
here by the probe). The cases: a publish and a serialization (no subscriber is matched:
the writer's own work), and the calls a publisher gate, the controller and the stamps made
on a sample's way to its command until 2026-12-24 (a subscription's publisher count, a
cancelled timer's cancel, a rosidl ``Time``) beside what replaced them (the count kept by
:class:`~sccdc_controller.nodes.common.MatchedPublishers`, a ``Stamp``) and a Python
attribute write, the floor of the timing itself. Prints one JSON document of medians and
99th percentiles in microseconds.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable

import rclpy
from builtin_interfaces.msg import Time
from rclpy.node import Node
from rclpy.serialization import serialize_message
from rclpy.utilities import try_shutdown

from sccdc_controller.app import guarded
from sccdc_controller.core.errors import ConfigError
from sccdc_controller.nodes.common import STACK_QOS, Stamp, matched_publishers
from sccdc_controller.pmqos import hold_cpu_latency, release_cpu_latency
from sccdc_msgs.msg import PlantState


def quantiles_us(fn: Callable[[], object], sleep_s: float, n: int = 2000) -> tuple[float, float]:
    """The median and the 99th percentile of ``n`` timed calls, in us."""
    times = []
    for _ in range(n):
        if sleep_s:
            time.sleep(sleep_s)
        t0 = time.perf_counter_ns()
        fn()
        times.append(time.perf_counter_ns() - t0)
    times.sort()
    return times[n // 2] / 1e3, times[int(0.99 * n)] / 1e3


def main() -> int:
    rclpy.init()
    node = Node("wake_probe")
    pub = node.create_publisher(PlantState, "wake_probe/state", STACK_QOS)
    msg = PlantState(x=[0.4, 20.0], delta=[0.0, 0.0])
    raw = serialize_message(msg)
    sub = node.create_subscription(PlantState, "wake_probe/counted", lambda _m: None, STACK_QOS)  # no publisher
    kept = matched_publishers(node, sub)
    timer = node.create_timer(1.0, lambda: None)
    timer.cancel()
    ns = time.time_ns()
    sec, nanosec = ns // 1_000_000_000, ns % 1_000_000_000
    box = [0]
    cases: dict[str, Callable[[], object]] = {
        "publish": lambda: pub.publish(msg), "publish_bytes": lambda: pub.publish(raw),
        "serialize": lambda: serialize_message(msg),
        "publisher count, asked of rmw": sub.get_publisher_count,
        "publisher count, kept from matched events": kept.get_publisher_count,
        "cancel of a cancelled timer": timer.cancel,
        "rosidl Time": lambda: Time(sec=sec, nanosec=nanosec), "Stamp": lambda: Stamp(sec, nanosec),
        "attribute write": lambda: box.__setitem__(0, 1)}
    out: dict[str, dict[str, float]] = {}
    p99: dict[str, dict[str, float]] = {}
    try:
        for idle in ("halt", "poll"):
            if idle == "poll":
                try:
                    hold_cpu_latency(0, "the polling pass (PM QoS)")
                except ConfigError as exc:
                    print(f"wake_probe: no polling pass: {exc}", file=sys.stderr)
                    break
            for name, fn in cases.items():
                for label, sleep_s in ((f"{name}, hot", 0.0), (f"{name}, after 2 ms asleep", 2e-3)):
                    median, tail = quantiles_us(fn, sleep_s)
                    out[label] = out.get(label, {}) | {idle: median}
                    p99[label] = p99.get(label, {}) | {idle: tail}
    finally:
        release_cpu_latency()
        node.destroy_node()
        try_shutdown()
    print(json.dumps({"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "median_us": out,
                      "p99_us": p99}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(guarded("bench/wake_probe.py", main))
