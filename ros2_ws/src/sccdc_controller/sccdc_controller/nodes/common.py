"""What every node of the stack shares: parameters from the schema, QoS, gates, main().

Nodes declare every parameter of :data:`sccdc_controller.core.config.SCHEMA` with its
description, type, range and read-only flag, take the values from ``--params-file``, and
validate them with the same :func:`~sccdc_controller.core.config.validate` the offline
tools use. Runtime changes through the standard parameter services are validated in the
on-set callback (the schema, then the node's :meth:`StackNode.accept`) and applied in
the post-set callback (:meth:`StackNode.apply`), the split of the Jazzy demos.

Before rclpy reads a ``--params-file``, :func:`spin_nodes` reads it with the project's
strict YAML reader (size cap, alias-expansion budget, no duplicate keys): rcl's own
parser would take a duplicate key last-wins and expand an alias bomb.
"""

from __future__ import annotations

import collections
import contextlib
import gc
import math
import os
import signal
import sys
import threading
import time
import weakref
from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple, Protocol, TypeAlias, cast

import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.clock import ROSClock
from rclpy.duration import Duration
from rclpy.event_handler import EventHandler, QoSSubscriptionEventType, QoSSubscriptionMatchedInfo
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.logging import get_logger
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.subscription import Subscription
from rclpy.utilities import get_default_context, try_shutdown
from std_msgs.msg import Empty

from ..app import ExitWatch, internal_error
from ..core import config as cfgmod
from ..core.errors import EXIT_INPUT, EXIT_MARK, EXIT_SIGNAL_BASE, ConfigError, SccdcError
from ..core.gate import GateCounters, InputGate, SourceCheck
from ..pmqos import hold_cpu_latency
from . import cdr, topics

#: Every stack topic is reliable and, in lockstep, keeps all samples: a lockstep loop has one
#: sample in flight per topic, and the recorder must see every one (KEEP_LAST drops to a slow
#: subscriber in bursts on these wheels; KEEP_ALL did not). Real-time publishers keep the
#: last ``realtime.queue_depth`` instead (:func:`stream_qos`).
STACK_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_ALL,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
#: latched: the supervisor's stop, and the recorder's ready, stay valid for whoever subscribes later
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
STOP_QOS = LATCHED_QOS


def stream_qos(cfg: cfgmod.Config) -> QoSProfile:
    """QoS of a stack publisher that carries no watchdog policies (commands, statuses, diagnostics).

    Lockstep: STACK_QOS. Real time: KEEP_LAST ``realtime.queue_depth``. A reliable KEEP_ALL
    writer whose reader lags (a recorder starved on a shared CPU) blocks each publish for up
    to 100 ms and then fails it (Fast DDS, measured here): the loop would stall and the node
    end. KEEP_LAST drops that reader's oldest samples instead; the recorder's sequence audit
    counts what it lost. History is not matched between writer and reader, so subscribers
    keep STACK_QOS.
    """
    if cfg.timing.mode != "realtime":
        return STACK_QOS
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=cfg.params["realtime.queue_depth"],
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


def watched_qos(cfg: cfgmod.Config) -> QoSProfile:
    """QoS of plant/state and eso/estimate: :func:`stream_qos`, plus in real time the watchdog's.

    Deadline and liveliness are requested by the controller and must be offered by the
    publishers (DDS matches only when offered <= requested), so both sides use this
    profile; subscribers without these policies (recorder, supervisor) request infinity
    and match too. Lockstep has no wall-clock deadline: a slow loop is merely slow.
    """
    qos = stream_qos(cfg)
    if cfg.timing.mode != "realtime":
        return qos
    w = cfg.watchdog
    qos.deadline = Duration(nanoseconds=round(w.deadline_s * 1e9))
    qos.liveliness = LivelinessPolicy.AUTOMATIC
    qos.liveliness_lease_duration = Duration(nanoseconds=round(w.lease_s * 1e9))
    return qos


def input_qos(cfg: cfgmod.Config, watched: bool) -> QoSProfile:
    """QoS of the ESO's and the controller's input subscriptions.

    Lockstep: STACK_QOS (every sample, in order). Real time: :func:`watched_qos` (with
    ``watched``, the watchdog's policies) or :func:`stream_qos`, keeping the last
    ``realtime.input_depth``. A real-time loop acts on the newest sample: after a stall,
    working through the queued ones made each command a period late. (It did not stop the
    plant's repeated offers of sample 0 from queueing at start-up, about 40 at 1 kHz with
    depth 1: the plant offers less often now, and real time does not answer them again.)
    """
    if cfg.timing.mode != "realtime":
        return STACK_QOS
    qos = watched_qos(cfg) if watched else stream_qos(cfg)
    qos.depth = cfg.params["realtime.input_depth"]
    return qos


def recorder_qos(cfg: cfgmod.Config) -> QoSProfile:
    """QoS of the recorder's subscriptions: STACK_QOS in lockstep, best effort in real time.

    In real time a reliable recorder that fell behind (it is the stack's largest CPU user and
    runs at normal priority beside the SCHED_FIFO loop) had every loop publisher resend what
    it missed: after one 56 ms stall in 10^5 cycles the command took a period to reach the
    plant for seconds, and with ``realtime.queue_depth`` too small to repair from, the
    recorder lost 73 % of the run. Best effort costs a loop publisher one send per sample and
    nothing after; what the recorder loses is counted by its sequence audit.
    """
    if cfg.timing.mode != "realtime":
        return STACK_QOS
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=cfg.params["realtime.recorder_depth"],
                      reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)


_TYPES = {
    "double": Parameter.Type.DOUBLE,
    "integer": Parameter.Type.INTEGER,
    "string": Parameter.Type.STRING,
    "bool": Parameter.Type.BOOL,
    "double_array": Parameter.Type.DOUBLE_ARRAY,
    "string_array": Parameter.Type.STRING_ARRAY,
}
#: parameters rclpy itself may receive from a params file or the command line
_ROS_OWN = ("use_sim_time", "start_type_description_service")


def _in_schema_space(name: str) -> bool:
    """A parameter of ours, not one rclpy declares itself or a QoS override."""
    return not name.startswith((*_ROS_OWN, "qos_overrides."))


