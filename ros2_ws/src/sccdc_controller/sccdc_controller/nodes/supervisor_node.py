"""Safety supervisor: an independent watch on the plant state against its constraints.

It shares no code path with the controller: it reads ``plant/state`` and ``plant.k_c``
only. When some ``|x_i| > (1 - supervisor.margin) k_ci`` it trips: it publishes a latched
stop on ``supervisor/stop`` (reliable, transient-local, so a late subscriber still gets
it) with the reason. The plant honours it (it stops advancing and holds its state), the
controller reports it on ``/diagnostics`` and in its status, which ends a lockstep run.
The check runs on every sample, so the trip is published in the period of the breach.
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from sccdc_msgs.msg import PlantState

from ..core.gate import InputGate, Verdict
from . import common

TOPIC_STOP = "supervisor/stop"
#: latched: the stop stays valid for whoever subscribes later
STOP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


class SupervisorNode(common.ConfiguredNode):
    def __init__(self, **kwargs: object) -> None:
        super().__init__("supervisor", **kwargs)
        self.n = self.cfg.n
        margin = float(self.cfg["supervisor.margin"])
        self.limits = tuple((1.0 - margin) * float(k) for k in self.cfg["plant.k_c"])
        self.gate = InputGate("plant/state", {"x": (self.n,)}, float(self.cfg["gate.max_abs"]))
        self.tripped: str | None = None
        self.trip_seq: int | None = None
        self.stop_pub = self.create_publisher(String, TOPIC_STOP, STOP_QOS)
        self.create_subscription(PlantState, common.TOPIC_STATE, self.on_state, common.STACK_QOS)
        self.get_logger().info(f"watching |x_i| <= {[round(v, 6) for v in self.limits]}")

    def on_state(self, msg: PlantState) -> None:
        if self.tripped is not None:
            return
        verdict = self.gate.check(msg.seq, common.stamp_ns(msg), {"x": tuple(msg.x)})
        if verdict is Verdict.REJECT:
            # a state the gate refuses is no evidence of safety: the supervisor trips on it
            self.trip(msg.seq, f"invalid plant state ({self.gate.last_reason})")
            return
        for i, (v, lim) in enumerate(zip(msg.x, self.limits, strict=True)):
            if abs(v) > lim:
                self.trip(msg.seq, f"|x{i + 1}| = {abs(v):.6g} > {lim:.6g} at sample {msg.seq}")
                return

    def trip(self, seq: int, reason: str) -> None:
        self.tripped, self.trip_seq = reason, seq
        self.stop_pub.publish(String(data=f"supervisor stop: {reason}"))
        self.get_logger().error(f"TRIPPED: {reason}")


def main(args: list[str] | None = None) -> int:
    return common.run(SupervisorNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
