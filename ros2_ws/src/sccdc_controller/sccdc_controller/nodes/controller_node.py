"""Controller node: the configured law on matching state and estimate samples.

Messages in, arrays to :class:`~sccdc_controller.core.decide.ControllerCore`, its answer
out: ``controller/command`` (the input for that sample), ``controller/status`` (``z_i``,
barriers, margins, BLF value, the command, flags) and ``diagnostics``. The law runs when
the state and the estimate of the same sample are both in; a repeated sample is answered
from the cache. Gains change at runtime through the parameter services (validated by the
schema and by the core, which refuses gains that would cross a barrier at the current
sample; in effect from the next sample).

A barrier crossing means the law is undefined: no command is sent, the status says
``feasible = false`` and ``diagnostics`` goes to ERROR, which ends a lockstep run.
Inputs with an unexpected number of publishers (a forged source) are not acted on.
Where it shares a process with the ESO (``compose.handoff``), it subscribes to neither input:
the ESO hands it each sample it accepted and its observer state, and the two share one
state gate (:mod:`.handoff`).

In real time the watchdog guards the inputs: the deadline and liveliness QoS events of
plant/state and eso/estimate, a timer check of arrival times, and the age of each state
put the controller in safe mode (``watchdog.safe_mode``), sent every period and reported
at ERROR with the status' ``controller`` field ``safe-hold``/``safe-zero``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.event_handler import SubscriptionEventCallbacks
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from sccdc_msgs.msg import ConstraintStatus, EsoEstimate, PlantState

from ..core.config import Config
from ..core.decide import Answer, ControllerCore, Kind, margins
from ..core.eso import build_observer_runtime
from ..core.gate import InputGate, Verdict, stop_verdict
from ..core.simulate import build_loop
from ..core.watchdog import Mode, Watchdog, WatchdogParams
from . import cdr, common, topics
from .handoff import Handoff, chosen
from .joints import CommandSink, JointStateReader


class ControllerNode(common.StackNode):
    """ROS adapter around :class:`~sccdc_controller.core.decide.ControllerCore`."""

    def __init__(self, handoff: Handoff | None = None, **kwargs: Any) -> None:
        super().__init__("controller", **kwargs)
        cfg = self.cfg
        self.handoff = handoff = chosen(cfg, "controller", handoff)
        if handoff is not None:
            handoff.controller = self
        loop = build_loop(cfg)
        self.law_name = loop.name
        self.n = cfg.n
        self.dt_s = cfg.dt_s
        self.k_c = cfg.plant.k_c
        self.realtime = cfg.timing.mode == "realtime"
        watchdog = Watchdog(WatchdogParams.from_config(cfg)) if self.realtime else None
        self.core = ControllerCore(cfg, loop.plant, loop.observers.bank, loop.law, watchdog)
        self.state: PlantState | None = None
        #: ``(state_seq, stamp_ns, q, q_next, q_next_du)`` of the latest estimate, by topic or
        #: handed over (then without the next step's first half: the ESO hands over every sample)
        self.estimate: tuple[int, int, tuple[float, ...], tuple[float, ...], tuple[float, ...]] | None = None
        # sample k answered from the estimate of k-1 finished here (PlantState inputs only: a
        # JointState does not carry the applied input the second half needs), on until our
        # own q of some sample differs from the ESO's (their eso.* differ, or a wrong ESO):
        # then told once, and every sample waits for the ESO's estimate as before
        self.observers = loop.observers
        self.model, self.observer_cfg = loop.plant, cfg.eso
        self.finishing = handoff is None and cfg.interface.state != "joint_state"
        self.finished_q: tuple[int, tuple[float, ...]] | None = None
        self.counters = {"finished_here": 0}
        self.last_seq: int | None = None
        self.out_seq = 0
        self.cached: common.CommandOut | None = None
        self.state_gate = common.state_gate(cfg)  # with the handoff, the ESO's (Handoff.join)
        # handed over, the estimate is q alone (xe_hat is read out of q, for the message)
        nq = len(loop.observers.q0)
        est_fields = {"q": (nq,)} if handoff is not None else \
            {"q": (nq,), "xe_hat": (self.n,), "q_next": (nq, 0), "q_next_du": (nq, 0)}
        self.est_gate = InputGate("eso/estimate", est_fields, cfg.input_gate.max_abs)
        self.sink = CommandSink(self, cfg)
        self.cmd_pub = self.sink.pub
        self.status_pub = self.loop_publisher(ConstraintStatus, topics.STATUS, common.stream_qos(cfg))
        self.diag_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, common.stream_qos(cfg))
        self.episodes_told = 0
        events: dict[str, Any] = {}
        if watchdog is not None:
            for topic in (topics.STATE, topics.ESTIMATE):
                events[topic] = SubscriptionEventCallbacks(deadline=self._event(self.on_deadline, topic),
                                                           liveliness=self._event(self.on_liveliness, topic))
        qos = common.input_qos(cfg, watched=True)
        self.joint_reader = JointStateReader(cfg) if cfg.interface.state == "joint_state" else None
        inputs: dict[str, Any] = {}
        if handoff is None:  # else the ESO hands us each sample it accepted, and its estimate (handoff.py)
            if self.joint_reader is not None:
                # a robot's joint_state_broadcaster offers no deadline or liveliness: requesting them
                # would leave its joint_states unmatched, so here the watchdog goes by arrival times
                inputs["state"] = self.create_subscription(JointState, topics.JOINT_STATES, self.on_joint_state,
                                                           common.STACK_QOS)
            else:
                inputs["state"] = self.create_subscription(PlantState, topics.STATE, self.on_state_bytes, qos,
                                                           event_callbacks=events.get(topics.STATE), raw=True)
            inputs["estimate"] = self.create_subscription(EsoEstimate, topics.ESTIMATE, self.on_estimate, qos,
                                                          event_callbacks=events.get(topics.ESTIMATE), raw=True)
        # with the handoff the ESO gates the state's publishers, and no estimate comes by topic
        self.sources = common.SourceGate(self, cfg, inputs)
        self.acted_state: PlantState | None = None
        self.safe_timer = self.create_timer(self.dt_s, self.on_safe_tick)
        self.safe_timer.cancel()  # runs only in safe mode
        # whether it runs, so a nominal sample does not cancel it again: rclpy's cancel took 12 µs
        # at the median and 31 at the p99 after 2 ms asleep (CPUs polling; bench/wake_probe.py),
        # before the command
        self.safe_ticking = False
        if watchdog is not None:
            # a second, independent detector: rclpy 7.1.6's EventsExecutor was seen to drop QoS
            # event callbacks ("Unable to convert call argument"), so arrival times are checked too
            self.create_timer(watchdog.p.deadline_s / 2, self.on_watch_tick)
        self.trusted_snapshot = (self.state_gate.snapshot(), self.est_gate.snapshot())
        # the plant, and the ESO where it takes the commands by topic (a JointState input)
        cmd_readers = 2 if handoff is None and cfg.interface.state == "joint_state" else 1
        self.stop_sub = self.create_subscription(String, topics.STOP, self.on_stop, common.STOP_QOS)
        # no answer before the supervisor's stop can reach us: a stop that came later would be
        # in our status only samples after its breach (common.MatchGate)
        self.match = common.MatchGate(self, cfg, [common.Readers(self.cmd_pub, subscribers=cmd_readers),
                                                  common.Readers(self.status_pub, subscribers=0),
                                                  common.Readers(self.diag_pub, subscribers=0)],
                                      inputs=[(self.stop_sub, 1 if cfg.supervisor.enabled else 0)])
        self.stops: list[str] = []
        if handoff is not None:
            handoff.join()
        self.get_logger().info(f"law {self.law_name}, n = {self.n}")

    @staticmethod
    def _event(handler: Callable[[str, Any], None], topic: str) -> Callable[[Any], None]:
        def callback(info: Any) -> None:
            handler(topic, info)
        return callback

    # -- runtime gain changes ------------------------------------------------------------
    def accept(self, cfg: Config) -> str | None:
        return self.core.propose(cfg)

    def apply(self, cfg: Config) -> None:
        self.cfg = cfg  # the core swaps the accepted gains in before the next sample
        if cfg.eso != self.observer_cfg:
            # a first half the ESO computed before the change does not continue with ours after it
            self.observers = build_observer_runtime(cfg, self.model)
            self.observer_cfg = cfg.eso
            self.estimate = None

    def exit_code(self) -> int:
        ignored = any("ignored" in s for s in self.stops)
        return 1 if self.sources.check_.episodes or ignored else 0

    # -- loop ------------------------------------------------------------------------------
    def on_state(self, msg: PlantState) -> None:
        verdict = self.state_gate.check(msg.seq, common.stamp_ns(msg), common.state_fields(msg))
        self._take(verdict, msg, self.state_gate, "state")

    def on_state_bytes(self, data: bytes) -> None:
        # read from the bytes, as the estimate: no PlantState built per sample (common.StateSample)
        st = common.read_state(self, self.state_gate, data)
        if st is not None:
            self.on_state(st)

    def on_joint_state(self, msg: JointState) -> None:
        assert self.joint_reader is not None
        st = self.joint_reader.take(self, msg, self.state_gate)
        if st is None:
            return
        # the applied input is the ESO's business; the controller's gate compares like with like
        st.u_applied = 0.0
        self.on_state(st)

    def on_estimate(self, data: bytes) -> None:
        # read from the CDR bytes (a raw subscription): no EsoEstimate object is built per
        # sample, in a cycle whose CPU the loop's processes share on two CPUs
        try:
            stamp, _, state_seq, q, xe_hat, q_next, q_next_du = cdr.estimate(data)
        except cdr.CdrError as exc:
            self._take(self.est_gate.reject("length", str(exc)), None, self.est_gate, "estimate")
            return
        verdict = self.est_gate.check(state_seq, stamp, {"q": q, "xe_hat": xe_hat, "q_next": q_next,
                                                         "q_next_du": q_next_du})
        mine = self.finished_q
        if mine is not None and mine[0] == state_seq and verdict is Verdict.NEW:
            self.finished_q = None
            if mine[1] != q:
                self.finishing = False
                text = (f"the estimate of sample {state_seq} finished here differs from the ESO's (max "
                        f"|dq| = {max(abs(a - b) for a, b in zip(mine[1], q, strict=True)):.3g}): the two nodes' "
                        "eso.* or dt_s differ, or the ESO's estimate is wrong; from now on every sample waits for "
                        "the ESO's estimate")
                self.get_logger().error(text)
                if self.state is not None:
                    self.publish_diagnostics(self.state, text)
        self._take(verdict, (state_seq, stamp, q, q_next, q_next_du), self.est_gate, "estimate")

    def on_handed(self, st: PlantState, q: tuple[float, ...]) -> None:
        """From the ESO of this process (:mod:`.handoff`): a sample its gate, ours too, passed as new."""
        self.state = st
        stamp = common.stamp_ns(st)
        self._take(self.est_gate.check(st.seq, stamp, {"q": q}), (st.seq, stamp, q, (), ()), self.est_gate,
                   "estimate")

    def on_handed_repeat(self, st: PlantState) -> None:
        """From the ESO of this process: a sample the shared state gate found repeated."""
        self._take(Verdict.REPEAT, st, self.state_gate, "state")

    def _take(self, verdict: Verdict, msg: Any, gate: InputGate, slot: str) -> None:
        if verdict is Verdict.REJECT:
            self.get_logger().error(f"rejected {gate.last_reason}", throttle_duration_sec=1.0)
            return
        if verdict is Verdict.REPEAT:
            if self.cached is not None and self.cached.state_seq == gate.last_seq:
                # a retransmitted sample: the same answer, unless a newer command (safe
                # mode) went out since, which the receivers would see as reordered. Not in
                # real time: there the plant offers sample 0 until the loop closes, and the
                # offers queued while this process started (about 40 at 1 kHz) came after an
                # answer the plant gets (its subscription was matched first); answering each
                # again held sample 1 up by 7-15 ms
                if self.cached.seq == self.out_seq - 1 and not self.realtime:
                    self.send(self.cached)
            else:
                # not answered yet (publishers were not matched when it first came): the
                # re-send is the plant asking again, so try again; without this the loop
                # waited forever at start-up whenever the first sample beat discovery
                self.try_step()
            return
        setattr(self, slot, msg)
        self.try_step()

    def now_s(self) -> float:
        # the ROS clock: system time in real time, the clock the plant stamps its samples with
        return float(self.clock_ns()) * 1e-9

    def try_step(self) -> None:
        st, est = self.state, self.estimate
        if st is None or est is None:
            return
        seq = st.seq
        # a JointState has no sample number: each node counts its own in real time, so the
        # estimate of a sample is the one with its stamp (the ESO copies the state's)
        if self.joint_reader is not None:
            if common.stamp_ns(st) != est[1]:
                return
            q: tuple[float, ...] | None = est[2]
        elif seq == est[0]:
            q = est[2]
        elif seq == est[0] + 1 and self.finishing and est[3] and est[4]:
            # the estimate of the sample before, finished below once the sample is ours to answer; the
            # gate lets each half be empty or whole, and an estimate with one of them alone is not finished
            q = None
        else:
            return
        if self.last_seq is not None and seq <= self.last_seq:
            return
        if self.core.failed is not None or not self.match.check():
            return
        if not self.sources.trusted(time.monotonic(), ("state", "estimate")):
            self.withhold(st)  # untrusted, or a match under way: the plant re-sends either way
            return
        self.last_seq = seq
        x = tuple(st.x)
        if q is None:
            q = self.observers.finish(est[3], est[4], x, st.u_applied)
            self.finished_q = (seq, q)
            self.counters["finished_here"] += 1
        now = self.now_s() if self.realtime else None
        answer = self.core.step(seq, x, q, now, common.stamp_ns(st) * 1e-9)
        if answer.note:
            # the fallback latched, gains swapped in, safe mode left: said once, and at once
            (self.get_logger().error if "observer diverging" in answer.note else self.get_logger().warning)(answer.note)
        if answer.kind is Kind.SAFE:
            self.announce_watchdog()
            self.publish_safe(st)
            return
        if answer.kind is Kind.FAIL:
            self.fail(st, answer)
            return
        if self.safe_ticking and self.core.watchdog is not None and self.core.watchdog.mode is Mode.NOMINAL:
            self.safe_timer.cancel()
            self.safe_ticking = False
        self.acted_state = st
        self.trusted_snapshot = (self.state_gate.snapshot(), self.est_gate.snapshot())
        cmd = common.CommandOut(st.header.stamp, self.out_seq, seq, answer.u)
        self.cached = cmd
        self.send(cmd)
        self.publish_status(st, answer)
        self.out_seq += 1
        if answer.note:
            self.publish_diagnostics(st, None)

    def send(self, cmd: common.CommandOut) -> None:
        self.sink.publish(cmd)
        if self.handoff is not None:
            self.handoff.command(cmd)

    def withhold(self, st: PlantState) -> None:
        """Not acting on an untrusted pair; forget what arrived since the last one acted on."""
        self.state_gate.restore(self.trusted_snapshot[0])
        self.est_gate.restore(self.trusted_snapshot[1])
        self.state = self.estimate = None  # the true source re-sends it
        self.publish_diagnostics(st, self.sources.reason)

    # -- watchdog (real time) ---------------------------------------------------------------
    def on_deadline(self, topic: str, info: Any) -> None:
        wd = self.core.watchdog
        assert wd is not None
        wd.stale(self.now_s(), f"no {topic} sample for {1e3 * wd.p.deadline_s:.3g} ms (deadline missed, "
                               f"{info.total_count} so far)")
        self.announce_watchdog()

    def on_watch_tick(self) -> None:
        wd = self.core.watchdog
        assert wd is not None
        now = self.now_s()
        if wd.expired(now):
            assert wd.last_fresh_s is not None
            wd.stale(now, f"no fresh sample for {1e3 * (now - wd.last_fresh_s):.3g} ms (> deadline "
                          f"{1e3 * wd.p.deadline_s:.3g} ms; timer check)")
            self.announce_watchdog()

    def on_liveliness(self, topic: str, info: Any) -> None:
        wd = self.core.watchdog
        assert wd is not None
        if info.alive_count == 0 and info.not_alive_count_change > 0:
            wd.stale(self.now_s(), f"the publisher of {topic} lost liveliness (silent for its "
                                   f"{wd.p.lease_s:g} s lease)")
            self.announce_watchdog()

    def announce_watchdog(self) -> None:
        """Log, report and start the safe command once per safe-mode episode."""
        wd = self.core.watchdog
        assert wd is not None
        if len(wd.episodes) == self.episodes_told:
            return
        self.episodes_told = len(wd.episodes)
        text = f"safe mode ({wd.p.safe_mode}, u = {wd.safe_command():.6g}): {wd.reason}"
        self.get_logger().error(text)
        self.safe_timer.reset()
        self.safe_ticking = True
        st = self.state or self.acted_state
        if st is not None:
            self.publish_safe(st)
            self.publish_diagnostics(st, text)

    def on_safe_tick(self) -> None:
        """Every period in safe mode: the safe command, whether or not anything arrives."""
        st = self.state or self.acted_state
        wd = self.core.watchdog
        if wd is not None and wd.mode is not Mode.NOMINAL and st is not None:
            self.publish_safe(st)

    def publish_safe(self, st: PlantState) -> None:
        wd = self.core.watchdog
        assert wd is not None
        cmd = common.CommandOut(st.header.stamp, self.out_seq, st.seq, wd.safe_command())
        self.send(cmd)
        self.publish_status(st, Answer(Kind.SAFE, cmd.u, (), f"safe-{wd.p.safe_mode}"))
        self.out_seq += 1  # after the status: command and status of one answer share a seq

    def on_stop(self, msg: String) -> None:
        """The supervisor's stop: honoured from the configured supervisor only."""
        verdict = stop_verdict(self.cfg.supervisor.enabled, self.stop_sub.get_publisher_count())
        text = f"{msg.data[:500]} ({verdict})"
        if text in self.stops:
            return
        self.stops.append(text)
        if verdict != "honoured":
            self.get_logger().error(f"stop on supervisor/stop {verdict}: {msg.data[:500]!r}")
            if self.state is not None:
                self.publish_diagnostics(self.state, f"stop {verdict}: {msg.data[:200]}")
            return
        if self.core.failed is None:
            self.core.fail(msg.data)
            st = self.state or self.acted_state
            if st is None:
                self.get_logger().error(msg.data)
            else:
                self.fail(st, Answer(Kind.FAIL, math.nan, (), self.law_name, msg.data))

    def fail(self, st: PlantState, answer: Answer) -> None:
        self.get_logger().error(answer.reason)
        self.publish_status(st, answer)
        self.publish_diagnostics(st, answer.reason)

    def publish_status(self, st: PlantState, answer: Answer) -> None:
        acted = answer.kind is Kind.ACT
        m, blf, violation, feasible = self.core.status(tuple(st.x), answer.z, acted)
        barriers = self.core.law.barriers
        failed = answer.kind is Kind.FAIL
        self.status_pub.publish(common.StatusOut(
            st.header.stamp, self.out_seq, st.seq, answer.active, math.nan if failed else answer.u, tuple(answer.z),
            tuple(barriers) if barriers is not None else (), tuple(m), float(blf),
            bool(feasible if answer.kind is not Kind.SAFE else not violation), bool(violation),
            answer.reason if failed else ""))
        if acted and (violation or st.seq % self.cfg.diagnostics.every == 0):
            self.publish_diagnostics(st, None)

    def publish_diagnostics(self, st: PlantState, failure: str | None) -> None:
        m = margins(tuple(st.x), self.k_c)
        worst = min(v / k for v, k in zip(m, self.k_c, strict=True))
        wd = self.core.watchdog
        failure = failure or (wd.reason if wd is not None else "") or self.core.degraded or None
        if failure is not None or worst < 0.0:
            level, text = DiagnosticStatus.ERROR, failure or f"constraint violated (margin {worst:.3g} k_c)"
        elif worst < self.cfg.diagnostics.warn_margin:
            level, text = DiagnosticStatus.WARN, f"within {worst:.3g} k_c of a constraint"
        else:
            level, text = DiagnosticStatus.OK, "inside every constraint"
        if level == DiagnosticStatus.OK and (self.state_gate.counters.rejected_total
                                             or self.est_gate.counters.rejected_total):
            level, text = common.gate_level(self.state_gate, self.est_gate)
        values: dict[str, Any] = {f"margin_x{i + 1}": f"{v:.6g}" for i, v in enumerate(m)}
        values.update(law=self.law_name, sample=st.seq, withheld_untrusted_source=self.sources.check_.withheld,
                      **self.counters, finishing_estimates=self.finishing)
        if wd is not None:
            values.update(watchdog_mode=wd.mode.value, safe_mode_episodes=len(wd.episodes))
        values.update(common.gate_values(state=self.state_gate, estimate=self.est_gate))
        arr = common.diagnostic("controller", level, text, values, st.header.stamp)
        self.diag_pub.publish(arr)


def main(args: list[str] | None = None) -> int:
    return common.run(ControllerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
