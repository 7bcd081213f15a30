"""Controller node: the configured law on matching state and estimate samples.

Publishes ``controller/command`` (the input for that sample), ``controller/status``
(``z_i``, barriers, margins, BLF value, flags) and ``/diagnostics``. The law runs when the
state and the estimate of the same sample are both in; a repeated sample is answered
from the cache. Gains change at runtime through the parameter services: a change is
validated against the schema, refused when the law evaluated with it at the current
sample would cross a barrier, and otherwise takes effect on the next sample.

A barrier crossing means the law is undefined: no command is sent, the status says
``feasible = false`` and ``/diagnostics`` goes to ERROR, which ends a lockstep run.

In real time a watchdog (:mod:`..core.watchdog`) guards the inputs: the deadline and
liveliness QoS events of plant/state and eso/estimate, and the age of each state sample,
put the controller in safe mode (``watchdog.safe_mode``: hold the last command computed
from fresh data, or zero), sent every period and reported at ERROR with the status'
``controller`` field ``safe-hold``/``safe-zero``; it leaves safe mode after
``watchdog.recover_samples`` fresh samples (no stale event among them) and a passed feasibility check.
"""

from __future__ import annotations

import math
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.event_handler import SubscriptionEventCallbacks
from std_msgs.msg import String

from sccdc_msgs.msg import ConstraintStatus, ControlCommand, EsoEstimate, PlantState

from ..core.config import Config
from ..core.errors import BarrierCrossedError
from ..core.gate import InputGate, Verdict
from ..core.laws import BacksteppingController, PiController, make_controller
from ..core.simulate import build_stack
from ..core.watchdog import Mode, Watchdog, WatchdogParams
from . import common
from .supervisor_node import STOP_QOS, TOPIC_STOP


def blf_value(b: tuple[float, ...], L: tuple[float, ...], z: list[float]) -> float:
    """``V_n = sum_i (b_i / 2) log(L_i^2 / (L_i^2 - z_i^2))``, for ``|z_i| < L_i`` only."""
    return sum(0.5 * bi * math.log(Li * Li / (Li * Li - zi * zi)) for bi, Li, zi in zip(b, L, z, strict=True))