def _descriptor(decl: cfgmod.Param, name: str) -> ParameterDescriptor:
    desc = ParameterDescriptor(
        name=name,
        description=decl.description,
        read_only=decl.read_only,
        additional_constraints=f"valid: {decl.range_text()}"
        + (f", length {decl.length}" if decl.length is not None else ""),
    )
    finite = math.isfinite(decl.lo) and math.isfinite(decl.hi)
    if decl.kind == "double" and finite:
        desc.floating_point_range = [FloatingPointRange(from_value=float(decl.lo), to_value=float(decl.hi))]
    elif decl.kind == "integer" and finite:
        desc.integer_range = [IntegerRange(from_value=int(decl.lo), to_value=int(decl.hi))]
    return desc


def _plain(value: Any) -> Any:
    if isinstance(value, (list, tuple)) or hasattr(value, "tolist"):
        return list(value)
    return value


def declare_config(node: Node) -> cfgmod.Config:
    """Declare the schema on ``node`` and return the validated configuration.

    ``node`` must have been created with ``automatically_declare_parameters_from_overrides``
    (:class:`StackNode`): that is how it learns, through public API only, which names were
    given (the constants of an example, ``plant.constants.*``, exist only there). Raises
    :class:`ConfigError` naming the parameter on a missing, unknown, mistyped or
    out-of-range value.
    """
    given = {name: node.get_parameter(name).value for name in node.list_parameters([], 0).names
             if _in_schema_space(name)}
    for name in given:
        cfgmod.declaration(name)  # unknown names fail here, with a suggestion
    names = [p.name for p in cfgmod.SCHEMA] + sorted(
        n for n in given if n.startswith((cfgmod.CONSTANT_PREFIX, cfgmod.SWEEP_CONSTANT_PREFIX))
    )
    for name in names:
        decl = cfgmod.declaration(name)
        desc = _descriptor(decl, name)
        try:
            if name in given:
                # declared without type, range or description so far; declared again, rclpy
                # applies the given value once more, now checked against the descriptor
                node.undeclare_parameter(name)
                node.declare_parameter(name, _TYPES[decl.kind], desc)
            elif decl.default is None:
                # typed but unset: an optional parameter without a fixed default (a derived
                # one, such as eso.xhat0 = plant.x0, or one whose absence means "off")
                if decl.required:
                    raise ConfigError(f"missing required parameter {name!r} ({decl.description})")
                node.declare_parameter(name, _TYPES[decl.kind], desc)
            else:
                default = list(decl.default) if isinstance(decl.default, (list, tuple)) else decl.default
                if decl.kind == "double":
                    default = float(decl.default)
                node.declare_parameter(name, default, desc)
        except ParameterException as exc:
            value = given.get(name, decl.default)
            raise ConfigError(
                f"{name} = {value!r:.200}: expected {decl.kind} in {decl.range_text()} ({exc})"
            ) from None
    return cfgmod.make(current_values(node), f"node {node.get_name()}")


def current_values(node: Node) -> dict[str, Any]:
    """The node's declared schema parameters that are set, as a raw dict (for validation)."""
    # get_parameters raises on a declared but unset parameter; by prefix, rclpy returns the
    # Parameter objects (its annotation says values)
    params = cast(dict[str, Parameter], node.get_parameters_by_prefix(""))
    return {name: _plain(p.value) for name, p in params.items()
            if _in_schema_space(name) and p.type_ != Parameter.Type.NOT_SET}


def stamp_ns(msg: Any) -> int:
    """Nanoseconds of a message's ``header.stamp``."""
    st = msg.header.stamp
    return int(st.sec) * 1_000_000_000 + int(st.nanosec)


def ros_clock_ns(node: Node) -> Callable[[], int]:
    """A reader of ``node``'s ROS clock in ns: ``time.time_ns`` where that clock is the system clock.

    With ``use_sim_time`` false, rcl's ROS time is the system time (``CLOCK_REALTIME``),
    which ``time.time_ns`` reads too, for 0.1 µs a call against 6.2 for
    ``get_clock().now()``, which builds and checks a ``Time`` (on the project's VM). A real-time
    cycle reads the clock three times (the plant's stamp, the controller's watchdog, the plant's
    latency at the command), the first two on the way from the sample to its command. A stack node
    refuses ``use_sim_time`` at runtime (:meth:`StackNode._on_set`: it is not in the schema),
    so what is read here at construction holds for the node's life; with sim time, the clock itself.
    """
    clock = node.get_clock()
    if isinstance(clock, ROSClock) and not clock.ros_time_is_active:
        return time.time_ns
    return lambda: clock.now().nanoseconds


class Stamp:
    """A loop message's stamp: ``sec`` and ``nanosec``, as a ``builtin_interfaces/Time`` holds them.

    Without rosidl's checking constructor: one or two are built per sample on its way to
    its command (the plant's stamp, the state read from its bytes), and rosidl's ``Time``
    took 9.9 µs at the median and 31 at the p99 after 2 ms asleep with the CPUs polling,
    this 5.3 and 13 (``bench/wake_probe.py``, 2026-12-24). :func:`.cdr.encode` and :func:`stamp_ns` read
    either; :func:`ros_time` makes the rosidl one where a rosidl message needs it.
    """

    __slots__ = ("nanosec", "sec")

    def __init__(self, sec: int, nanosec: int) -> None:
        self.sec, self.nanosec = sec, nanosec

    def __repr__(self) -> str:
        return f"Stamp(sec={self.sec}, nanosec={self.nanosec})"


#: what a loop message's ``header.stamp`` is: ours, or rosidl's in a message rclpy built
StampLike: TypeAlias = Stamp | Time


