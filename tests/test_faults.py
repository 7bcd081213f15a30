"""Fault injection on a running real-time loop: the watchdog's response.

Example 2 runs in real time (plant, ESO and controller as three processes). Faults:

* ``drop k %`` / ``delay d periods``: a relay in this process sits between the plant and
  its two consumers (their ``/plant/state`` is remapped to ``/fault/state``, the standard
  ``--ros-args -r``) and drops or holds back state samples;
* ``sigstop`` / ``kill``: the plant process is frozen (SIGSTOP, later SIGCONT) or killed;
  here the loop is wired directly, so the deadline and liveliness QoS see the plant itself.

This process also watches the plant's true state, the controller's status (its
``controller`` field names the active law or ``safe-hold``) and ``/diagnostics``, and
prints per case: detection latency (the ERROR on /diagnostics), time to safe mode (the
first safe command's status), safe-mode episodes, the worst ``|x_i|/k_ci`` during the
fault and after it, and the recovery time. Only some cases run in ``.ci/run``; the rest
are marked slow (``bin/test -m slow``, and ``bin/sccdc-reliability`` runs them all).
"""

from __future__ import annotations

import math
import os
import random
import signal
import time
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from conftest import EXAMPLES

rclpy = pytest.importorskip("rclpy", reason="ROS 2 wheels not importable (run through bin/test)")

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from rclpy.node import Node  # noqa: E402

from sccdc_controller import runner  # noqa: E402
from sccdc_controller.core import config as cfgmod  # noqa: E402
from sccdc_controller.nodes import common  # noqa: E402
from sccdc_msgs.msg import ConstraintStatus, ControlCommand, PlantState  # noqa: E402

# 200 Hz: four Python processes share the 2 cores here; at 500 Hz their scheduling jitter
# alone made samples older than the 3-period age limit now and then (false trips)
DT_S = 5e-3
NOMINAL_S = 0.5
FAULT_S = 1.0
AFTER_S = 1.5
# watchdog limits tighter than the defaults (10 and 10 periods), so that delays of a few
# periods trip; the plant starts on the reference (x2 = x1d'(0) = pi/2), so faults hit a
# loop in steady tracking, not Example 2's start-up transient (|u| 14 instead of 1)
SETS = ["timing.mode=realtime", f"dt_s={DT_S}", "duration_s=600.0",
        "watchdog.deadline_periods=5.0", "watchdog.max_age_periods=4.0", "plant.x0=[0.0,1.5708,0.0]"]
REMAP = ["-r", "/plant/state:=/fault/state"]


@dataclass
class Probe:
    """What this process saw, by monotonic arrival time."""

    truth: list[tuple[float, tuple[float, ...]]] = field(default_factory=list)
    status: list[tuple[float, str]] = field(default_factory=list)
    errors: list[tuple[float, str]] = field(default_factory=list)
    commands: list[tuple[float, float]] = field(default_factory=list)
    forwarded: list[float] = field(default_factory=list)
    dropped: int = 0


class FaultNode(Node):
    """Relay with faults (drop, delay) on the state stream, and the probe of the loop."""

    def __init__(self, cfg: cfgmod.Config, relay: bool) -> None:
        super().__init__("fault_probe")
        self.seen = Probe()
        self.drop_fraction = 0.0
        self.delay_s = 0.0
        self.rng = random.Random(5)  # fixed: a rerun drops the same pattern
        self.queue: deque[tuple[float, PlantState]] = deque()
        self.relay = self.create_publisher(PlantState, "/fault/state", common.watched_qos(cfg)) if relay else None
        self.create_subscription(PlantState, "/plant/state", self.on_truth, common.STACK_QOS)
        self.create_subscription(ConstraintStatus, "/controller/status",
                                 lambda m: self.seen.status.append((time.monotonic(), m.controller)),
                                 common.STACK_QOS)
        self.create_subscription(ControlCommand, "/controller/command",
                                 lambda m: self.seen.commands.append((time.monotonic(), m.u)), common.STACK_QOS)
        self.create_subscription(DiagnosticArray, "/diagnostics", self.on_diag, common.STACK_QOS)
        self.delay_timer: Any = None

    def set_delay(self, periods: float) -> None:
        """Hold every state sample back by ``periods`` (resolution DT_S / 4)."""
        self.delay_s = periods * DT_S
        if periods and self.delay_timer is None:
            self.delay_timer = self.create_timer(DT_S / 4, self.flush)

    def on_truth(self, msg: PlantState) -> None:
        now = time.monotonic()
        self.seen.truth.append((now, tuple(msg.x)))
        if self.relay is None:
            return
        if self.drop_fraction and self.rng.random() < self.drop_fraction:
            self.seen.dropped += 1
            return
        self.queue.append((now + self.delay_s, msg))
        self.flush()

    def flush(self) -> None:
        assert self.relay is not None
        now = time.monotonic()
        while self.queue and self.queue[0][0] <= now:
            self.relay.publish(self.queue.popleft()[1])
            self.seen.forwarded.append(now)

    def on_diag(self, msg: DiagnosticArray) -> None:
        for s in msg.status:
            if s.name == "sccdc/controller" and s.level == DiagnosticStatus.ERROR:
                self.seen.errors.append((time.monotonic(), s.message))