class ControllerNode(common.ConfiguredNode):
    """ROS adapter around the core's controllers."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__("controller", **kwargs)
        self.stack = build_stack(self.cfg)
        self.ctrl = self.stack.controller
        self.law = self.stack.law
        self.n = self.cfg.n
        self.nq = len(self.stack.bank.state_names)
        self.dt_s = self.cfg.dt_s
        self.k_c = tuple(float(v) for v in self.cfg["plant.k_c"])
        self.state: PlantState | None = None
        self.estimate: EsoEstimate | None = None
        self.last_seq: int | None = None
        self.out_seq = 0
        self.cached: ControlCommand | None = None
        self.pending_params: tuple[float, ...] | None = None
        self.pending_pi: tuple[float, float] | None = None
        max_abs = float(self.cfg["gate.max_abs"])
        self.state_gate = InputGate("plant/state", {"x": (self.n,), "delta": (self.n, 0), "u": (1,)}, max_abs)
        self.est_gate = InputGate("eso/estimate", {"q": (self.nq,), "xe_hat": (self.n,)}, max_abs)
        self.failed: str | None = None
        self.diag_every = max(1, round(float(self.cfg["diagnostics.period_s"]) / self.dt_s))
        self.warn_margin = float(self.cfg["diagnostics.warn_margin"])
        self.cmd_pub = self.create_publisher(ControlCommand, common.TOPIC_COMMAND, common.STACK_QOS)
        self.status_pub = self.create_publisher(ConstraintStatus, common.TOPIC_STATUS, common.STACK_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, common.TOPIC_DIAGNOSTICS, common.STACK_QOS)
        self.watch: Watchdog | None = None
        self.last_sample = round(self.cfg.duration_s / self.dt_s)
        self.recover_z_fraction = float(self.cfg["watchdog.recover_z_fraction"])
        self.episodes_told = 0
        events: dict[str, Any] = {}
        if str(self.cfg["timing.mode"]) == "realtime":
            self.watch = Watchdog(WatchdogParams.from_config(self.cfg))
            for topic in (common.TOPIC_STATE, common.TOPIC_ESTIMATE):
                events[topic] = SubscriptionEventCallbacks(
                    deadline=lambda info, topic=topic: self.on_deadline(topic, info),
                    liveliness=lambda info, topic=topic: self.on_liveliness(topic, info))
        qos = common.watched_qos(self.cfg)
        self.state_sub = self.create_subscription(PlantState, common.TOPIC_STATE, self.on_state, qos,
                                                  event_callbacks=events.get(common.TOPIC_STATE))
        self.est_sub = self.create_subscription(EsoEstimate, common.TOPIC_ESTIMATE, self.on_estimate, qos,
                                                event_callbacks=events.get(common.TOPIC_ESTIMATE))
        self.acted_state: PlantState | None = None
        self.safe_timer = self.create_timer(self.dt_s, self.on_safe_tick)
        self.safe_timer.cancel()  # runs only in safe mode
        if self.watch is not None:
            # a second, independent detector: rclpy 7.1.6's EventsExecutor was seen to drop QoS
            # event callbacks ("Unable to convert call argument"), so arrival times are checked too
            self.create_timer(self.watch.p.deadline_s / 2, self.on_watch_tick)
        self.expected_publishers = int(self.cfg["gate.expected_publishers"])
        self.isolation = ""
        self.withheld = 0
        self.trusted_snapshot = (self.state_gate.snapshot(), self.est_gate.snapshot())
        # observer health: which state each state estimate xh_j estimates, and the limits
        self.innovation_pairs = self.stack.bank.xh_positions()
        self.innovation_limit = tuple(float(v) for v in self.cfg["eso.innovation_limit"])
        self.fallback: Any = None
        self.degraded = ""
        if self.law in ("sccdc", "fnrcdc") and self.innovation_pairs:
            # FLC: the same model compensation without the observer's disturbance estimate
            self.fallback = make_controller(self.cfg, self.stack.plant, self.stack.bank, "flc")
        # command: plant and ESO; status: nobody but the recorder
        self.gate = common.PeerGate(self, self.cfg, [(self.cmd_pub, 2, 1), (self.status_pub, 0, 1),
                                                     (self.diag_pub, 0, 1)])
        self.create_subscription(String, TOPIC_STOP, self.on_stop, STOP_QOS)
        common.on_parameter_change(self, self.accept)
        self.get_logger().info(f"law {self.law}, n = {self.n}")

    # -- runtime gain changes ------------------------------------------------------------
    def accept(self, cfg: Config) -> str | None:
        if str(cfg["controller.law"]) != self.law:
            return "controller.law cannot change while the loop runs; restart the node"
        findings = self.stack.bank.hurwitz_findings(cfg)
        if findings:
            return "; ".join(findings)
        if isinstance(self.ctrl, PiController):
            self.pending_pi = (float(cfg["pi.kp"]), float(cfg["pi.ki"]))
            return None
        params = self.ctrl.param_vector(cfg)
        if self.state is not None and self.estimate is not None:
            t = self.state.seq * self.dt_s
            try:
                self.ctrl.fn((t,), tuple(self.state.x), tuple(self.estimate.q), params)
            except BarrierCrossedError as exc:
                return (f"infeasible at the current sample (t = {t:.6g} s): with these gains "
                        f"|z{exc.index}| = {abs(exc.z):.6g} would reach L{exc.index} = {exc.L:.6g}")
            except (ZeroDivisionError, ValueError, OverflowError) as exc:
                return f"the law cannot be evaluated with these gains: {exc}"
        self.pending_params = params
        return None

    # -- loop ------------------------------------------------------------------------------
    def on_state(self, msg: PlantState) -> None:
        verdict = self.state_gate.check(msg.seq, common.stamp_ns(msg),
                                        {"x": tuple(msg.x), "delta": tuple(msg.delta), "u": (msg.u_applied,)})
        self._take(verdict, msg, self.state_gate, "state")

    def on_estimate(self, msg: EsoEstimate) -> None:
        verdict = self.est_gate.check(msg.state_seq, common.stamp_ns(msg),
                                      {"q": tuple(msg.q), "xe_hat": tuple(msg.xe_hat)})
        self._take(verdict, msg, self.est_gate, "estimate")

    def _take(self, verdict: Verdict, msg: Any, gate: InputGate, slot: str) -> None:
        if verdict is Verdict.REJECT:
            self.get_logger().error(f"rejected {gate.last_reason}", throttle_duration_sec=1.0)
            return
        if verdict is Verdict.REPEAT:
            if self.cached is not None and self.cached.state_seq == gate.last_seq:
                # a retransmitted sample: the same answer, unless a newer command (safe
                # mode) went out since, which the receivers would see as reordered
                if self.cached.seq == self.out_seq - 1:
                    self.cmd_pub.publish(self.cached)
            else:
                # not answered yet (publishers were not matched when it first came): the
                # re-send is the plant asking again, so try again; without this the loop
                # waited forever at start-up whenever the first sample beat discovery
                self.try_step()
            return
        setattr(self, slot, msg)
        self.try_step()

    def try_step(self) -> None:
        st, est = self.state, self.estimate
        if st is None or est is None or st.seq != est.state_seq:
            return
        seq = st.seq
        if self.last_seq is not None and seq <= self.last_seq:
            return
        if self.failed is not None or not self.gate.check():
            return
        if self.expected_publishers and not self.sources_trusted(st):
            return
        self.last_seq = seq
        if self.watch is not None and not self.watchdog_allows(st, est):
            return
        if self.watch is not None and seq >= self.last_sample:
            # the plant's last sample: it stops now by design, which is no fault
            self.watch.disarm()
        if self.pending_params is not None and isinstance(self.ctrl, BacksteppingController):
            self.ctrl.params, self.pending_params = self.pending_params, None
            self.get_logger().info(f"new gains in effect from sample {seq}")
        if self.pending_pi is not None and isinstance(self.ctrl, PiController):
            (self.ctrl.kp, self.ctrl.ki), self.pending_pi = self.pending_pi, None
        t = seq * self.dt_s
        x = tuple(st.x)
        if self.fallback is not None and not self.degraded:
            self.check_observer(st, est)
        ctrl = self.fallback if self.degraded else self.ctrl
        try:
            out = ctrl.compute(t, x, tuple(est.q))
        except BarrierCrossedError as exc:
            self.fail(st, str(exc.at(t)), z=[exc.z])
            return
        except (ZeroDivisionError, ValueError, OverflowError) as exc:
            self.fail(st, f"control law failed at t = {t:.6g} s: {exc}", z=[])
            return
        u = out[0]
        if not common.all_finite((u,)):
            self.fail(st, f"non-finite input u = {u!r} at t = {t:.6g} s", z=[])
            return
        ctrl.advance(t, x, self.dt_s)
        if self.watch is not None:
            self.watch.acted(u)
        self.acted_state = st
        self.trusted_snapshot = (self.state_gate.snapshot(), self.est_gate.snapshot())
        cmd = ControlCommand()
        cmd.header.stamp = st.header.stamp
        cmd.seq = self.out_seq
        cmd.state_seq = seq
        cmd.u = u
        self.cached = cmd
        self.cmd_pub.publish(cmd)
        z = list(out[1:1 + (self.n if isinstance(self.ctrl, BacksteppingController) else 1)])
        self.publish_status(st, z, feasible=True)
        self.out_seq += 1

    # -- watchdog (real time) ---------------------------------------------------------------
    def now_s(self) -> float:
        # the ROS clock: system time in real time, the clock the plant stamps its samples with
        return float(self.get_clock().now().nanoseconds) * 1e-9

    def on_deadline(self, topic: str, info: Any) -> None:
        assert self.watch is not None
        self.watch.stale(self.now_s(), f"no {topic} sample for {1e3 * self.watch.p.deadline_s:.3g} ms "
                                       f"(deadline missed, {info.total_count} so far)")
        self.announce_watchdog()

    def on_watch_tick(self) -> None:
        assert self.watch is not None
        now = self.now_s()
        if self.watch.expired(now):
            assert self.watch.last_fresh_s is not None
            self.watch.stale(now, f"no fresh sample for {1e3 * (now - self.watch.last_fresh_s):.3g} ms "
                                  f"(> deadline {1e3 * self.watch.p.deadline_s:.3g} ms; timer check)")
            self.announce_watchdog()

    def on_liveliness(self, topic: str, info: Any) -> None:
        assert self.watch is not None
        if info.alive_count == 0 and info.not_alive_count_change > 0:
            self.watch.stale(self.now_s(), f"the publisher of {topic} lost liveliness "
                                           f"(silent for its {self.watch.p.lease_s:g} s lease)")
            self.announce_watchdog()

    def watchdog_allows(self, st: PlantState, est: EsoEstimate) -> bool:
        """May the law act on this fresh pair? In safe mode, answer with the safe command."""
        assert self.watch is not None
        now = self.now_s()
        mode = self.watch.sample(now, st.seq, common.stamp_ns(st) * 1e-9)
        if mode is Mode.RECOVERING:
            why = self.feasibility_at(st, est)
            if why is None:
                episode = self.watch.episodes[-1]
                self.watch.recovered(now)
                self.safe_timer.cancel()
                self.get_logger().warning(
                    f"watchdog: fresh data and a feasible state at sample {st.seq}; the law acts again "
                    f"after {now - episode.entered_s:.3f} s in safe mode")
                return True
            self.get_logger().warning(f"watchdog: still in safe mode, {why}", throttle_duration_sec=1.0)
            mode = Mode.SAFE
        if mode is Mode.SAFE:
            self.announce_watchdog()
            self.publish_safe(st)
            return False
        return True

    def feasibility_at(self, st: PlantState, est: EsoEstimate) -> str | None:
        """The check before leaving safe mode: constraints, observer and barriers at this sample."""
        x = tuple(st.x)
        for i, (xi, kc) in enumerate(zip(x, self.k_c, strict=True)):
            if not abs(xi) < kc:
                return f"|x{i + 1}| = {abs(xi):.6g} is not inside k_c{i + 1} = {kc:.6g}"
        beyond = self.innovation_beyond_limit(st, est)
        if beyond is not None:
            return beyond
        t = st.seq * self.dt_s
        ctrl = self.fallback if self.degraded else self.ctrl
        try:
            out = ctrl.compute(t, x, tuple(est.q))
        except BarrierCrossedError as exc:
            return str(exc.at(t))
        except (ZeroDivisionError, ValueError, OverflowError) as exc:
            return f"the law cannot be evaluated: {exc}"
        if not common.all_finite((out[0],)):
            return f"the law gives u = {out[0]!r}"
        barriers = ctrl.barriers if isinstance(ctrl, BacksteppingController) else None
        if barriers:
            # near a barrier the BLF gain 1/(L^2 - z^2) is large and the sampled loop can
            # go unstable: resuming at |z1| close to L1 after a 1 s stale spell (dt 5 ms)
            # sent Example 2 to |x|/k_c = 1669 (a fault run before this check); resume only
            # well inside the barriers
            frac = self.recover_z_fraction
            for i, (zi, Li) in enumerate(zip(out[1:1 + len(barriers)], barriers, strict=True)):
                if abs(zi) > frac * Li:
                    return f"|z{i + 1}| = {abs(zi):.6g} > {frac:g} L{i + 1} = {frac * Li:.6g}"
        return None

    def announce_watchdog(self) -> None:
        """Log, report and start the safe command once per safe-mode episode."""
        assert self.watch is not None
        if len(self.watch.episodes) == self.episodes_told:
            return
        self.episodes_told = len(self.watch.episodes)
        text = f"safe mode ({self.watch.p.safe_mode}, u = {self.watch.safe_command():.6g}): {self.watch.reason}"
        self.get_logger().error(text)
        self.safe_timer.reset()
        st = self.state or self.acted_state
        if st is not None:
            self.publish_safe(st)
            self.publish_diagnostics(st, self.margins(st), text)

    def on_safe_tick(self) -> None:
        """Every period in safe mode: the safe command, whether or not anything arrives."""
        st = self.state or self.acted_state
        if self.watch is not None and self.watch.mode is not Mode.NOMINAL and st is not None:
            self.publish_safe(st)

    def publish_safe(self, st: PlantState) -> None:
        assert self.watch is not None
        cmd = ControlCommand()
        cmd.header.stamp = st.header.stamp
        cmd.seq = self.out_seq
        cmd.state_seq = st.seq
        cmd.u = self.watch.safe_command()
        self.cmd_pub.publish(cmd)
        self.publish_status(st, [], feasible=True, active=f"safe-{self.watch.p.safe_mode}")
        self.out_seq += 1  # after the status: command and status of one answer share a seq

    def check_observer(self, st: PlantState, est: EsoEstimate) -> None:
        """Latch the fallback law once an innovation |x_j - xh_j| exceeds its limit.

        A diverging observer feeds the law a garbage disturbance estimate; FLC keeps the
        model compensation and drops the estimate. The switch is latched (a restart clears
        it) and raised on /diagnostics at ERROR at once and with every later report.
        """
        beyond = self.innovation_beyond_limit(st, est)
        if beyond is not None:
            self.degraded = f"observer diverging: {beyond} at sample {st.seq}; fallback law FLC"
            self.get_logger().error(self.degraded)
            self.publish_diagnostics(st, self.margins(st), None)

    def innovation_beyond_limit(self, st: PlantState, est: EsoEstimate) -> str | None:
        """The first innovation |x_j - xh_j| beyond ``eso.innovation_limit``, as text, or None."""
        for j, k in self.innovation_pairs:
            innovation = abs(st.x[j] - est.q[k])
            if innovation > self.innovation_limit[j]:
                return f"|x{j + 1} - xh{j + 1}| = {innovation:.6g} > {self.innovation_limit[j]:.6g}"
        return None

    def margins(self, st: PlantState) -> list[float]:
        """Constraint margins k_ci - |x_i| of a sample (negative: violated)."""
        return [kc - abs(v) for kc, v in zip(self.k_c, st.x, strict=True)]

    def on_stop(self, msg: String) -> None:
        """Report the supervisor's stop; the law stops acting with it."""
        if self.failed is None:
            st = self.state
            if st is None:
                self.failed = msg.data
                self.get_logger().error(msg.data)
            else:
                self.fail(st, msg.data, z=[])

    def sources_trusted(self, st: PlantState) -> bool:
        """Refuse to act while an input topic has an unexpected number of publishers.

        SROS2 is not available in these wheels, so nothing authenticates a publisher; a
        second publisher on the state or estimate topic is a forged (or stray) source,
        and a command computed from either stream could follow it.
        """
        counts = {common.TOPIC_STATE: self.state_sub.get_publisher_count(),
                  common.TOPIC_ESTIMATE: self.est_sub.get_publisher_count()}
        bad = {t: c for t, c in counts.items() if c != self.expected_publishers}
        if not bad:
            if self.isolation:
                self.get_logger().warning(f"publishers back to {self.expected_publishers} per input; acting again")
                self.isolation = ""
            return True
        text = ", ".join(f"{t} has {c} publishers" for t, c in bad.items())
        reason = f"not acting: {text} (expected {self.expected_publishers}): forged or stray source"
        if reason != self.isolation:
            self.get_logger().error(reason)
        self.isolation = reason
        self.withheld += 1
        # forget what arrived since the last sample acted on: the true source re-sends it
        self.state_gate.restore(self.trusted_snapshot[0])
        self.est_gate.restore(self.trusted_snapshot[1])
        self.state = self.estimate = None
        margins = self.margins(st)
        self.publish_diagnostics(st, margins, reason)
        return False

    def fail(self, st: PlantState, why: str, z: list[float]) -> None:
        self.failed = why
        self.get_logger().error(why)
        self.publish_status(st, z, feasible=False)
        self.publish_diagnostics(st, self.margins(st), why)

    def publish_status(self, st: PlantState, z: list[float], feasible: bool, active: str = "") -> None:
        margins = self.margins(st)
        msg = ConstraintStatus()
        msg.header.stamp = st.header.stamp
        msg.seq = self.out_seq
        msg.state_seq = st.seq
        msg.controller = active or ("flc (fallback)" if self.degraded else self.law)
        msg.z = z
        barriers = self.ctrl.barriers
        msg.barrier = list(barriers) if barriers is not None else []
        b = self.ctrl.b
        inside = barriers is not None and len(z) == len(barriers) and all(
            abs(zi) < Li for zi, Li in zip(z, barriers, strict=True))
        # the fallback law has no barrier: its z may lie outside L, where the BLF is undefined
        msg.blf = blf_value(b, barriers, z) if feasible and inside and b is not None and barriers is not None else 0.0
        msg.violation = any(m < 0.0 for m in margins)
        msg.feasible = feasible and not msg.violation
        msg.failure = "" if feasible else (self.failed or "law failed")
        self.status_pub.publish(msg)
        if not active and (not feasible or msg.violation or st.seq % self.diag_every == 0):
            self.publish_diagnostics(st, margins, None if feasible else self.failed)

    def publish_diagnostics(self, st: PlantState, margins: list[float], failure: str | None) -> None:
        worst = min(m / k for m, k in zip(margins, self.k_c, strict=True))
        failure = failure or (self.watch.reason if self.watch is not None else "") or self.degraded or None
        if failure is not None or worst < 0.0:
            level, text = DiagnosticStatus.ERROR, failure or f"constraint violated (margin {worst:.3g} k_c)"
        elif worst < self.warn_margin:
            level, text = DiagnosticStatus.WARN, f"within {worst:.3g} k_c of a constraint"
        else:
            level, text = DiagnosticStatus.OK, "inside every constraint"
        status = DiagnosticStatus(level=level, name="sccdc/controller", message=text, hardware_id="sccdc")
        status.values = [KeyValue(key=f"margin_x{i + 1}", value=f"{m:.6g}") for i, m in enumerate(margins)]
        status.values += [KeyValue(key="law", value=self.law), KeyValue(key="sample", value=str(st.seq)),
                          KeyValue(key="withheld_untrusted_source", value=str(self.withheld))]
        if self.watch is not None:
            status.values += [KeyValue(key="watchdog_mode", value=self.watch.mode.value),
                              KeyValue(key="safe_mode_episodes", value=str(len(self.watch.episodes)))]
        for prefix, gate in (("state", self.state_gate), ("estimate", self.est_gate)):
            status.values += [KeyValue(key=f"{prefix}_{k}", value=str(v)) for k, v in gate.counters.as_dict().items()]
        if level == DiagnosticStatus.OK and (self.state_gate.counters.rejected_total
                                             or self.est_gate.counters.rejected_total):
            status.level, status.message = common.gate_level(self.state_gate, self.est_gate)
        arr = DiagnosticArray()
        arr.header.stamp = st.header.stamp
        arr.status = [status]
        self.diag_pub.publish(arr)


def main(args: list[str] | None = None) -> int:
    return common.run(ControllerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