def stamp_of_ns(ns: int) -> Stamp:
    return Stamp(ns // 1_000_000_000, ns % 1_000_000_000)


def stamp(t_s: float) -> Stamp:
    """The stamp of a time in seconds (nanosecond rounding)."""
    return stamp_of_ns(round(t_s * 1e9))


def ros_time(st: StampLike) -> Time:
    """``builtin_interfaces/Time`` of a stamp, for a rosidl message (diagnostics, ``JointState``)."""
    return st if isinstance(st, Time) else Time(sec=st.sec, nanosec=st.nanosec)


def diagnostic(name: str, level: bytes, message: str, values: Mapping[str, Any],
               stamp_msg: StampLike) -> DiagnosticArray:
    """A one-status ``DiagnosticArray`` (name ``sccdc/<node>``, values as text)."""
    status = DiagnosticStatus(level=level, name=f"sccdc/{name}", message=message, hardware_id="sccdc")
    status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
    arr = DiagnosticArray()
    arr.header.stamp = ros_time(stamp_msg)
    arr.status = [status]
    return arr


def gate_values(**gates: InputGate) -> dict[str, int]:
    """The counters of input gates as diagnostic values, prefixed by the gate's name."""
    out: dict[str, int] = {}
    for prefix, gate in gates.items():
        counters: GateCounters = gate.counters
        out.update({f"{prefix}_{k}": v for k, v in counters.as_dict().items()})
    return out


def gate_level(*gates: InputGate) -> tuple[bytes, str]:
    """WARN with the last reason when any gate rejected something, else OK."""
    bad = [g for g in gates if g.counters.rejected_total]
    if bad:
        return DiagnosticStatus.WARN, "rejected input: " + bad[-1].last_reason
    return DiagnosticStatus.OK, "inputs valid"


def state_gate(cfg: cfgmod.Config) -> InputGate:
    """The input gate of plant/state (x, the true x and Delta when simulated, the applied u)."""
    n = cfg.n
    return InputGate("plant/state", {"x": (n,), "x_true": (n, 0), "delta": (n, 0), "u": (1,)}, cfg.input_gate.max_abs)


class _Header:
    __slots__ = ("stamp",)

    def __init__(self, stamp: StampLike) -> None:
        self.stamp = stamp


class StateSample:
    """A plant/state sample read from its CDR bytes (:func:`.cdr.plant_state`), where a node would build a PlantState.

    It holds what the nodes read of one, under the message's names (``header.stamp``,
    ``seq``, ``x``, ``x_true``, ``delta``, ``u_applied``), and none of rosidl's checking
    setters: building the PlantState took about 11 us a sample on the project's VM, on the
    state-to-command path; this takes 3.4 (``bench/state_read.py``). Raises
    :class:`~.cdr.CdrError` on bytes of another layout.
    """

    __slots__ = ("delta", "header", "seq", "u_applied", "x", "x_true")

    def __init__(self, data: bytes) -> None:
        sec, nanosec, self.seq, self.x, self.x_true, self.delta, self.u_applied = cdr.plant_state(data)
        self.header = _Header(Stamp(sec, nanosec))


class OutHeader:
    """The ``header`` of a loop message this process publishes: its stamp; the frame is empty, as in every one."""

    __slots__ = ("stamp",)
    frame_id = ""

    def __init__(self, stamp: StampLike) -> None:
        self.stamp = stamp


# The loop's messages as the nodes publish them: the fields of the rosidl message, under its
# names, for :func:`.cdr.encode` (by ``KIND``) and for whoever the node hands them to, and
# none of rosidl's checking setters. A ConstraintStatus, an EsoEstimate, a PlantState and a
# ControlCommand took 5.7, 6.5, 4.9 and 2.6 us to build a cycle on the project's VM; the
# bytes on the wire are the same (tests/test_ros.py checks them with rclpy's reader).
class StateOut:
    KIND = "PlantState"
    __slots__ = ("delta", "header", "seq", "u_applied", "x", "x_true")

    def __init__(self, stamp: StampLike, seq: int, x: Sequence[float], x_true: Sequence[float], delta: Sequence[float],
                 u_applied: float) -> None:
        self.header = OutHeader(stamp)
        self.seq, self.x, self.x_true, self.delta, self.u_applied = seq, x, x_true, delta, u_applied


class EstimateOut:
    KIND = "EsoEstimate"
    __slots__ = ("header", "q", "q_next", "q_next_du", "seq", "state_seq", "xe_hat")

    def __init__(self, stamp: StampLike, seq: int, state_seq: int, q: Sequence[float], xe_hat: Sequence[float],
                 q_next: Sequence[float], q_next_du: Sequence[float]) -> None:
        self.header = OutHeader(stamp)
        self.seq, self.state_seq, self.q, self.xe_hat, self.q_next, self.q_next_du = \
            seq, state_seq, q, xe_hat, q_next, q_next_du


class CommandOut:
    KIND = "ControlCommand"
    __slots__ = ("header", "seq", "state_seq", "u")

    def __init__(self, stamp: StampLike, seq: int, state_seq: int, u: float) -> None:
        self.header = OutHeader(stamp)
        self.seq, self.state_seq, self.u = seq, state_seq, u


class StatusOut:
    KIND = "ConstraintStatus"
    __slots__ = ("barrier", "blf", "controller", "failure", "feasible", "header", "margin", "seq", "state_seq", "u",
                 "violation", "z")

    def __init__(self, stamp: StampLike, seq: int, state_seq: int, controller: str, u: float, z: Sequence[float],
                 barrier: Sequence[float], margin: Sequence[float], blf: float, feasible: bool, violation: bool,
                 failure: str) -> None:
        self.header = OutHeader(stamp)
        self.seq, self.state_seq, self.controller, self.u, self.z = seq, state_seq, controller, u, z
        self.barrier, self.margin, self.blf, self.feasible, self.violation, self.failure = \
            barrier, margin, blf, feasible, violation, failure


class ClockOut:
    KIND = "Clock"
    __slots__ = ("clock",)

    def __init__(self, clock: StampLike) -> None:
        self.clock = clock


def read_state(node: Node, gate: InputGate, data: bytes) -> StateSample | None:
    """The plant/state sample in ``data``; None for bytes of another layout, counted ("length") and logged."""
    try:
        return StateSample(data)
    except cdr.CdrError as exc:
        gate.reject("length", f"{topics.STATE}: {exc}")
        node.get_logger().error(f"rejected {gate.last_reason}", throttle_duration_sec=1.0)
        return None


def state_fields(msg: Any) -> dict[str, tuple[float, ...]]:
    return {"x": tuple(msg.x), "x_true": tuple(msg.x_true), "delta": tuple(msg.delta), "u": (msg.u_applied,)}


class LoopPublisher(Protocol):
    """What the nodes use of a publisher: a ``Publisher``, or a :class:`TappedPublisher`."""

    @property
    def topic_name(self) -> str: ...

    def publish(self, msg: Any) -> None: ...

    def get_subscription_count(self) -> int: ...


#: a reader by call of a :class:`Tap`: ``read(data, msg)``, the CDR bytes published and the message
#: they encode (the publisher's own object: read it, never change it; it holds the same values
#: as the bytes, so a reader here takes stamps and fields without parsing them again)
TapReader = Callable[[bytes, Any], None]
#: the per-cycle topics a :class:`Tap` hands over, by the node that publishes each
_TAP_PUBLISHERS = ((topics.STATE, "plant"), (topics.CLOCK, "plant"), (topics.ESTIMATE, "eso"),
                   (topics.COMMAND, "controller"), (topics.STATUS, "controller"))
#: the loop's topics a stack node takes by call from a publisher beside it: (publisher, reader)
_CALL_READERS = {topics.STATE: ("plant", "eso"), topics.COMMAND: ("controller", "plant")}


class Tap:
    """The loop's messages published in this process, handed to their readers here.

    A subscription to a topic published in the same process costs each message a send, a
    wake of a receive thread and an executor dispatch, on the loop's one thread. So each
    loop message published here is serialized once (:func:`.cdr.encode`, the wire's
    bytes), published as those bytes for readers elsewhere, and handed to the readers of
    this process with the message object they encode (:data:`TapReader`), in the order
    the readers registered (:meth:`add_reader`). A reader here reads the object's fields,
    as the publisher wrote them, instead of parsing the bytes again (the recorder its
    stamps and sequence numbers, the ESO each sample, the plant each command):

    - the recorder (``sccdc run --composed``), registered first, for every loop topic
      published here (:attr:`recorded`). It subscribes only to the topics published
      elsewhere (and to diagnostics and stops). The bag is the same; its publisher audit
      counts those topics in the ROS graph, so a foreign publisher is still reported (its
      messages are not recorded: they never reach this process's recorder);
    - in lockstep, where ``compose.handoff`` is on and no supervisor runs, the stack's own
      readers (:meth:`by_call`): the ESO takes ``plant/state`` from the plant, the plant takes
      ``controller/command`` from the controller. Those two deliveries were the composed
      loop's last DDS hops. The reader subscribes to nothing then; its publisher gate counts
      the topic's publishers in the graph (:class:`GraphWatch`), so a second source still
      sends the node to its safe command, and the forged messages never reach it at all.
      The plant takes a command after the call that published it has returned
      (:class:`CallSoon`): it publishes its next sample on the command, which would recurse.
    """

    def __init__(self, nodes: Sequence[str]) -> None:
        self.here = frozenset(nodes)
        #: the topics published here that the recorder here is handed
        self.recorded = frozenset(t for t, n in _TAP_PUBLISHERS if n in self.here) if "recorder" in self.here \
            else frozenset()
        #: each topic's readers here, by call, in order (the publisher holds the same list)
        self.readers: dict[str, list[TapReader]] = {t: [] for t, _ in _TAP_PUBLISHERS}

    def by_call(self, topic: str, cfg: cfgmod.Config) -> bool:
        """Whether the stack's reader of ``topic`` takes it by call from its publisher beside it."""
        pair = _CALL_READERS.get(topic)
        if pair is None or not set(pair) <= self.here or not cfg.params["compose.handoff"] \
                or cfg.timing.mode != "lockstep" or cfg.supervisor.enabled:
            # real time: the controller's watchdog takes the state's deadline and liveliness
            # events. A supervisor: by topic, the one executor takes its check of a sample
            # (queued with the ESO's) before the command that moves the plant on; a command
            # by call would let the plant run ahead of the stop
            return False
        return cfg.interface.state == "sccdc" if topic == topics.STATE else cfg.interface.command == "sccdc"

    def taps(self, topic: str, cfg: cfgmod.Config) -> bool:
        """Whether a publisher of ``topic`` here hands its messages over (:class:`TappedPublisher`)."""
        return topic in self.recorded or self.by_call(topic, cfg)

    def add_reader(self, topic: str, read: TapReader) -> None:
        self.readers[topic].append(read)


class TappedPublisher:
    """A loop topic's publisher: the CDR bytes it writes (:func:`.cdr.encode`) go to DDS and to ``readers``.

    ``readers``: a :class:`Tap`'s list of the topic's readers in this process (empty where
    none reads it here). The nodes hand it their light messages (:class:`StateOut` and the
    like) or rosidl's.
    """

    def __init__(self, pub: Publisher, readers: list[TapReader]) -> None:
        self.pub = pub
        self.readers = readers

    @property
    def topic_name(self) -> str:
        return self.pub.topic_name

    def publish(self, msg: Any) -> None:
        data = cdr.encode(msg)
        try:
            self.pub.publish(data)
        except RuntimeError as exc:  # rclpy's RCLError
            self._publish_blocked(data, exc)
        for read in self.readers:
            read(data, msg)

    def _publish_blocked(self, data: bytes, exc: RuntimeError) -> None:
        """Publish again while a reader holds the writer back; raise after ``PUBLISH_BLOCKED_S``.

        A reliable KEEP_ALL writer (lockstep) waits for a reader whose history is full to
        take its messages, up to Fast DDS's max_blocking_time (100 ms), then fails ("cannot
        publish data"): a slow reliable reader, a second recorder or a tool, paces the lockstep
        loop. That failure ended the process (exit 3) where a test's slow intruder read the
        state; now the loop waits for the reader, says so, and fails only if it never catches up.
        """
        topic = self.pub.topic_name
        get_logger("sccdc").warning(f"{topic}: a reader takes its messages too slowly ({exc}); the loop waits for "
                                    f"it, {PUBLISH_BLOCKED_S:g} s at most", throttle_duration_sec=5.0)
        give_up = time.monotonic() + PUBLISH_BLOCKED_S
        while True:
            time.sleep(0.001)  # rclpy's publish keeps the GIL while it blocks: a reader in this process needs it
            try:
                self.pub.publish(data)
                return
            except RuntimeError as again:
                if time.monotonic() > give_up:
                    raise RuntimeError(f"{topic}: a reliable reader took none of its messages for "
                                       f"{PUBLISH_BLOCKED_S:g} s: {again}") from again

    def get_subscription_count(self) -> int:
        # each reader by call counts as the match it replaces
        return self.pub.get_subscription_count() + len(self.readers)


#: the most calls :class:`CallSoon` makes in one executor callback: the executor serves its other
#: work (timers, stops, signals) at least every this many composed cycles (about 2.5 ms)
CALL_BATCH = 16
#: how long a loop publisher retries a publish a slow reliable reader holds back (s)
PUBLISH_BLOCKED_S = 30.0


class CallSoon:
    """``call(msg)`` from the executor, soon after: a reader by call that must not act inside the publisher's call.

    A timer reset per call (5-7 µs a hop, ``bench/timer_hop.py``): rclpy's guard conditions
    would be the usual tool, but its EventsExecutor refuses them.
    """

    def __init__(self, node: Node, call: Callable[[Any], None]) -> None:
        self.call = call
        self.queue: collections.deque[Any] = collections.deque()
        self.timer = node.create_timer(1e-9, self._run)
        self.timer.cancel()
        #: executor callbacks run (each makes at most CALL_BATCH calls)
        self.passes = 0

    def __call__(self, data: bytes, msg: Any) -> None:
        self.queue.append(msg)
        self.timer.reset()

    def _run(self) -> None:
        self.timer.cancel()
        self.passes += 1
        queue = self.queue
        # a call queues the next (the plant's command publishes the sample that brings the next
        # command): unbounded, one callback would run the whole loop, and no timer, stop or
        # signal would be served until its end; what is left waits for the timer, reset meanwhile
        for _ in range(CALL_BATCH):
            if not queue:
                return
            self.call(queue.popleft())


class Readers(NamedTuple):
    """Who must be matched to a publisher before the loop starts."""

    publisher: LoopPublisher
    subscribers: int  # stack nodes that subscribe to it
    recorder: int = 1  # and the recorder's subscription, when one records (lockstep.recorder)


class MatchGate:
    """Holds a node's first output until its publishers are matched with their subscribers.

    A sample published before a subscriber is matched is lost to it; in lockstep the plant
    re-sends its sample until answered, so a node that is not ready yet simply drops the
    sample.

    A publisher's count is the writer's side of each match, and a reader drops what comes
    from a writer it has not matched yet (Fast DDS): in real time, where the recorder is
    best effort, it lost the first 1-18 samples of 6 three-process runs in 20 at 200 Hz,
    every writer counting it matched. So the node that starts the loop
    (``recorder_ready``, the plant) also waits for the recorder to say that each of its
    readers has matched its publisher (:data:`~.topics.RECORDER_READY`, latched).

    ``inputs`` are the node's own readers that must have matched their publishers, counted
    on the reader's side: the stop of a configured supervisor. Latched, it would reach a late
    reader, but only after that reader's node had acted on samples the stop was meant to end.
    """

    def __init__(self, node: Node, cfg: cfgmod.Config, expected: Sequence[Readers],
                 recorder_ready: bool = False, inputs: Sequence[tuple[Subscription, int]] = ()) -> None:
        rec = 1 if cfg.lockstep.recorder else 0
        self.enabled = cfg.lockstep.wait  # in real time too: a sample published early is lost
        self.expected = [(r.publisher, r.subscribers + rec * r.recorder) for r in expected]
        self.inputs = [(sub, want) for sub, want in inputs if want > 0]
        self.ready = not self.enabled
        self.recorder_matched = not (self.enabled and rec and recorder_ready)
        if not self.recorder_matched:
            self._ready_sub = node.create_subscription(Empty, topics.RECORDER_READY, self._on_recorder_ready,
                                                       LATCHED_QOS)
        self.node = node
        self._since = time.monotonic()
        self._told = self._since

    def _on_recorder_ready(self, _msg: Any) -> None:
        self.recorder_matched = True

    def check(self) -> bool:
        if not self.ready:
            self.ready = self.recorder_matched and all(
                pub.get_subscription_count() >= want for pub, want in self.expected) and all(
                sub.get_publisher_count() >= want for sub, want in self.inputs)
            if self.ready:
                self.node.get_logger().info("every publisher matched; the loop can start")
                # what discovery allocated since spin_nodes froze the rest, out of the collector's
                # sight too; no full collection here: this runs inside the first sample's callback,
                # and one took 20-30 ms there, which the real-time loop paid in late samples
                gc.freeze()
            elif time.monotonic() - self._told > 2.0:
                # a stall at start-up is a discovery problem; say where it is
                self._told = time.monotonic()
                short = [f"{pub.topic_name} {pub.get_subscription_count()}/{want}"
                         for pub, want in self.expected if pub.get_subscription_count() < want]
                short += [f"{sub.topic_name} (ours) has {sub.get_publisher_count()}/{want} publishers"
                          for sub, want in self.inputs if sub.get_publisher_count() < want]
                if not self.recorder_matched:
                    short.append(f"{self.node.resolve_topic_name(topics.RECORDER_READY)} not received "
                                 "(the recorder's readers are not all matched)")
                self.node.get_logger().warn(
                    f"waiting {self._told - self._since:.0f} s for subscribers: " + ", ".join(short))
        return self.ready


class GraphWatch:
    """A topic's publishers as the ROS graph counts them: a publisher gate on a topic whose data a node does not take.

    A subscription would cost every message of the topic one more send by its publisher
    (about a third of a command's publish to three readers on the project's VM).
    """

    def __init__(self, node: Node, topic: str) -> None:
        self.node = node
        self.topic_name = node.resolve_topic_name(topic)

    def get_publisher_count(self) -> int:
        # rcl's count without rclpy's expansion and validation of the name at every call
        # (0.6 against 4.5 µs on the project's VM): the name was resolved once, above
        handle = self.node.handle
        with handle:
            return int(handle.get_count_publishers(self.topic_name))


class MatchedPublishers:
    """A subscription's matched publishers, kept up to date by its matched events.

    rclpy's ``get_publisher_count`` asks rmw at every call: 11 µs at the median and 34 at
    the p99 after 2 ms asleep with the CPUs polling, this 2.9 and 7.9
    (``bench/wake_probe.py``, 2026-12-24), and a publisher
    gate asks once per sample, on the sample's way to its command. rmw reports every change
    of the count as a matched event: raised when the reader matches a writer, before it
    takes any message of that writer, and when the writer leaves, after its last message.
    The EventsExecutor (the stack's) runs events and messages in the order rmw posted them,
    so the count read at a message is the count at its arrival: no message of a second
    publisher is trusted, neither its first nor those still queued when it left. rmw's count
    asked in the callback trusted the latter, a fifth to a third of a departed forger's
    messages (the test of this class). The SingleThreadedExecutor runs a wait's ready events before
    its messages: right for a publisher that joins; one that leaves has its queued messages
    trusted there, as with rmw's count (a strict xfail of the same test).

    A joining publisher's first message can come before its matched event: Fast DDS matches
    on its discovery thread and delivers on its receive thread, and on a loaded machine the
    message was posted first (an unpinned 1 kHz perf row, 2026-12-24: the ESO called
    ``/plant/state`` untrusted with 0 publishers, an episode that sets its exit code to 1).
    :meth:`recount` asks rmw, whose count the discovery thread set before it posted the
    event; :class:`SourceGate` asks where a count is short of the expected one. A message can
    beat rmw's count too (seen with both CPUs loaded; no repo command measures it): a count of 0 on the
    topic of a message in hand is then a match under way (:meth:`.SourceCheck.matching`).
    """

    def __init__(self, node: Node, sub: Subscription) -> None:
        self.topic_name = sub.topic_name
        handler = EventHandler(callback_group=sub.callback_group, callback=self._on_matched,
                               event_type=QoSSubscriptionEventType.RCL_SUBSCRIPTION_MATCHED, parent_impl=sub.handle)
        # destroyed with the subscription (rclpy's destroy_subscription removes its handlers); a
        # list, which rclpy 7.1 annotates as one handler
        cast(list[EventHandler], sub.event_handlers).append(handler)
        node.add_waitable(handler)
        # weak: this count is the value of a weak dictionary keyed by the subscription (_MATCHED)
        self._sub = weakref.ref(sub)
        # after the handler exists: a match before it is in this count, every later one in an event
        self.count = sub.get_publisher_count()

    def _on_matched(self, info: QoSSubscriptionMatchedInfo) -> None:
        self.count = info.current_count

    def get_publisher_count(self) -> int:
        return self.count

    def recount(self) -> int:
        """The count rmw keeps now (off the fast path: a call into rmw); the events' count from then on."""
        sub = self._sub()
        if sub is not None:
            self.count = sub.get_publisher_count()
        return self.count


#: one count per subscription: rmw keeps one callback per event type of a subscription, so a
#: second handler of its matched events would silence the first
_MATCHED: weakref.WeakKeyDictionary[Subscription, MatchedPublishers] = weakref.WeakKeyDictionary()


def matched_publishers(node: Node, sub: Subscription) -> MatchedPublishers:
    """The :class:`MatchedPublishers` of ``sub``, made at the first call."""
    count = _MATCHED.get(sub)
    if count is None:
        count = _MATCHED[sub] = MatchedPublishers(node, sub)
    return count


class SourceGate:
    """The publisher gate of a node's inputs (:class:`~..core.gate.SourceCheck` on subscriptions)."""

    def __init__(self, node: Node, cfg: cfgmod.Config, subs: Mapping[str, Subscription | GraphWatch]) -> None:
        expected = cfg.sources.expected_publishers
        self.node = node
        self.subs = {name: matched_publishers(node, sub) if isinstance(sub, Subscription) and expected > 0 else sub
                     for name, sub in subs.items()}
        self.check_ = SourceCheck({sub.topic_name: expected for sub in subs.values()}, cfg.sources.match_lag_s,
                                  enabled=expected > 0)
        #: whether the last untrusted verdict was a match still under way (SourceCheck.matching), no source episode
        self.lagging = False

    def trusted(self, now_s: float, arrived: Sequence[str] = ()) -> bool:
        """Whether every gated input has its expected publishers; logs an ERROR once per episode.

        ``arrived``: the inputs (keys of ``subs``) whose message is in hand. Where False,
        :attr:`lagging` says whether those messages only beat their reader's count of their
        publisher (withhold them as not yet matched: the publisher sends again) or the
        sources are untrusted (an episode, reported).
        """
        check = self.check_
        if not check.enabled:
            return True
        counts = {sub.topic_name: sub.get_publisher_count() for sub in self.subs.values()}
        if counts == check.expected and not check.reason:
            return True  # what check() would find, with no episode open to close: once per sample on the loop's path
        for sub in self.subs.values():
            # short: a joining publisher's message may have come before its matched event (MatchedPublishers)
            if isinstance(sub, MatchedPublishers) and counts[sub.topic_name] < check.expected[sub.topic_name]:
                counts[sub.topic_name] = sub.recount()
        names = [self.subs[k].topic_name for k in arrived if k in self.subs]
        self.lagging = bool(names) and check.matching(counts, names, now_s)
        if self.lagging:
            return False
        reason = check.check(counts, now_s)
        if reason is None:
            return True
        if self.check_.changed:
            self.node.get_logger().error(reason)
        return False

    @property
    def reason(self) -> str:
        return self.check_.reason


class StackNode(Node):
    """A node of the stack: its parameters are the schema's, read from ``--params-file``.

    Hooks with defaults, overridden where a node needs them: :meth:`accept` (validate a
    runtime parameter change, on-set), :meth:`apply` (take it, post-set), :meth:`drain`
    (record what is in flight when the run is over), :meth:`close` (at the end, while the
    context is valid), :meth:`exit_code`, and :attr:`finished` (the process may stop).
    """

    def __init__(self, node_name: str, tap: Tap | None = None, **kwargs: Any) -> None:
        super().__init__(node_name, automatically_declare_parameters_from_overrides=True, **kwargs)
        self.tap = tap
        self.cfg = declare_config(self)
        #: the ROS clock in ns, read cheaply (:func:`ros_clock_ns`)
        self.clock_ns = ros_clock_ns(self)
        self._proposed: cfgmod.Config | None = None
        self.add_on_set_parameters_callback(self._on_set)
        self.add_post_set_parameters_callback(self._post_set)

    def loop_publisher(self, msg_type: Any, topic: str, qos: QoSProfile) -> TappedPublisher:
        """A publisher of the loop's ``topic``, whose bytes its readers here are also handed (:class:`Tap`)."""
        pub = self.create_publisher(msg_type, topic, qos)
        tap = self.tap
        return TappedPublisher(pub, tap.readers[topic] if tap is not None and tap.taps(topic, self.cfg) else [])

    # -- hooks ------------------------------------------------------------------------------
    finished = False
    #: which ``realtime.cpu_*`` a process holding this node takes (see apply_scheduling)
    ROLE = "control"

    def accept(self, cfg: cfgmod.Config) -> str | None:
        """A runtime change to ``cfg`` is acceptable (None) or refused (the reason)."""
        return None

    def apply(self, cfg: cfgmod.Config) -> None:
        """Take an accepted change (post-set)."""
        self.cfg = cfg

    def drain(self, spin: Callable[[], None]) -> None:
        """The run is over: record what is still in flight."""

    def close(self) -> None:
        """The node stops: report, flush, write (the context is still valid)."""

    def exit_code(self) -> int:
        return 0

    # -- parameter services -------------------------------------------------------------------
    def _on_set(self, params: list[Parameter]) -> SetParametersResult:
        raw = current_values(self)
        for p in params:
            if p.name not in raw and not p.name.startswith(cfgmod.CONSTANT_PREFIX):
                try:
                    cfgmod.declaration(p.name)
                except ConfigError as exc:
                    return SetParametersResult(successful=False, reason=str(exc))
            raw[p.name] = _plain(p.value)
        try:
            new_cfg = cfgmod.make(raw, f"node {self.get_name()}")
        except ConfigError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        reason = self.accept(new_cfg)
        if reason:
            self.get_logger().warning(f"parameter change refused: {reason}")
            return SetParametersResult(successful=False, reason=reason)
        self._proposed = new_cfg
        return SetParametersResult(successful=True)

    def _post_set(self, params: list[Parameter]) -> None:
        if self._proposed is not None:
            cfg, self._proposed = self._proposed, None
            self.apply(cfg)


EXECUTORS = ("events", "single")


def make_executor(kind: str | None = None) -> Any:
    """``rclpy.experimental.EventsExecutor`` (``events``) or ``SingleThreadedExecutor``.

    ``kind`` defaults to ``$SCCDC_EXECUTOR``, else ``events``: on this machine it runs the
    lockstep loop at about twice the rate of the default executor (bench/ros_bench.py).
    """
    from rclpy.executors import SingleThreadedExecutor

    kind = kind or os.environ.get("SCCDC_EXECUTOR", "events")
    if kind not in EXECUTORS:
        raise ConfigError(f"SCCDC_EXECUTOR = {kind!r}: expected one of {', '.join(EXECUTORS)}")
    if kind == "events":
        from rclpy.experimental.events_executor import EventsExecutor

        return EventsExecutor()
    return SingleThreadedExecutor()


def params_files(argv: Sequence[str]) -> list[str]:
    """The ``--params-file`` paths among ROS arguments."""
    out = []
    in_ros = False
    for i, arg in enumerate(argv):
        if arg == "--ros-args":
            in_ros = True
        elif arg == "--":
            in_ros = False
        elif in_ros and arg == "--params-file" and i + 1 < len(argv):
            out.append(argv[i + 1])
    return out


def precheck(argv: Sequence[str], name: str) -> int:
    """Read every ``--params-file`` with our strict reader before rcl does; 0, or exit code 2."""
    for path in params_files(argv):
        try:
            cfgmod.read_params_file(path)  # our strict reader first (see the module docstring)
        except ConfigError as exc:
            print(f"{name}: config error: {exc}", file=sys.stderr, flush=True)
            return EXIT_INPUT
    return 0


def init(argv: Sequence[str], name: str) -> int:
    """``rclpy.init`` without rclpy's signal handlers; 0, or exit code 2 for invalid ROS arguments."""
    try:
        rclpy.init(args=list(argv), signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # rcl's argument errors surface as RCLError (a RuntimeError)
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"{name}: invalid ROS arguments: {first[:500]}", file=sys.stderr, flush=True)
        return EXIT_INPUT
    return 0


def spin_nodes(
    makes: Sequence[Callable[[], StackNode]],
    args: Sequence[str] | None = None,
    finished: Callable[[Sequence[StackNode]], bool] | None = None,
    executor_kind: str | None = None,
) -> int:
    """The Jazzy ``main()`` of demo_nodes_py for one or several nodes on one executor.

    Init, spin until SIGINT/SIGTERM (or ``finished(nodes)``), then let the nodes
    :meth:`~StackNode.drain`; on the way out every node's ``close()`` runs and
    ``exit_code()`` counts. The exit code follows the project's contract: 2 for an invalid
    configuration, 3 (with the traceback saved) for an internal error, 128+N after signal N.
    """
    argv = list(sys.argv if args is None else args)
    name = os.path.basename(argv[0]) if argv else "node"
    code = precheck(argv, name) or init(argv, name)
    if code:
        return code
    # Our own signal handlers instead of rclpy's: rclpy's shuts the context down at once,
    # so what close() logs could not reach /rosout ("publisher's context is invalid").
    # Ours only ask the loop to stop; it ends between callbacks, as rclpy's does.
    stop: list[int] = []
    watch = ExitWatch(name)

    def on_signal(sig: int, _frame: Any) -> None:
        stop.append(sig)
        watch.arm(signal.Signals(sig).name, undecided=EXIT_SIGNAL_BASE + sig)

    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, on_signal)
    nodes: list[StackNode] = []
    done = finished or (lambda _: False)
    executor: Any = None
    try:
        executor = make_executor(executor_kind)
        for make in makes:
            nodes.append(make())
            executor.add_node(nodes[-1])
        # the EventsExecutor makes its timer thread at its first spin (rclpy 7.1.6), which
        # inherits the loop's priority; it is moved one below after that spin. A spin before
        # the scheduling instead hung the control process at that spin in 2 of 124 pinned
        # 1 kHz runs (2026-12-20)
        before: set[int] | None = set(_other_threads())  # None once the first spin's threads are scheduled
        apply_scheduling(nodes)
        # what start-up allocated (modules, derived laws, compiled code) is never garbage: out
        # of the collector's sight, a collection no longer walks it inside a period
        gc.collect()
        gc.freeze()
        # spin_once in a loop: EventsExecutor.spin() fired no timer and ignored SIGINT and
        # SIGTERM here (rclpy 7.1.6); spin_once does both
        executor_errors = 0
        # the context once: rclpy's ok() looks the default context up at every call, which was
        # 3 % of a lockstep recorder's samples (py-spy, 2026-12-18)
        context = get_default_context()
        while context.ok() and not stop and not done(nodes):
            try:
                executor.spin_once(timeout_sec=0.1)
            except RuntimeError as exc:
                # rclpy 7.1.6's EventsExecutor now and then fails to hand a callback its
                # argument ("Unable to convert call argument '0' to Python object"), seen in
                # real-time runs with deadline QoS; one event is lost, the node must not be
                # (it ended the ESO process before). Logged, counted, and the exit code says so.
                if "Unable to convert call argument" not in str(exc):
                    raise
                executor_errors += 1
                nodes[0].get_logger().error(f"executor dropped a callback ({executor_errors} so far): {exc}")
                if executor_errors == 1:
                    code = internal_error(name, exc)
            if before is not None:
                schedule_late_threads(nodes, before)
                before = None
        if done(nodes):
            for node in nodes:
                node.drain(lambda: executor.spin_once(timeout_sec=0.02))
    except (KeyboardInterrupt, ExternalShutdownException):
        stop.append(signal.SIGINT)
    except SccdcError as exc:
        print(f"{name}: {exc.label}: {exc}", file=sys.stderr, flush=True)
        code = exc.exit_code
    except Exception as exc:  # the contract: one line and the saved traceback, never a raw one
        code = internal_error(name, exc)
    finally:
        for node in nodes:
            try:
                node.close()
            except Exception as exc:
                code = code or internal_error(name, exc)
            code = code or node.exit_code()
        # the verdict is decided; a launcher that has to kill a teardown that hangs in the
        # middleware (seen once in a few hundred runs) keeps this code instead of -9
        verdict = code or (EXIT_SIGNAL_BASE + stop[0] if stop else 0)
        print(f"{EXIT_MARK} {verdict}", flush=True)
        watch.arm("its verdict", verdict)
        if stop:
            # what close() had to say is out; after a signal, tear down in the order rclpy's
            # own handler does (context first)
            try_shutdown()
        for node in nodes:
            if executor is not None:
                executor.remove_node(node)  # detached first: destroying an attached node can hang
            node.destroy_node()
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        try_shutdown()
    watch.disarm()
    if stop and code == 0:
        code = EXIT_SIGNAL_BASE + stop[0]
    return code


