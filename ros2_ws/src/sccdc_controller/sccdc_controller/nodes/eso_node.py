"""ESO node: observer state from the plant's samples, published for the controller.

On sample ``k`` it steps ``q_{k-1} -> q_k`` with ``(x_{k-1}, x_k, u_{k-1})``, exactly the
call the offline simulator makes, and publishes ``q_k`` with the first half of the next
step (``q_next``, ``q_next_du``: :meth:`~sccdc_controller.core.eso.EsoBank.compile_split`),
from which the controller finishes ``q_{k+1}`` when sample ``k+1`` reaches it, without
waiting for this node's next estimate. The applied input comes with the
sample (``PlantState.u_applied``, after the actuator's limits), so the estimate cannot race
the command topic, and the command topic is watched in the ROS graph only (its publishers
counted at each diagnostics report: a second one is reported); the commands themselves are
taken where a JointState input needs them for the applied input, or handed over by call,
and there a command the plant did not apply is counted (saturation shows there). Every
input passes the core's input gate first and its publisher gate (a second publisher of
``plant/state`` is an untrusted source: nothing is estimated from it); a repeated
sample is answered from the cache in lockstep (in real time every reader was matched
before the first answer, so none needs it again); a sample that skips numbers (real time
can lose samples, and its inputs keep only the newest, ``realtime.input_depth``;
lockstep cannot) is counted and the observer is stepped across the gap
(:meth:`~sccdc_controller.core.eso.ObserverRuntime.advance`). Counters go to ``diagnostics``.
Where it shares a process with the controller (``compose.handoff``), it hands the controller
each accepted sample and its observer state by call before it builds and publishes the
estimate, and the two share one state gate (:mod:`.handoff`).
"""

from __future__ import annotations

import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from sensor_msgs.msg import JointState

from sccdc_msgs.msg import ControlCommand, EsoEstimate, PlantState

from ..core.config import Config
from ..core.eso import build_observer_runtime, xe_hat_vector
from ..core.gate import InputGate, Verdict
from ..core.model import build_plant
from ..core.plant import Actuator
from . import cdr, common, topics
from .handoff import Handoff, chosen
from .joints import CommandSource, JointStateReader


