"""``sccdc replay``: republish a bag's messages on their original topics, at their pace."""

from __future__ import annotations

import importlib
import time
from pathlib import Path
from typing import Any

from . import bags


def message_class(msgtype: str) -> Any:
    """``pkg/msg/Name`` -> the generated Python class (needs the package built)."""
    pkg, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def replay(path: str | Path, topics: tuple[str, ...] | None, rate: float) -> int:
    """Publish every message (serialized bytes, no re-encoding); ``rate`` 0 = no pacing."""
    import rclpy

    from .nodes.common import STACK_QOS

    if rate < 0:
        raise ValueError("--rate must be >= 0")
    msgs = list(bags.raw_messages(path, topics))
    rclpy.init()
    node = rclpy.create_node("sccdc_replay")
    count = 0
    try:
        pubs = {t: node.create_publisher(message_class(mt), t, STACK_QOS) for t, mt, _, _ in msgs}
        time.sleep(0.5)  # discovery: let subscribers match before the first message
        if not msgs:
            return 0
        t0_bag, t0_wall = msgs[0][2], time.monotonic()
        for topic, _, ts, data in msgs:
            if rate > 0:
                due = t0_wall + (ts - t0_bag) / 1e9 / rate
                delay = due - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            pubs[topic].publish(data)
            count += 1
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return count