def _scheduling_plan(nodes: Sequence[StackNode]) -> tuple[str, int, int, int]:
    """This process's role and its ``realtime.*`` settings: (role, CPU, FIFO priority, wake-up latency in us)."""
    roles = {n.ROLE for n in nodes}
    role = "control" if "control" in roles else "plant" if "plant" in roles else "recorder"
    cfg = nodes[0].cfg
    cpu = {"control": cfg.params["realtime.cpu_control"], "plant": cfg.params["realtime.cpu_plant"],
           "recorder": cfg.params["realtime.cpu_recorder"]}[role]
    prio = cfg.params["realtime.fifo_priority"] if role != "recorder" else 0
    latency_us = cfg.params["realtime.cpu_dma_latency_us"] if role != "recorder" else -1
    return role, cpu, prio, latency_us


def apply_scheduling(nodes: Sequence[StackNode]) -> str:
    """Pin this process and set its scheduling class as ``realtime.*`` says; what was done.

    The role is the process's: control if it runs the ESO or the controller, else plant,
    else recorder. Every thread of the process is pinned, not only the calling one
    (``sched_setaffinity(0)`` acts on the calling thread alone, and the DDS threads that
    receive the samples exist by now; the EventsExecutor's timer thread does not: it is
    made at the first spin, and :func:`schedule_late_threads` gives it the others' class
    after that spin). With ``realtime.fifo_priority`` P the loop's thread runs at P and the
    other threads at P - 1: they deliver the samples the loop waits for, and one level below
    it they never preempt the loop's thread (at P as well, one 10^5-cycle run hung). The
    figures, against the calling thread alone, are in the README's performance section
    (``bin/sccdc-perf``). The plant's and the control process also hold
    ``realtime.cpu_dma_latency_us`` (:func:`..pmqos.hold_cpu_latency`). Raises ConfigError
    (exit 2) naming the parameter where the OS refuses.
    """
    if not nodes:
        return ""
    role, cpu, prio, latency_us = _scheduling_plan(nodes)
    if cpu < 0 and not prio and latency_us < 0:
        return ""
    others = _other_threads()
    done = []
    if cpu >= 0:
        allowed = sorted(os.sched_getaffinity(0))
        if cpu not in allowed:
            raise ConfigError(f"realtime.cpu_{role} = {cpu}: this process may run on CPUs {allowed}")
        os.sched_setaffinity(0, {cpu})
        for tid in others:
            with contextlib.suppress(ProcessLookupError):  # a thread that ended meanwhile
                os.sched_setaffinity(tid, {cpu})
        done.append(f"pinned to CPU {cpu} (its {1 + len(others)} threads)")
    if prio:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))
            if prio > 1:
                for tid in others:
                    with contextlib.suppress(ProcessLookupError):
                        os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(prio - 1))
        except PermissionError:
            raise ConfigError(f"realtime.fifo_priority = {prio}: SCHED_FIFO is not permitted for this user (it "
                              "needs CAP_SYS_NICE, or an rtprio limit in /etc/security/limits.conf); set 0 for the "
                              "normal scheduler") from None
        done.append(f"SCHED_FIFO priority {prio}" + (f", its {len(others)} other threads at {prio - 1}"
                                                     if prio > 1 and others else ""))
    if latency_us >= 0:
        hold_cpu_latency(latency_us, "realtime.cpu_dma_latency_us")
        done.append(f"CPU wake-up latency held at {latency_us} us (PM QoS)")
    if done:
        nodes[0].get_logger().info(f"{role} process: " + ", ".join(done))
    return ", ".join(done)