@pytest.fixture
def ros() -> Iterator[None]:
    rclpy.init()
    yield
    rclpy.try_shutdown()


def _last_safe(status: list[tuple[float, str]]) -> float:
    """When the last safe-mode status was seen (-inf if none)."""
    return max((t for t, c in status if c.startswith("safe")), default=-math.inf)


def _spin(executor: Any, seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.002)


def _start(cfg: cfgmod.Config, relay: bool, node: FaultNode, executor: Any) -> tuple[runner.ProcessGroup, runner.Proc]:
    """ESO and controller first, then the plant (which offers sample 0 until the loop answers)."""
    config = str(EXAMPLES / "example2.yaml")
    loop = runner.ProcessGroup(quiet=True)
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    extra = {"lockstep.recorder": "false"}
    for name in ("eso", "controller"):
        argv = [str(runner.executable(*runner.EXECUTABLES[name])), *runner.ros_args(config, SETS, extra),
                *(REMAP if relay else [])]
        loop.start(name, argv, env)
    if relay:
        assert node.relay is not None
        deadline = time.monotonic() + 20.0
        while node.relay.get_subscription_count() < 2:
            assert time.monotonic() < deadline, f"ESO and controller never subscribed:\n{loop.tails()}"
            _spin(executor, 0.05)
    # with the relay the plant's own subscriber is the relay alone: do not wait for two
    plant_extra = {**extra, "lockstep.wait": "false" if relay else "true"}
    plant = loop.start("plant", [str(runner.executable(*runner.EXECUTABLES["plant"])),
                                  *runner.ros_args(config, SETS, plant_extra)], env)
    return loop, plant


@dataclass
class Outcome:
    kind: str
    level: float
    t_fault: float
    t_end: float | None
    seen: Probe
    k_c: tuple[float, ...]
    safe_mode: str

    def safe_times(self) -> list[float]:
        return [t for t, c in self.seen.status if c.startswith("safe")]

    def worst(self, lo: float, hi: float) -> float:
        """Largest ``|x_i|/k_ci`` of the true samples in ``[lo, hi]``, and of the last before ``lo``
        (the state the plant holds when it is frozen or dead)."""
        before = [x for t, x in self.seen.truth if t < lo][-1:]
        inside = [x for t, x in self.seen.truth if lo <= t <= hi]
        assert before or inside, "no true plant state seen around the fault"
        return max(max(abs(v) / k for v, k in zip(x, self.k_c, strict=True)) for x in before + inside)

    def episodes(self, lo: float, hi: float) -> int:
        """Safe-mode episodes that began in ``[lo, hi)``."""
        count, prev = 0, False
        for t, c in self.seen.status:
            safe = c.startswith("safe")
            count += safe and not prev and lo <= t < hi
            prev = safe
        return count

    def reference(self, first_safe: float) -> float:
        """When the fault that tripped began: the kill, or the last sample before the gap."""
        if self.kind in ("drop",):
            before = [t for t in self.seen.forwarded if t < first_safe]
            return max(before) if before else self.t_fault
        return self.t_fault


