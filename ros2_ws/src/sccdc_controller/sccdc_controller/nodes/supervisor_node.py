"""Safety supervisor: an independent watch on the plant state against its constraints.

It shares no code path with the controller: it reads ``plant/state`` and ``plant.k_c``
only. When some ``|x_i| > (1 - supervisor.margin) k_ci`` it trips: it publishes a latched
stop on ``supervisor/stop`` (reliable, transient-local, so a late subscriber still gets
it) with the reason. The plant honours it (it stops advancing and holds its state), the
controller reports it in its status, and the recorder ends the run, which then exits 1.
A state it cannot trust (refused by its input gate, or from a second publisher) is no
evidence of safety: it trips on that too. The check runs on every sample, so the trip is
published in the period of the breach.
"""

from __future__ import annotations

import time
from typing import Any

from std_msgs.msg import String

from sccdc_msgs.msg import PlantState

from ..core.gate import Verdict
from . import common, topics


class SupervisorNode(common.StackNode):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("supervisor", **kwargs)
        margin = self.cfg.supervisor.margin
        self.limits = tuple((1.0 - margin) * k for k in self.cfg.plant.k_c)
        self.state_gate = common.state_gate(self.cfg)
        self.tripped: str | None = None
        self.stop_pub = self.create_publisher(String, topics.STOP, common.STOP_QOS)
        self.state_sub = self.create_subscription(PlantState, topics.STATE, self.on_state, common.STACK_QOS)
        self.sources = common.SourceGate(self, self.cfg, {"state": self.state_sub})
        self.get_logger().info(f"watching |x_i| <= {[round(v, 6) for v in self.limits]}")

    def on_state(self, msg: PlantState) -> None:
        if self.tripped is not None:
            return
        if not self.sources.trusted(time.monotonic(), ("state",)):
            if not self.sources.lagging:  # a sample that beat its reader's match: the next one is checked
                self.trip(f"{self.sources.reason} at sample {msg.seq}")
            return
        verdict = self.state_gate.check(msg.seq, common.stamp_ns(msg), common.state_fields(msg))
        if verdict is Verdict.REJECT:
            self.trip(f"invalid plant state ({self.state_gate.last_reason}) at sample {msg.seq}")
            return
        # the measured state, as a real supervisor sees it (x_true exists in simulation only)
        for i, (v, lim) in enumerate(zip(msg.x, self.limits, strict=True)):
            if abs(v) > lim:
                self.trip(f"|x{i + 1}| = {abs(v):.6g} > {lim:.6g} at sample {msg.seq}")
                return

    def trip(self, reason: str) -> None:
        self.tripped = reason
        self.stop_pub.publish(String(data=f"supervisor stop: {reason}"))
        self.get_logger().error(f"TRIPPED: {reason}")


def main(args: list[str] | None = None) -> int:
    return common.run(SupervisorNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