def schedule_late_threads(nodes: Sequence[StackNode], before: set[int]) -> str:
    """Give the threads made since :func:`apply_scheduling` (all but the ones in ``before``) the other threads' class.

    A thread inherits its maker's class and CPUs: one made by the loop's thread after the
    scheduling (the EventsExecutor's timer thread, at the first spin) is on the right CPU
    but runs at P, where it could keep the CPU from the DDS threads at P - 1 that the loop
    waits for. It goes to P - 1 here, or to the normal scheduler where P is 1 (the older
    threads kept it there). What was done, also logged; "" where nothing was.
    """
    if not nodes:
        return ""
    role, _, prio, _ = _scheduling_plan(nodes)
    late = [tid for tid in _other_threads() if tid not in before]
    if not late or not prio:
        return ""
    for tid in late:
        with contextlib.suppress(ProcessLookupError):  # a thread that ended meanwhile
            if prio > 1:
                os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(prio - 1))
            else:
                os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
    where = f"SCHED_FIFO priority {prio - 1}" if prio > 1 else "the normal scheduler"
    text = f"{role} process: its {len(late)} thread(s) made at the first spin at {where} too"
    nodes[0].get_logger().info(text)
    return text


def _other_threads() -> list[int]:
    """The thread ids of this process but the calling thread's (Linux: /proc/self/task)."""
    me = threading.get_native_id()
    try:
        return sorted(int(t) for t in os.listdir("/proc/self/task") if int(t) != me)
    except FileNotFoundError:
        return []


def run(make: Callable[[], StackNode], args: Sequence[str] | None = None) -> int:
    """``main()`` of a single-node executable."""
    return spin_nodes([make], args)