def _run_case(kind: str, level: float) -> Outcome:
    cfg = cfgmod.load(EXAMPLES / "example2.yaml", SETS)
    relay = kind in ("drop", "delay")
    node = FaultNode(cfg, relay)
    executor = common.make_executor("events")
    executor.add_node(node)
    loop, plant = _start(cfg, relay, node, executor)
    try:
        deadline = time.monotonic() + 30.0
        while sum(c == "sccdc" for _, c in node.seen.status) < 100 or len(node.seen.truth) < 100:
            assert time.monotonic() < deadline, (f"the loop never ran ({len(node.seen.status)} statuses, "
                                                 f"{len(node.seen.truth)} true states seen):\n{loop.tails()}")
            _spin(executor, 0.05)
        # the fault hits a loop that has run nominal for NOMINAL_S: a start-up trip (four Python
        # processes on two cores; a 25 ms gap in the first samples, 3-4 of 9 cases at 00:29 UTC on
        # 2026-12-24, either publisher count) is reported, and its recovery waited for, up to 10 s
        settle = time.monotonic() + 10.0
        _spin(executor, NOMINAL_S)
        while (not node.seen.status or node.seen.status[-1][1] != "sccdc"
               or node.seen.status[-1][0] - _last_safe(node.seen.status) < NOMINAL_S) and time.monotonic() < settle:
            _spin(executor, 0.05)
        t_fault = time.monotonic()
        if kind == "drop":
            node.drop_fraction = level / 100.0
        elif kind == "delay":
            node.set_delay(level)
        elif kind == "sigstop":
            os.kill(plant.popen.pid, signal.SIGSTOP)
        elif kind == "kill":
            os.kill(plant.popen.pid, signal.SIGKILL)
        _spin(executor, FAULT_S)
        t_end: float | None = time.monotonic()
        node.drop_fraction = 0.0
        node.set_delay(0.0)
        if kind == "sigstop":
            os.kill(plant.popen.pid, signal.SIGCONT)
        if kind == "kill":
            t_end = None
        _spin(executor, AFTER_S)
    finally:
        loop.stop()
        if os.environ.get("FAULT_DEBUG"):
            print("\n".join(loop.log))
        executor.remove_node(node)
        node.destroy_node()
    return Outcome(kind, level, t_fault, t_end, node.seen, tuple(float(v) for v in cfg.plant.k_c),
                   cfg.watchdog.safe_mode)


CASES = [
    pytest.param("drop", 1, marks=pytest.mark.slow),
    pytest.param("drop", 5, marks=pytest.mark.slow),
    pytest.param("drop", 20),
    pytest.param("drop", 50, marks=pytest.mark.slow),
    pytest.param("delay", 1, marks=pytest.mark.slow),
    pytest.param("delay", 2, marks=pytest.mark.slow),
    pytest.param("delay", 5),
    pytest.param("sigstop", 0),
    pytest.param("kill", 0, marks=pytest.mark.slow),
]


