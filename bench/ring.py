"""A raw three-hop ring of the stack's message types, doing no work: the middleware limit.

``ring.py a|b|c|all N EXECUTOR``: ``a`` sends a PlantState, ``b`` answers it with an
EsoEstimate, ``c`` answers that with a ControlCommand, which starts ``a``'s next cycle;
``all`` runs the three in one process. ``a`` prints ``RING <cycles/s>`` after N cycles.
Messages are built once with the sizes of Example 1 (n = 2, 4 observer states) and the
QoS of the stack, so the ring differs from the stack only by the work.
"""

from __future__ import annotations

import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from sccdc_controller.app import guarded
from sccdc_controller.nodes.common import STACK_QOS, make_executor
from sccdc_msgs.msg import ControlCommand, EsoEstimate, PlantState


def node_a(n_cycles: int) -> tuple[Node, dict[str, float]]:
    node = Node("ring_a")
    pub = node.create_publisher(PlantState, "ring/state", STACK_QOS)
    msg = PlantState(x=[0.4, 20.0], delta=[0.0, 0.0])
    res = {"done": 0.0, "k": 0, "t0": 0.0, "rate": 0.0, "started": 0.0}

    def on_cmd(_: ControlCommand) -> None:
        res["k"] += 1
        if res["k"] == 100:
            res["t0"] = time.perf_counter()  # warm-up excluded
        if res["k"] >= n_cycles + 100:
            res["rate"] = n_cycles / (time.perf_counter() - res["t0"])
            res["done"] = 1.0
            return
        msg.seq = res["k"]
        pub.publish(msg)

    node.create_subscription(ControlCommand, "ring/command", on_cmd, STACK_QOS)

    def start() -> None:
        if not res["started"] and pub.get_subscription_count() >= 1 \
                and node.count_publishers("ring/command") >= 1:
            time.sleep(0.5)  # let the other hops match before the first message
            res["started"] = 1.0
            pub.publish(msg)
    node.create_timer(0.1, start)
    return node, res


def node_b() -> Node:
    node = Node("ring_b")
    pub = node.create_publisher(EsoEstimate, "ring/estimate", STACK_QOS)
    out = EsoEstimate(q=[0.4, 0.0, 20.0, 0.0], xe_hat=[0.0, 0.0], q_next=[0.4, 0.0, 20.0, 0.0],
                      q_next_du=[0.0, 0.0, 0.0, 1e-5])
    node.create_subscription(PlantState, "ring/state", lambda m: pub.publish(out), STACK_QOS)
    return node


def node_c() -> Node:
    node = Node("ring_c")
    pub = node.create_publisher(ControlCommand, "ring/command", STACK_QOS)
    out = ControlCommand(u=1.0)
    node.create_subscription(EsoEstimate, "ring/estimate", lambda m: pub.publish(out), STACK_QOS)
    return node


def main() -> int:
    role, n_cycles, kind = sys.argv[1], int(sys.argv[2]), sys.argv[3]
    rclpy.init(args=sys.argv)
    ex = make_executor(kind)
    res = None
    if role in ("a", "all"):
        a, res = node_a(n_cycles)
        ex.add_node(a)
    if role in ("b", "all"):
        ex.add_node(node_b())
    if role in ("c", "all"):
        ex.add_node(node_c())
    try:
        while rclpy.ok() and not (res and res["done"]):
            ex.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass  # b and c are stopped by the benchmark once a is done
    if res:
        print(f"RING {res['rate']:.1f}", flush=True)
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(guarded("bench/ring.py", main))
