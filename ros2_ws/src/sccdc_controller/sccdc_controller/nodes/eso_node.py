"""ESO node: observer state from the plant's samples, published for the controller.

On sample ``k`` it steps ``q_{k-1} -> q_k`` with ``(x_{k-1}, x_k, u_{k-1})``, exactly the
call the offline simulator makes, and publishes ``q_k``. The applied input comes with the
sample (``PlantState.u_applied``), so the estimate cannot race the command topic; the
command stream is still watched, and a command the plant did not apply is reported.
Every input passes the core's :class:`~sccdc_controller.core.gate.InputGate` first; a
repeated sample is answered from the cache; a sample that skips numbers (real-time mode
can lose samples; lockstep cannot) is counted and the observer is stepped across the gap
(:meth:`EsoNode.advance`). Counters go to
``/diagnostics``.
"""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray

from sccdc_msgs.msg import ControlCommand, EsoEstimate, PlantState

from ..core.config import Config
from ..core.eso import xe_hat_vector
from ..core.gate import InputGate, Verdict
from ..core.simulate import build_observer_runtime, build_plant_runtime
from . import common

#: beyond this many lost samples the observer is restarted instead of stepped across the gap
MAX_GAP_PERIODS = 10_000


class EsoNode(common.ConfiguredNode):
    """ROS adapter around :class:`sccdc_controller.core.simulate.ObserverRuntime`."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__("eso", **kwargs)
        self.plant = build_plant_runtime(self.cfg)
        self.rt = build_observer_runtime(self.cfg, self.plant.plant)
        self.constants = self.plant.constants
        self.n = self.cfg.n
        self.last_seq: int | None = None
        self.out_seq = 0
        self.x_prev: tuple[float, ...] = ()
        self.q = self.rt.q0
        self.cached: EsoEstimate | None = None
        self.counters = {"command_mismatch": 0}
        max_abs = float(self.cfg["gate.max_abs"])
        self.state_gate = InputGate("plant/state", {"x": (self.n,), "delta": (self.n, 0), "u": (1,)}, max_abs)
        self.cmd_gate = InputGate("controller/command", {"u": (1,)}, max_abs)
        self.diag_every = max(1, round(float(self.cfg["diagnostics.period_s"]) / self.cfg.dt_s))
        self.commands: dict[int, float] = {}
        self.pub = self.create_publisher(EsoEstimate, common.TOPIC_ESTIMATE, common.watched_qos(self.cfg))
        self.diag_pub = self.create_publisher(DiagnosticArray, common.TOPIC_DIAGNOSTICS, common.STACK_QOS)
        self.create_subscription(PlantState, common.TOPIC_STATE, self.on_state, common.STACK_QOS)
        self.create_subscription(ControlCommand, common.TOPIC_COMMAND, self.on_command, common.STACK_QOS)
        # estimate: controller (+ recorder); diagnostics: the recorder
        self.gate = common.PeerGate(self, self.cfg, [(self.pub, 1, 1), (self.diag_pub, 0, 1)])
        self.pending: Config | None = None
        common.on_parameter_change(self, self.accept)
        self.get_logger().info(f"observers {list(self.rt.bank.state_names)}")

    def accept(self, cfg: Config) -> str | None:
        findings = self.rt.bank.hurwitz_findings(cfg)
        if findings:
            return "; ".join(findings)
        self.pending = cfg
        return None

    def close(self) -> None:
        """Report the input gate's counters when the node stops."""
        self.get_logger().info(f"observer stopped at sample {self.last_seq}: state gate "
                               f"{self.state_gate.counters.as_dict()}, command gate "
                               f"{self.cmd_gate.counters.as_dict()}, {self.counters}")

    def on_command(self, msg: ControlCommand) -> None:
        if self.cmd_gate.check(msg.seq, common.stamp_ns(msg), {"u": (msg.u,)}) is not Verdict.NEW:
            return
        self.commands[msg.state_seq] = msg.u
        if len(self.commands) > 64:
            self.commands.pop(min(self.commands))

    def advance(self, periods: int, x: tuple[float, ...], u: float) -> tuple[float, ...]:
        """Step the observer over ``periods`` sample periods ending at the sample ``x``.

        Real time can lose samples. The controller missed the same ones (it acts on the
        estimate of the sample it has), so the plant held ``u`` over the whole gap; the
        measured state is interpolated linearly across it, the model the first-order-hold
        discretization already makes within one period.
        """
        q = self.q
        if periods > MAX_GAP_PERIODS:
            self.get_logger().warning(f"{periods} samples missing; observer restarted from the measured state")
            return self.rt.restart(q, x)
        x0 = self.x_prev
        prev = x0
        for j in range(1, periods + 1):
            xj = x if j == periods else tuple(a + (b - a) * j / periods for a, b in zip(x0, x, strict=True))
            q = self.rt.step(prev, xj, (u,), q, self.constants)
            prev = xj
        return q

    def on_state(self, msg: PlantState) -> None:
        if not self.gate.check():
            return  # not matched yet: the plant re-sends the sample
        x = tuple(msg.x)
        verdict = self.state_gate.check(msg.seq, common.stamp_ns(msg),
                                        {"x": x, "delta": tuple(msg.delta), "u": (msg.u_applied,)})
        if verdict is Verdict.REJECT:
            self.get_logger().error(f"rejected {self.state_gate.last_reason}", throttle_duration_sec=1.0)
            return
        if verdict is Verdict.REPEAT:
            if self.cached is not None:
                self.pub.publish(self.cached)
            return
        seq = msg.seq
        if self.pending is not None:
            self.cfg, self.pending = self.pending, None
            self.rt = build_observer_runtime(self.cfg, self.plant.plant)
        if self.last_seq is None or seq == 0:
            # joining a running real-time plant late: start from the measured state, not x(0)
            self.q = self.rt.q0 if seq == 0 else self.rt.restart(self.rt.q0, x)
        else:
            sent = self.commands.get(seq - 1)
            if sent is not None and sent != msg.u_applied:
                self.counters["command_mismatch"] += 1
            self.q = self.advance(seq - self.last_seq, x, msg.u_applied)
        self.x_prev = x
        self.last_seq = seq
        out = EsoEstimate()
        out.header.stamp = msg.header.stamp
        out.seq = self.out_seq
        self.out_seq += 1
        out.state_seq = seq
        out.q = list(self.q)
        out.xe_hat = xe_hat_vector(self.rt.bank, self.q)
        self.cached = out
        self.pub.publish(out)
        if seq % self.diag_every == 0:
            level, text = common.gate_level(self.state_gate, self.cmd_gate)
            values = {**{f"state_{k}": v for k, v in self.state_gate.counters.as_dict().items()},
                      **{f"command_{k}": v for k, v in self.cmd_gate.counters.as_dict().items()},
                      **self.counters, "sample": seq}
            self.diag_pub.publish(common.diagnostic("eso", level, text, values, msg.header.stamp))


def main(args: list[str] | None = None) -> int:
    return common.run(EsoNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