@pytest.mark.parametrize(("kind", "level"), CASES)
def test_watchdog_puts_the_loop_in_safe_mode_under_faults_and_recovers(
    kind: str, level: float, ros: None, tmp_path: Path, figure: Any) -> None:
    out = _run_case(kind, level)
    label = {"drop": f"drop {level:g} %", "delay": f"delay {level:g} periods"}.get(kind, kind)
    safe = out.safe_times()
    # a starved process (four Python processes share two cores) is stale data too: such
    # trips are reported, and the loop must have come back from them before the fault
    nominal_episodes = out.episodes(0.0, out.t_fault)
    before = [c for t, c in out.seen.status if t < out.t_fault]
    assert before and before[-1] == "sccdc", "still in safe mode when the fault began"
    nominal_worst = out.worst(out.t_fault - NOMINAL_S, out.t_fault)
    end = out.t_end if out.t_end is not None else out.t_fault + FAULT_S
    worst = out.worst(out.t_fault, end + AFTER_S)
    # a trip later than half the after-phase is scheduling jitter, not this fault (seen once
    # under a loaded CI run: none in a 20 % drop, one 1 s after it; max() below then had none)
    during = [t for t in safe if out.t_fault <= t <= end + 0.5 * AFTER_S]
    common_text = (f"worst |x_i|/k_ci {worst:.3f} (nominal {nominal_worst:.3f}), "
                   f"{nominal_episodes} safe-mode episodes before the fault (start-up included)")
    if not during:
        assert kind in ("drop", "delay"), f"{kind}: the watchdog never tripped"
        figure(f"fault_{label}", None,
               f"fault {label}: inputs never staler than the watchdog's limits, no safe mode; {common_text}; "
               f"{out.seen.dropped} samples dropped")
        assert worst < 1.0
        return
    first_safe = during[0]
    ref = out.reference(first_safe)
    errors = [t for t, m in out.seen.errors if t >= out.t_fault and "safe mode" in m]
    assert errors, "safe mode without an ERROR on /diagnostics"
    detection_ms = 1e3 * (errors[0] - ref)
    to_safe_ms = 1e3 * (first_safe - ref)
    if kind == "kill":
        after = [(t, c) for t, c in out.seen.status if t > safe[-1]]
        assert after == [], "the law acted again with the plant dead"
        sent = {u for t, u in out.seen.commands if t > first_safe}
        expected = {0.0} if out.safe_mode == "zero" else sent
        assert len(sent) == 1 and sent == expected, f"safe mode sent several commands: {sorted(sent)[:5]}"
        recovered = f"never (plant dead); safe command u = {sent.pop():.6g}"
    else:
        assert out.t_end is not None
        # the law acting again after the fault's last safe-mode status (a later, sporadic
        # trip from scheduling jitter does not undo that recovery)
        last_safe = max(t for t in safe if t <= out.t_end + 0.5 * AFTER_S)
        again = [t for t, c in out.seen.status if c == "sccdc" and t > last_safe]
        assert again, "the loop did not recover after the fault ended"
        back = again[0] - out.t_end
        recovered = (f"{1e3 * back:.0f} ms after the fault ended" if back > 0
                     else "within the fault (the stale spell was shorter)")
    figure(f"fault_{label}", detection_ms,
           f"fault {label}: detection {detection_ms:.1f} ms, safe mode {to_safe_ms:.1f} ms after the "
           f"fault began, {out.episodes(out.t_fault, math.inf)} safe-mode episodes, law acting again "
           f"{recovered}; {common_text}")
    assert worst < 1.0


def test_a_lagging_reader_loses_old_samples_in_real_time_and_never_fails_a_publish(ros: None) -> None:
    """A reliable keep-all writer blocks for up to 100 ms, then fails (``RCLError: cannot
    publish data``), once a slow reader's history (5 000 samples here) is full; real-time
    publishers keep the last ``realtime.queue_depth`` instead, so the reader loses samples,
    in order, and takes up the live stream again."""
    import threading

    from rclpy.executors import SingleThreadedExecutor

    cfg = cfgmod.load(EXAMPLES / "example2.yaml", ["timing.mode=realtime", "realtime.queue_depth=20"])
    node = Node("lagging_reader")
    pub = node.create_publisher(PlantState, "lag/state", common.stream_qos(cfg))
    got: list[int] = []

    def slow(msg: PlantState) -> None:
        got.append(msg.seq)
        time.sleep(2e-4)  # a reader starved of its CPU

    node.create_subscription(PlantState, "lag/state", slow, common.STACK_QOS)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    msg = PlantState(x=[0.0, 0.0, 0.0])
    burst = 8000  # far faster than the reader, and more than its history holds
    try:
        end = time.monotonic() + 10
        while pub.get_subscription_count() < 1 and time.monotonic() < end:
            time.sleep(0.01)
        for k in range(burst):
            msg.seq = k
            pub.publish(msg)
        k = burst
        end = time.monotonic() + 30
        while not (got and got[-1] >= burst) and time.monotonic() < end:  # then a live stream, 200 Hz
            msg.seq = k
            pub.publish(msg)
            k += 1
            time.sleep(0.005)
    finally:
        executor.shutdown()
        thread.join(timeout=5)
        node.destroy_node()
    assert got and got[-1] >= burst, got[-5:]  # the reader is back on the live stream
    assert got == sorted(set(got)), "reordered or doubled"
    assert len(got) < got[-1] + 1  # and some samples were lost to it, not held back from the writer
