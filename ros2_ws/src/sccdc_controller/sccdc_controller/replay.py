"""``sccdc replay``: republish a bag's messages on their original topics, at their pace.

A bag is data: the message types it names are looked up in a fixed table of the types
our packages provide (:data:`..bags.KNOWN_TYPES`), never imported by the name the bag
gives, and a type whose embedded definition differs from the installed one is refused.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from . import bags
from .core.errors import BagError, InputError

#: how long replay waits for subscribers before it publishes anyway
DISCOVERY_S = 5.0
#: longest wait at the end for subscribers to acknowledge what was published [s]
ACK_WAIT_S = 10.0


def message_classes() -> dict[str, Any]:
    """The generated classes of every type replay may publish (imported by us, not by data)."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray, String

    from sccdc_msgs.msg import ConstraintStatus, ControlCommand, EsoEstimate, PlantState

    table = {
        "sccdc_msgs/msg/PlantState": PlantState, "sccdc_msgs/msg/EsoEstimate": EsoEstimate,
        "sccdc_msgs/msg/ControlCommand": ControlCommand, "sccdc_msgs/msg/ConstraintStatus": ConstraintStatus,
        "diagnostic_msgs/msg/DiagnosticArray": DiagnosticArray, "rosgraph_msgs/msg/Clock": Clock,
        "std_msgs/msg/String": String, "sensor_msgs/msg/JointState": JointState,
        "std_msgs/msg/Float64MultiArray": Float64MultiArray,
    }
    assert set(table) == set(bags.KNOWN_TYPES)
    return table


def select(path: str | Path, topics: Sequence[str] | None) -> dict[str, str]:
    """``{topic: msgtype}`` to replay: the named topics (each must be in the bag), else all."""
    types = bags.check_types(path)
    if topics is None:
        return types
    unknown = [t for t in topics if t not in types]
    if unknown:
        raise InputError(f"--topics: {', '.join(unknown)} not in {path}; its topics are {', '.join(sorted(types))}")
    return {t: types[t] for t in topics}


def replay(path: str | Path, topics: Sequence[str] | None, rate: float) -> int:
    """Publish every message (serialized bytes, no re-encoding); ``rate`` 0 = no pacing."""
    if not (math.isfinite(rate) and rate >= 0.0):
        raise InputError(f"--rate {rate!r}: expected a finite speed factor >= 0 (0: as fast as possible)")
    chosen = select(path, topics)
    classes = message_classes()
    import rclpy
    from rclpy.utilities import try_shutdown

    from .nodes.common import STACK_QOS

    rclpy.init()
    node = rclpy.create_node("sccdc_replay")
    count = 0
    try:
        pubs = {t: node.create_publisher(classes[mt], t, STACK_QOS) for t, mt in chosen.items()}
        # discovery: a message published before a subscriber matched is lost to it, so wait
        # until every topic has one (or DISCOVERY_S passed: replaying to nobody is allowed)
        deadline = time.monotonic() + DISCOVERY_S
        while time.monotonic() < deadline and not all(p.get_subscription_count() for p in pubs.values()):
            time.sleep(0.05)
        time.sleep(0.2)  # a subscriber that just matched may still be connecting its reliable reader
        t0_bag: int | None = None
        t0_wall = time.monotonic()
        for topic, msgtype, ts, data in bags.raw_messages(path, tuple(chosen)):
            if msgtype != chosen[topic]:
                raise BagError(f"{path}: a message on {topic} has type {msgtype}, the topic {chosen[topic]}")
            if t0_bag is None:
                t0_bag, t0_wall = ts, time.monotonic()
            if rate > 0:
                delay = t0_wall + (ts - t0_bag) / 1e9 / rate - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            pubs[topic].publish(data)
            count += 1
        # reliable delivery ends with this process: what subscribers have not acknowledged yet
        # would be lost on exit (seen unpaced, --rate 0), so wait for it, boundedly
        from rclpy.duration import Duration

        for topic, pub in pubs.items():
            if pub.get_subscription_count() and not pub.wait_for_all_acked(Duration(seconds=ACK_WAIT_S)):
                node.get_logger().warning(f"{topic}: not every message was acknowledged within {ACK_WAIT_S:g} s")
    finally:
        node.destroy_node()
        try_shutdown()
    return count
