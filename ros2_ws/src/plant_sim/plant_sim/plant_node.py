"""Plant simulator node: integrates the configured plant with the core's model and integrator.

Lockstep (``timing.mode: lockstep``, the default): publishes sample ``k`` (``/clock`` and
``plant/state``), waits for the command computed from it, applies it with zero-order hold
over one ``dt_s`` and publishes sample ``k+1``. The run is deterministic and as fast as the
middleware allows. If no command arrives within ``lockstep.retry_s`` the current sample is
sent again (same sequence number; downstream nodes answer repeats from their cache), which
covers discovery races at start-up.

Real time (``timing.mode: realtime``): sample 0 is offered every period until the first
command answers it (the plant does not run open-loop while the nodes discover each
other); from then on a wall-clock timer of period ``dt_s`` integrates with the latest
command held and publishes every sample, as a sampled real plant would. The state is
stamped with the wall clock at sampling (``/clock`` keeps the sim time) and offers the
watchdog's deadline and liveliness QoS (:func:`common.watched_qos`).
"""

from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticArray
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from sccdc_controller.core.gate import InputGate, Verdict
from sccdc_controller.core.simulate import build_plant_runtime
from sccdc_controller.core.watchdog import WatchdogParams
from sccdc_controller.nodes import common
from sccdc_controller.nodes.supervisor_node import STOP_QOS, TOPIC_STOP
from sccdc_msgs.msg import ControlCommand, PlantState