class EsoNode(common.StackNode):
    """ROS adapter around :class:`sccdc_controller.core.eso.ObserverRuntime`."""

    def __init__(self, handoff: Handoff | None = None, **kwargs: Any) -> None:
        super().__init__("eso", **kwargs)
        self.handoff = handoff = chosen(self.cfg, "ESO", handoff)
        if handoff is not None:
            handoff.eso = self
        self.model = build_plant(self.cfg)
        self.rt = build_observer_runtime(self.cfg, self.model)
        self.last_seq: int | None = None
        self.out_seq = 0
        self.x_prev: tuple[float, ...] = ()
        self.q = self.rt.q0
        #: ``(p, b)``: the first half of the step to the next sample (published with the estimate)
        self.prior: tuple[tuple[float, ...], tuple[float, ...]] | None = None
        self.cached: common.EstimateOut | None = None
        self.counters = {"observer_restarts": 0}
        self.state_gate = common.state_gate(self.cfg)
        self.command_source = CommandSource(self.cfg)
        self.cmd_gate = InputGate(self.command_source.topic, {"u": (1,)}, self.cfg.input_gate.max_abs)
        self.commands: dict[int, float] = {}
        self.pub = self.loop_publisher(EsoEstimate, topics.ESTIMATE, common.watched_qos(self.cfg))
        self.diag_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, common.stream_qos(self.cfg))
        self.joint_reader: JointStateReader | None = None
        self.state_sub: Any
        if self.cfg.interface.state == "joint_state":
            self.joint_reader = JointStateReader(self.cfg)
            self.state_sub = self.create_subscription(JointState, topics.JOINT_STATES, self.on_joint_state,
                                                      common.STACK_QOS)
        elif self.tap is not None and self.tap.by_call(topics.STATE, self.cfg):
            # handed each sample by the plant beside us (common.Tap); the graph counts its publishers
            self.tap.add_reader(topics.STATE, self.on_state_handed)
            self.state_sub = common.GraphWatch(self, topics.STATE)
        elif handoff is not None and self.cfg.timing.mode == "realtime":
            # the controller subscribes to nothing: its watchdog's QoS events come through us
            self.state_sub = self.create_subscription(PlantState, topics.STATE, self.on_state_bytes,
                                                      common.input_qos(self.cfg, watched=True),
                                                      event_callbacks=handoff.state_events(), raw=True)
        else:
            self.state_sub = self.create_subscription(PlantState, topics.STATE, self.on_state_bytes,
                                                      common.input_qos(self.cfg, watched=False), raw=True)
        watched: dict[str, Any] = {}
        # the commands themselves come by call with the handoff (handoff.py), and by topic for a
        # JointState input, whose applied input is our last command through the actuator model.
        # A PlantState brings its applied input: then the command topic is watched in the graph
        # only, as a subscription would cost each command one more send, on the loop's path
        self.watch_commands = handoff is not None or self.joint_reader is not None
        if handoff is None and self.joint_reader is None:
            watched["command"] = common.GraphWatch(self, self.command_source.topic)
        elif handoff is None:
            if self.command_source.float64:
                watched["command"] = self.create_subscription(
                    self.command_source.msg_type, self.command_source.topic, self.on_command, common.STACK_QOS)
            else:
                # read from the bytes (no message object per cycle)
                watched["command"] = self.create_subscription(ControlCommand, topics.COMMAND, self.on_command_bytes,
                                                              common.STACK_QOS, raw=True)
        # joint_state with interface.applied command: the input the plant applied is our own
        # last command through the actuator model (a JointState does not say it)
        self.actuator = Actuator(self.cfg.plant.u_max, self.cfg.plant.du_max, self.cfg.dt_s)
        self.applied: dict[int, float] = {}
        self.waiting: PlantState | None = None
        self.latest_command: tuple[int, float] | None = None
        self.lockstep = self.cfg.timing.mode == "lockstep"
        if self.watch_commands:
            self.counters["command_mismatch"] = 0
        self.sources = common.SourceGate(self, self.cfg, {"state": self.state_sub})
        # a second publisher of the command is reported (it is the plant's input, not ours)
        self.cmd_sources = common.SourceGate(self, self.cfg, watched)
        self.trusted_snapshot = self.state_gate.snapshot()
        self.match = common.MatchGate(self, self.cfg, [common.Readers(self.pub, subscribers=int(handoff is None)),
                                                       common.Readers(self.diag_pub, subscribers=0)])
        self.pending: Config | None = None
        if handoff is not None:
            handoff.join()
        self.get_logger().info(f"observers {list(self.rt.bank.state_names)}")

    def accept(self, cfg: Config) -> str | None:
        findings = self.rt.bank.hurwitz_findings(cfg)
        return "; ".join(findings) if findings else None

    def apply(self, cfg: Config) -> None:
        self.pending = cfg  # swapped in before the next sample

    def close(self) -> None:
        """Report the input gate's counters when the node stops."""
        commands = f", command gate {self.cmd_gate.counters.as_dict()}" if self.watch_commands else ""
        self.get_logger().info(f"observer stopped at sample {self.last_seq}: state gate "
                               f"{self.state_gate.counters.as_dict()}{commands}, {self.counters}")

    def exit_code(self) -> int:
        return 1 if self.sources.check_.episodes or self.cmd_sources.check_.episodes else 0

    def on_state_bytes(self, data: bytes) -> None:
        # read from the bytes: no PlantState built per sample (common.StateSample)
        st = common.read_state(self, self.state_gate, data)
        if st is not None:
            self.on_state(st)

    def on_state_handed(self, data: bytes, msg: common.StateOut) -> None:
        # the plant's own sample beside us: its fields, not its bytes read again
        self.on_state(msg)

    def on_command_bytes(self, data: bytes) -> None:
        try:
            stamp_ns, seq, state_seq, u = cdr.command(data)
        except cdr.CdrError as exc:
            self.cmd_gate.reject("length", f"{topics.COMMAND}: {exc}")
            return
        self.take_command(seq, state_seq, stamp_ns, u)

    def on_command(self, msg: Any) -> None:
        try:
            seq, state_seq, stamp_ns, u = self.command_source.read(msg, self.last_seq or 0)
        except ValueError as exc:
            self.cmd_gate.reject("length", str(exc))
            return
        self.take_command(seq, state_seq, stamp_ns, u)

    def take_command(self, seq: int, state_seq: int, stamp_ns: int, u: float) -> None:
        # no ``arrived``: withheld as a match under way, a command would be lost for good (the
        # plant re-sends its samples, nothing re-sends a command to us), and a lockstep sample
        # would wait on it without a word; a count of 0 here opens an episode, reported
        if not self.cmd_sources.trusted(time.monotonic()):
            return
        if self.cmd_gate.check(seq, stamp_ns, {"u": (u,)}) is not Verdict.NEW:
            return
        self.commands[state_seq] = u
        self.latest_command = (state_seq, u)
        if len(self.commands) > 64:
            self.commands.pop(min(self.commands))
        waiting = self.waiting
        if waiting is not None and waiting.seq - 1 in self.commands:
            self.waiting = None
            self.on_joint_sample(waiting)

    # -- joint_state interface ------------------------------------------------------------
    def on_joint_state(self, msg: JointState) -> None:
        assert self.joint_reader is not None
        st = self.joint_reader.take(self, msg, self.state_gate)
        if st is None:
            return
        if self.joint_reader.effort_joint:
            self.on_state(st)
        else:
            self.on_joint_sample(st)

    def on_joint_sample(self, st: PlantState) -> None:
        """The applied input of a JointState sample, from our commands; then the usual estimate."""
        k = st.seq
        if k in self.applied:  # a retransmission: what it was then
            st.u_applied = self.applied[k]
            self.on_state(st)
            return
        if k > 0 and self.last_seq is not None:
            prev = self.applied.get(k - 1, 0.0)
            if self.lockstep:
                u = self.commands.get(k - 1)
                if u is None:  # the command that moved the plant here is still on its way
                    self.waiting = st
                    return
            else:
                u = self.latest_command[1] if self.latest_command is not None else prev
            st.u_applied = self.actuator.apply(u, prev)
        self.applied[k] = st.u_applied
        if len(self.applied) > 64:
            self.applied.pop(min(self.applied))
        self.on_state(st)

    def on_state(self, msg: PlantState) -> None:
        if not self.match.check():
            return  # not matched yet: the plant re-sends the sample
        if not self.sources.trusted(time.monotonic(), ("state",)):
            # forget what arrived meanwhile: the true source re-sends it (a match under way, too)
            self.state_gate.restore(self.trusted_snapshot)
            self.report(msg.header.stamp, msg.seq)
            return
        x = tuple(msg.x)
        verdict = self.state_gate.check(msg.seq, common.stamp_ns(msg), common.state_fields(msg))
        if verdict is Verdict.REJECT:
            self.get_logger().error(f"rejected {self.state_gate.last_reason}", throttle_duration_sec=1.0)
            return
        if verdict is Verdict.REPEAT:
            if self.handoff is not None:
                self.handoff.repeat(msg)  # the controller may not have answered it yet
            if self.cached is not None and self.lockstep:
                # real time repeats only sample 0, offered until the loop closes, and every
                # reader of ours was matched before we published it: nothing to resend
                self.pub.publish(self.cached)
            return
        self.trusted_snapshot = self.state_gate.snapshot()
        seq = msg.seq
        if self.pending is not None:
            self.cfg, self.pending = self.pending, None
            self.rt = build_observer_runtime(self.cfg, self.model)
            self.prior = None  # computed with the gains before
        if self.last_seq is None or seq == 0:
            # joining a running real-time plant late: start from the measured state, not x(0)
            self.q = self.rt.q0 if seq == 0 else self.rt.restart(self.rt.q0, x)
        else:
            sent = self.commands.get(seq - 1)
            if sent is not None and sent != msg.u_applied:
                self.counters["command_mismatch"] += 1
            if seq == self.last_seq + 1 and self.prior is not None:
                # the step's first half was done at the last sample (and published with it)
                self.q = self.rt.finish(*self.prior, x, msg.u_applied)
            else:
                self.q, restarted = self.rt.advance(self.q, self.x_prev, x, msg.u_applied, seq - self.last_seq)
                if restarted:
                    self.counters["observer_restarts"] += 1
                    self.get_logger().warning(f"{seq - self.last_seq} samples missing; observer restarted from "
                                              "the measured state")
        self.x_prev = x
        self.last_seq = seq
        if self.handoff is not None:
            self.handoff.sample(msg, self.q)  # the command first: it is what the plant waits for
        self.prior = p, b = self.rt.prior(x, self.q)
        out = common.EstimateOut(msg.header.stamp, self.out_seq, seq, tuple(self.q),
                                 xe_hat_vector(self.rt.bank, self.q), tuple(p), tuple(b))
        self.out_seq += 1
        self.cached = out
        self.pub.publish(out)
        if seq % self.cfg.diagnostics.every == 0 or self.cmd_sources.reason:
            self.report(msg.header.stamp, seq)

    def report(self, st: common.StampLike, seq: int) -> None:
        if not self.watch_commands:
            self.cmd_sources.trusted(time.monotonic())  # the graph's count: no command arrives to check it
        level, text = common.gate_level(self.state_gate, self.cmd_gate)
        if self.cmd_sources.reason:
            level, text = DiagnosticStatus.ERROR, self.cmd_sources.reason
        if self.sources.reason:
            level, text = DiagnosticStatus.ERROR, self.sources.reason + "; nothing estimated from it"
        gates = {"state": self.state_gate, **({"command": self.cmd_gate} if self.watch_commands else {})}
        values = {**common.gate_values(**gates), **self.counters,
                  "sample": seq, "withheld_untrusted_source": self.sources.check_.withheld}
        self.diag_pub.publish(common.diagnostic("eso", level, text, values, st))


def main(args: list[str] | None = None) -> int:
    return common.run(EsoNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
