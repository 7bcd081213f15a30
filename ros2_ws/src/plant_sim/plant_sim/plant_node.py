"""Plant simulator node: the configured plant, stepped by the core's sampled plant.

Lockstep (``timing.mode: lockstep``, the default): publishes sample ``k`` (``clock`` and
``plant/state``), waits for the command computed from it, applies it through the actuator
with zero-order hold over one ``dt_s`` and publishes sample ``k+1``. The run is
deterministic and as fast as the middleware allows. If no command arrives within
``lockstep.retry_s`` the current sample is sent again (same sequence number; downstream
nodes answer repeats from their cache), which covers discovery races at start-up.

Real time (``timing.mode: realtime``): sample 0 is offered every half watchdog deadline
until the first command answers it (the plant does not run open-loop while the nodes
discover each other); from then on a wall-clock timer of period ``dt_s`` integrates with
the latest command held and publishes every sample, as a sampled real plant would. The bag's time
base is then the system clock: every stamp is wall time, and no ``clock`` is published.

Commands are trusted only while ``controller/command`` has exactly the expected number of
publishers (``sources.expected_publishers``); meanwhile the plant applies the safe command of
``watchdog.safe_mode`` (hold the last trusted command, or zero) and reports ERROR. A stop
on ``supervisor/stop`` is honoured only with ``supervisor.enabled`` and from exactly one
publisher; any other stop is reported at ERROR and ignored.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from sccdc_controller.core.gate import InputGate, Verdict, stop_verdict
from sccdc_controller.core.metrics import QuantileSketch
from sccdc_controller.core.plant import build_plant_runtime, sampled_plant
from sccdc_controller.nodes import common, topics
from sccdc_controller.nodes.joints import CommandSource, JointPublisher
from sccdc_msgs.msg import PlantState


class PlantSimNode(common.StackNode):
    """ROS adapter around :class:`sccdc_controller.core.plant.SampledPlant`."""

    ROLE = "plant"

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("plant_sim", **kwargs)
        cfg = self.cfg
        files = common.params_files(sys.argv)
        # a relative plant.mjcf is relative to the params file, as offline
        self.plant = sampled_plant(cfg, build_plant_runtime(cfg),
                                   mjcf_dir=Path(files[0]).resolve().parent if files else None)
        self.dt_s = cfg.dt_s
        self.last_k = cfg.steps
        self.command_source = CommandSource(cfg)
        self.cmd_gate = InputGate(self.command_source.topic, {"u": (1,)}, cfg.input_gate.max_abs)
        self.started = False
        self.done = False
        #: real time: a sample's diagnostics, published once its command is in (:meth:`publish_sample`)
        self.diagnostics_due: common.StampLike | None = None
        self.last_progress_wall = time.monotonic()
        self.realtime = cfg.timing.mode == "realtime"
        self.safe_zero = cfg.watchdog.safe_mode == "zero"
        self.last_trusted_u = 0.0
        self.untrusted_commands = 0
        self.stops: list[str] = []
        self.state_pub = self.loop_publisher(PlantState, topics.STATE, common.watched_qos(cfg))
        self.clock_pub = self.loop_publisher(Clock, topics.CLOCK, common.stream_qos(cfg))
        self.diag_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, common.stream_qos(cfg))
        supervisor = 1 if cfg.supervisor.enabled and not self.realtime else 0
        # the stack's readers of the state: the ESO and the controller, or the ESO alone where it
        # hands each sample to the controller in their shared process (compose.handoff)
        readers = 1 if cfg.params["compose.handoff"] else 2
        self.joints: JointPublisher | None = None
        if cfg.interface.state == "joint_state":
            # the stack reads joint_states; plant/state stays the truth for evaluation (recorder, supervisor)
            self.joints = JointPublisher(self, cfg, self.plant)
            expected = [common.Readers(self.joints.pub, readers), common.Readers(self.state_pub, supervisor),
                        common.Readers(self.diag_pub, 0)]
        else:
            # clock and diagnostics: the recorder
            expected = [common.Readers(self.state_pub, readers + supervisor), common.Readers(self.diag_pub, 0)]
        if not self.realtime:
            expected.append(common.Readers(self.clock_pub, 0))
        self.stop_sub = self.create_subscription(String, topics.STOP, self.on_stop, common.STOP_QOS)
        # the first sample waits for the supervisor's stop to have reached us (common.MatchGate)
        stop_publishers = 1 if cfg.supervisor.enabled else 0
        self.match = common.MatchGate(self, cfg, expected, recorder_ready=True,
                                      inputs=[(self.stop_sub, stop_publishers)])
        self.cmd_sub: Any
        if self.tap is not None and self.tap.by_call(topics.COMMAND, cfg):
            # handed each command by the controller beside us (common.Tap), taken once its
            # call has returned: the command publishes the next sample, which would recurse
            self.tap.add_reader(topics.COMMAND, common.CallSoon(self, self.on_command_handed))
            self.cmd_sub = common.GraphWatch(self, topics.COMMAND)
        else:
            callback = self.on_command_rt if self.realtime else self.on_command
            self.cmd_sub = self.create_subscription(self.command_source.msg_type, self.command_source.topic,
                                                    callback, common.STACK_QOS, raw=self.command_source.raw)
        self.sources = common.SourceGate(self, cfg, {"command": self.cmd_sub})
        self.trusted_snapshot = self.cmd_gate.snapshot()
        if self.realtime:
            self.u_latest = 0.0
            self.latency_ms = QuantileSketch()
            self.jitter_ms = QuantileSketch()
            self.late = 0
            self.commands_seen = 0
            self.last_tick_ns: int | None = None
            self.last_cmd_wall = time.monotonic()
            self.timed_out = False
            self.cmd_timeout_s = cfg.watchdog.deadline_s
            self.offer: common.StateOut | None = None
            self.offer_every = max(1, int(cfg.watchdog.deadline_periods // 2))
            self.ticks_unanswered = 0
            self.timer = self.create_timer(self.dt_s, self.on_realtime_tick)
        else:
            self.retry_s = cfg.lockstep.retry_s
            self.timer = self.create_timer(0.01, self.on_lockstep_timer)
        self.get_logger().info(f"plant n = {cfg.n}, dt = {self.dt_s:g} s, {self.last_k} steps, mode "
                               f"{cfg.timing.mode}, actuator u_max {cfg.plant.u_max}, du_max {cfg.plant.du_max}")

    # -- samples ------------------------------------------------------------------------
    def stamp_now(self, t_s: float) -> common.Stamp:
        """One time base per run: sim time in lockstep, the wall clock in real time."""
        return common.stamp_of_ns(self.clock_ns()) if self.realtime else common.stamp(t_s)

    def publish_sample(self) -> common.StateOut:
        p = self.plant
        k = p.k
        t = k * self.dt_s
        # real time: stamped with the wall clock when sampled, as a hardware driver does, so
        # the controller's watchdog can tell a late sample from a fresh one
        st = self.stamp_now(t)
        msg = common.StateOut(st, k, tuple(p.x), tuple(p.x_true) if p.noise.active else (), tuple(p.disturbance()),
                              float(p.u_applied))
        self.state_pub.publish(msg)
        if self.joints is not None:
            self.joints.publish(st)
        if not self.realtime:
            # after the sample, which the loop waits for: a publish costs each reader a send, and
            # topics carry no order between them (nothing here runs on sim time)
            self.clock_pub.publish(common.ClockOut(st))
        self.publish_due_diagnostics()  # no command answered that sample within its period: not held any longer
        if k % self.cfg.diagnostics.every == 0:
            if self.realtime and self.started:
                # after this sample's command (on_command_rt): built here, between the sample and
                # its command, they held the command's callback 0.2 ms every diagnostics period,
                # which made the 1 % of samples behind the latency p99 (bench/trace_rt.py, recurring)
                self.diagnostics_due = st
            else:
                self.publish_diagnostics(st)
        return msg

    def publish_due_diagnostics(self) -> None:
        """Publish the diagnostics held for their sample's command (real time), if any."""
        due, self.diagnostics_due = self.diagnostics_due, None
        if due is not None:
            self.publish_diagnostics(due)

    def publish_diagnostics(self, st: common.StampLike) -> None:
        level, text = common.gate_level(self.cmd_gate)
        if self.sources.reason:
            level, text = DiagnosticStatus.ERROR, self.sources.reason + "; applying the safe command"
        values: dict[str, float] = {**common.gate_values(command=self.cmd_gate), "sample": self.plant.k,
                  "untrusted_commands": self.untrusted_commands, "stops": len(self.stops)}
        if self.realtime:
            values.update(self.realtime_stats())
        self.diag_pub.publish(common.diagnostic("plant_sim", level, text, values, st))

    def safe_u(self) -> float:
        return 0.0 if self.safe_zero else self.last_trusted_u

    def commands_trusted(self) -> bool:
        """Whether the command in hand may act; where not, ``self.sources.lagging`` tells a match under way."""
        if self.sources.trusted(time.monotonic(), ("command",)):
            return True
        if not self.sources.lagging:
            self.untrusted_commands += 1
        self.cmd_gate.restore(self.trusted_snapshot)
        return False

    def on_stop(self, msg: String) -> None:
        verdict = stop_verdict(self.cfg.supervisor.enabled, self.stop_sub.get_publisher_count())
        text = f"{msg.data[:500]} ({verdict})"
        if text in self.stops:
            return
        self.stops.append(text)
        if verdict == "honoured":
            if not self.done:
                self.done = True
                self.get_logger().error(f"stopped at sample {self.plant.k} by {msg.data[:500]}")
        else:
            self.get_logger().error(f"stop on supervisor/stop {verdict}: {msg.data[:500]!r}")
        self.publish_diagnostics(self.stamp_now(self.plant.t_s))

    # -- lockstep -----------------------------------------------------------------------
    def on_lockstep_timer(self) -> None:
        now = time.monotonic()
        if not self.started:
            if self.match.check():
                self.started = True
                self.last_progress_wall = now
                self.publish_sample()
            return
        if not self.done and now - self.last_progress_wall > self.retry_s:
            self.get_logger().warning(f"no command for sample {self.plant.k} within {self.retry_s:g} s; re-sending")
            self.last_progress_wall = now
            self.publish_sample()

    def read_command(self, msg: Any) -> tuple[int, int, int, float] | None:
        """``(seq, state_seq, stamp_ns, u)`` of a command of either interface; None if unreadable."""
        try:
            return self.command_source.read(msg, self.plant.k)
        except ValueError as exc:
            self.cmd_gate.reject("length", str(exc))
            self.get_logger().error(f"rejected {self.cmd_gate.last_reason}", throttle_duration_sec=1.0)
            return None

    def on_command(self, msg: Any) -> None:
        if self.done or not self.started:
            return
        cmd = self.read_command(msg)
        if cmd is not None:
            self.take_command(*cmd)

    def on_command_handed(self, cmd: common.CommandOut) -> None:
        """A command handed over by the controller beside us (common.Tap): its fields, not its bytes read again."""
        if self.done or not self.started:
            return
        self.take_command(cmd.seq, cmd.state_seq, common.stamp_ns(cmd), cmd.u)

    def take_command(self, seq: int, state_seq: int, stamp_ns: int, u: float) -> None:
        """A lockstep command read: gated, then the plant steps on it."""
        if not self.commands_trusted():
            # a second command source: advance on the safe command, never on either stream; a
            # command that beat its reader's match waits for the answer to the re-sent sample
            if state_seq == self.plant.k and not self.sources.lagging:
                self.step(self.safe_u())
            return
        verdict = self.cmd_gate.check(seq, stamp_ns, {"u": (u,)})
        if verdict is Verdict.REJECT:
            self.get_logger().error(f"rejected {self.cmd_gate.last_reason}", throttle_duration_sec=1.0)
            return
        if verdict is Verdict.REPEAT or state_seq != self.plant.k:
            return  # an answer to a repeated sample, already applied
        self.trusted_snapshot = self.cmd_gate.snapshot()
        self.last_trusted_u = u
        self.step(u)

    def step(self, u: float) -> None:
        if self.plant.k >= self.last_k:
            self.done = True
            self.get_logger().info(f"run complete: {self.plant.k} steps, t = {self.plant.t_s:g} s")
            return
        self.plant.advance(u)
        self.last_progress_wall = time.monotonic()
        self.publish_sample()

    # -- real time ----------------------------------------------------------------------
    def on_command_rt(self, msg: Any) -> None:
        cmd = self.read_command(msg)
        if cmd is None or not self.commands_trusted():
            return
        seq, state_seq, stamp_ns, u = cmd
        if self.cmd_gate.check(seq, stamp_ns, {"u": (u,)}) is not Verdict.NEW:
            return
        self.trusted_snapshot = self.cmd_gate.snapshot()
        if self.started:
            self.commands_seen += 1
            if not self.command_source.float64:
                # sample-to-command latency on the plant's own clock (the stamp is its own)
                self.latency_ms.add((self.clock_ns() - stamp_ns) / 1e6)
                self.late += state_seq < self.plant.k  # after the next sample was taken: a period late
        self.u_latest = self.last_trusted_u = u
        self.started = True
        self.last_cmd_wall = time.monotonic()
        if self.timed_out:
            self.timed_out = False
            self.get_logger().warning(f"commands back at sample {self.plant.k}")
        if state_seq == self.plant.k:
            # the answer to the held sample; a late answer to the one before it leaves them held
            # for their own command (or the next sample), as its sample's command is what they follow
            self.publish_due_diagnostics()

    def actuator_input(self) -> float:
        """The latest command, or the safe one (untrusted source, or a drive's command timeout).

        The controller's safe mode cannot reach the plant over a cut link, so with
        ``watchdog.safe_mode: zero`` the actuator side applies it itself after the same
        deadline; with ``hold`` it keeps the last command, which is what hold means.
        """
        if not self.sources.trusted(time.monotonic()):
            self.untrusted_commands += 1
            return self.safe_u()
        if self.safe_zero and time.monotonic() - self.last_cmd_wall > self.cmd_timeout_s:
            if not self.timed_out:
                self.timed_out = True
                self.get_logger().error(f"no command for {1e3 * self.cmd_timeout_s:.3g} ms at sample "
                                        f"{self.plant.k}: actuator timeout, u = 0")
            return 0.0
        return self.u_latest

    def on_realtime_tick(self) -> None:
        if self.done:
            return
        if not self.started:
            # the loop is not closed yet: offer sample 0 until a command answers it, so the
            # plant does not run open-loop while the nodes still discover each other (3 s
            # here at times); every half deadline, so the watchdog's deadline holds, and the
            # same message each time, so the receivers see a repeat, not a second sample 0.
            # Not every period: the offers that queue while the control process starts
            # (about 40 seen at 1 kHz, each a callback) delayed samples 1-10 by up to 10 ms
            if self.match.check():
                if self.offer is None:
                    self.offer = self.publish_sample()
                elif self.ticks_unanswered % self.offer_every == 0:
                    self.state_pub.publish(self.offer)
                self.ticks_unanswered += 1
            return
        self.plant.advance(self.actuator_input())
        msg = self.publish_sample()
        now = common.stamp_ns(msg)
        if self.last_tick_ns is not None:
            self.jitter_ms.add(abs((now - self.last_tick_ns) / 1e6 - 1e3 * self.dt_s))
        self.last_tick_ns = now
        if self.plant.k >= self.last_k:
            self.done = True
            self.diagnostics_due = None  # the run's last diagnostics follow, of this sample
            self.publish_diagnostics(msg.header.stamp)
            s = self.realtime_stats()
            self.get_logger().info(
                f"run complete: {self.plant.k} steps; latency p50 {s['latency_p50_ms']:.3f} ms, p99 "
                f"{s['latency_p99_ms']:.3f} ms over {s['commands']} commands; {s['late']} commands late")

    def realtime_stats(self) -> dict[str, float]:
        return {"cycles": self.plant.k, "commands": self.commands_seen, "late": self.late,
                "latency_p50_ms": self.latency_ms.quantile(0.5), "latency_p99_ms": self.latency_ms.quantile(0.99),
                "latency_max_ms": self.latency_ms.max, "jitter_p50_ms": self.jitter_ms.quantile(0.5),
                "jitter_p99_ms": self.jitter_ms.quantile(0.99), "jitter_max_ms": self.jitter_ms.max}

    def close(self) -> None:
        if self.untrusted_commands or self.stops:
            self.get_logger().error(f"plant: {self.untrusted_commands} commands from untrusted sources replaced by "
                                    f"the safe command; stops seen: {self.stops}")

    def exit_code(self) -> int:
        return 1 if self.untrusted_commands or any("ignored" in s for s in self.stops) else 0


def main(args: list[str] | None = None) -> int:
    return common.run(PlantSimNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