class PlantSimNode(common.ConfiguredNode):
    """ROS adapter around :class:`sccdc_controller.core.simulate.PlantRuntime`."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__("plant_sim", **kwargs)
        self.rt = build_plant_runtime(self.cfg)
        self.dt_s = self.cfg.dt_s
        self.last_k = round(self.cfg.duration_s / self.dt_s)
        self.k = 0
        self.x = self.rt.x0
        self.u_applied = 0.0
        self.cmd_gate = InputGate("controller/command", {"u": (1,)}, float(self.cfg["gate.max_abs"]))
        self.diag_every = max(1, round(float(self.cfg["diagnostics.period_s"]) / self.dt_s))
        self.started = False
        self.done = False
        self.last_progress_wall = time.monotonic()
        self.mode = str(self.cfg["timing.mode"])
        self.state_pub = self.create_publisher(PlantState, common.TOPIC_STATE, common.watched_qos(self.cfg))
        self.clock_pub = self.create_publisher(Clock, common.TOPIC_CLOCK, common.STACK_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, common.TOPIC_DIAGNOSTICS, common.STACK_QOS)

        # state: ESO and controller (and the supervisor); clock and diagnostics: the recorder
        watchers = 2 + (1 if self.cfg["lockstep.supervisor"] else 0)
        self.gate = common.PeerGate(self, self.cfg, [(self.state_pub, watchers, 1), (self.clock_pub, 0, 1),
                                                     (self.diag_pub, 0, 1)])
        if self.mode == "lockstep":
            self.create_subscription(ControlCommand, common.TOPIC_COMMAND, self.on_command, common.STACK_QOS)
            self.retry_s = float(self.cfg["lockstep.retry_s"])
            self.timer = self.create_timer(0.01, self.on_lockstep_timer)
        else:
            self.u_latest = 0.0
            self.latency_ns: list[int] = []
            self.late = 0
            self.last_cmd_wall = time.monotonic()
            self.timed_out = False
            self.safe_zero = str(self.cfg["watchdog.safe_mode"]) == "zero"
            self.cmd_timeout_s = WatchdogParams.from_config(self.cfg).deadline_s
            self.offer: PlantState | None = None
            self.last_msg: PlantState | None = None
            self.create_subscription(ControlCommand, common.TOPIC_COMMAND, self.on_command_rt,
                                     common.STACK_QOS)
            self.timer = self.create_timer(self.dt_s, self.on_realtime_tick)
        self.create_subscription(String, TOPIC_STOP, self.on_stop, STOP_QOS)
        self.get_logger().info(
            f"plant n = {self.cfg.n}, dt = {self.dt_s:g} s, {self.last_k} steps, mode {self.mode}"
        )

    def publish_sample(self) -> None:
        t = self.k * self.dt_s
        st = common.stamp(t)
        self.clock_pub.publish(Clock(clock=st))
        msg = PlantState()
        # real time: stamped with the wall clock when sampled, as a hardware driver does, so
        # the controller's watchdog can tell a late sample from a fresh one
        msg.header.stamp = st if self.mode == "lockstep" else self.get_clock().now().to_msg()
        msg.seq = self.k
        msg.x = list(self.x)
        msg.delta = list(self.rt.delta(t, self.x))
        msg.u_applied = self.u_applied
        self.state_pub.publish(msg)
        self.last_msg = msg
        if self.k % self.diag_every == 0:
            level, text = common.gate_level(self.cmd_gate)
            values = {**{f"command_{k}": v for k, v in self.cmd_gate.counters.as_dict().items()}, "sample": self.k}
            self.diag_pub.publish(common.diagnostic("plant_sim", level, text, values, st))

    def on_stop(self, msg: String) -> None:
        """The supervisor's latched stop: advance no further, hold the state."""
        if not self.done:
            self.done = True
            self.get_logger().error(f"stopped at sample {self.k} by {msg.data}")

    # -- lockstep -----------------------------------------------------------------------
    def on_lockstep_timer(self) -> None:
        now = time.monotonic()
        if not self.started:
            if self.gate.check():
                self.started = True
                self.last_progress_wall = now
                self.publish_sample()
            return
        if not self.done and now - self.last_progress_wall > self.retry_s:
            self.get_logger().warning(f"no command for sample {self.k} within {self.retry_s:g} s; re-sending")
            self.last_progress_wall = now
            self.publish_sample()

    def on_command(self, msg: ControlCommand) -> None:
        verdict = self.cmd_gate.check(msg.seq, common.stamp_ns(msg), {"u": (msg.u,)})
        if verdict is Verdict.REJECT:
            self.get_logger().error(f"rejected {self.cmd_gate.last_reason}", throttle_duration_sec=1.0)
            return
        if verdict is Verdict.REPEAT or msg.state_seq != self.k or self.done or not self.started:
            return  # an answer to a repeated sample, already applied
        u = msg.u
        if self.k >= self.last_k:
            self.done = True
            self.get_logger().info(f"run complete: {self.k} steps, t = {self.k * self.dt_s:g} s")
            return
        self.x = self.rt.step(self.k * self.dt_s, self.x, u)
        self.u_applied = u
        self.k += 1
        self.last_progress_wall = time.monotonic()
        self.publish_sample()

    # -- real time ----------------------------------------------------------------------
    def on_command_rt(self, msg: ControlCommand) -> None:
        if self.cmd_gate.check(msg.seq, common.stamp_ns(msg), {"u": (msg.u,)}) is Verdict.NEW:
            if self.started:
                # sample-to-command latency on the plant's own clock (the stamp is its own)
                self.latency_ns.append(self.get_clock().now().nanoseconds - common.stamp_ns(msg))
                self.late += msg.state_seq < self.k  # after the next sample was taken: a period late
            self.u_latest = msg.u
            self.started = True
            self.last_cmd_wall = time.monotonic()
            if self.timed_out:
                self.timed_out = False
                self.get_logger().warning(f"commands back at sample {self.k}")

    def actuator_input(self) -> float:
        """The latest command, or zero once commands stop coming (a drive's command timeout).

        The controller's safe mode cannot reach the plant over a cut link, so with
        ``watchdog.safe_mode: zero`` the actuator side applies it itself after the same
        deadline; with ``hold`` it keeps the last command, which is what hold means.
        """
        if self.safe_zero and time.monotonic() - self.last_cmd_wall > self.cmd_timeout_s:
            if not self.timed_out:
                self.timed_out = True
                self.get_logger().error(f"no command for {1e3 * self.cmd_timeout_s:.3g} ms at sample {self.k}: "
                                        "actuator timeout, u = 0")
            return 0.0
        return self.u_latest

    def on_realtime_tick(self) -> None:
        if self.done:
            return
        if not self.started:
            # the loop is not closed yet: offer sample 0 until a command answers it, so the
            # plant does not run open-loop while the nodes still discover each other (3 s
            # here at times); every period, so the watchdog's deadline holds, and the same
            # message each time, so the receivers see a repeat, not a second sample 0
            if self.gate.check():
                if self.offer is None:
                    self.publish_sample()
                    self.offer = self.last_msg
                else:
                    self.state_pub.publish(self.offer)
            return
        u = self.actuator_input()
        self.x = self.rt.step(self.k * self.dt_s, self.x, u)
        self.u_applied = u
        self.k += 1
        self.publish_sample()
        if self.k >= self.last_k:
            self.done = True
            lat = sorted(self.latency_ns)
            stats = (f"latency p50 {lat[len(lat) // 2] / 1e6:.3f} ms, p99 {lat[int(0.99 * (len(lat) - 1))] / 1e6:.3f} "
                     f"ms, max {lat[-1] / 1e6:.3f} ms over {len(lat)} commands" if lat else "no commands")
            self.get_logger().info(f"run complete: {self.k} steps; {stats}; {self.late} commands late")


def main(args: list[str] | None = None) -> int:
    return common.run(PlantSimNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
