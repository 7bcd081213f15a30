"""What every node of the stack shares: parameters from the schema, QoS, topics, main().

Nodes declare every parameter of :data:`sccdc_controller.core.config.SCHEMA` with its
description, type, range and read-only flag, take the values from ``--params-file``, and
validate them with the same :func:`~sccdc_controller.core.config.validate` the offline
tools use. Runtime changes through the standard parameter services go through that
validation too, then through a node-specific acceptance hook.
"""

from __future__ import annotations

import math
import os
import signal
import sys
import time
from collections.abc import Callable
from typing import Any

import rclpy
from builtin_interfaces.msg import Time
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.duration import Duration
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from ..core import config as cfgmod
from ..core.errors import ConfigError
from ..core.watchdog import WatchdogParams

TOPIC_STATE = "plant/state"
TOPIC_ESTIMATE = "eso/estimate"
TOPIC_COMMAND = "controller/command"
TOPIC_STATUS = "controller/status"
TOPIC_DIAGNOSTICS = "/diagnostics"
TOPIC_CLOCK = "/clock"

#: Every stack topic is reliable and keeps all samples: a lockstep loop has one sample in
#: flight per topic, and the recorder must see every one (KEEP_LAST drops to a slow
#: subscriber in bursts on these wheels; KEEP_ALL did not).
STACK_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_ALL,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)



def watched_qos(cfg: cfgmod.Config) -> QoSProfile:
    """QoS of plant/state and eso/estimate: STACK_QOS, plus in real time the watchdog's.

    Deadline and liveliness are requested by the controller and must be offered by the
    publishers (DDS matches only when offered <= requested), so both sides use this
    profile; subscribers without these policies (recorder, supervisor) request infinity
    and match too. Lockstep has no wall-clock deadline: a slow loop is merely slow.
    """
    if str(cfg["timing.mode"]) != "realtime":
        return STACK_QOS
    p = WatchdogParams.from_config(cfg)
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
        deadline=Duration(nanoseconds=round(p.deadline_s * 1e9)),
        liveliness=LivelinessPolicy.AUTOMATIC,
        liveliness_lease_duration=Duration(nanoseconds=round(p.lease_s * 1e9)),
    )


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


class ConfiguredNode(Node):
    """A node whose parameters are the schema's, read from ``--params-file``: ``self.cfg``.

    rclpy declares every given parameter at construction
    (``automatically_declare_parameters_from_overrides``): that is how the node learns,
    through public API only, which names were given - the constants of an example
    (``plant.constants.*``) exist only there. :func:`declare_config` then re-declares
    each with its descriptor.
    """

    def __init__(self, node_name: str, **kwargs: Any) -> None:
        super().__init__(node_name, automatically_declare_parameters_from_overrides=True, **kwargs)
        self.cfg = declare_config(self)


def declare_config(node: Node) -> cfgmod.Config:
    """Declare the schema on ``node`` and return the validated configuration.

    ``node`` must have been created with ``automatically_declare_parameters_from_overrides``
    (:class:`ConfiguredNode`). Raises :class:`ConfigError` naming the parameter on a
    missing, unknown, mistyped or out-of-range value.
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
            elif decl.default is None and not decl.required:
                # typed but unset when optional without default (eso.xhat0 defaults to x(0))
                node.declare_parameter(name, _TYPES[decl.kind], desc)
            elif decl.default is not None:
                default = list(decl.default) if isinstance(decl.default, (list, tuple)) else decl.default
                if decl.kind == "double":
                    default = float(default)
                node.declare_parameter(name, default, desc)
            elif decl.required:
                raise ConfigError(f"missing required parameter {name!r} ({decl.description})")
        except ParameterException as exc:
            value = given.get(name, decl.default)
            raise ConfigError(
                f"{name} = {value!r}: expected {decl.kind} in {decl.range_text()} ({exc})"
            ) from None
    return cfgmod.Config(cfgmod.validate(current_values(node), f"node {node.get_name()}"),
                         f"node {node.get_name()}")


def current_values(node: Node) -> dict[str, Any]:
    """The node's declared schema parameters as a raw dict (for validation)."""
    return {name: _plain(param.value) for name, param in node.get_parameters_by_prefix("").items()
            if _in_schema_space(name) and param.type_ != Parameter.Type.NOT_SET}


def on_parameter_change(
    node: Node, accept: Callable[[cfgmod.Config], str | None]
) -> None:
    """Validate runtime changes with the schema, then ``accept(new_cfg)`` (None or a reason)."""

    def callback(params: list[Parameter]) -> SetParametersResult:
        raw = current_values(node)
        for p in params:
            if p.name not in raw and not p.name.startswith(cfgmod.CONSTANT_PREFIX):
                try:
                    cfgmod.declaration(p.name)
                except ConfigError as exc:
                    return SetParametersResult(successful=False, reason=str(exc))
            raw[p.name] = _plain(p.value)
        try:
            new_cfg = cfgmod.Config(cfgmod.validate(raw, f"node {node.get_name()}"))
        except ConfigError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        reason = accept(new_cfg)
        if reason:
            node.get_logger().warning(f"parameter change refused: {reason}")
            return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(callback)


class PeerGate:
    """Holds a node's first output until its publishers are matched with their subscribers.

    A sample published before a subscriber is matched is lost to it; in lockstep the plant
    re-sends its sample until answered, so a node that is not ready yet simply drops the
    sample. Expected counts come from the stack's layout (who subscribes to what).
    """

    def __init__(self, node: Node, cfg: cfgmod.Config, expected: list[tuple[Any, int, int]]) -> None:
        rec = 1 if cfg["lockstep.recorder"] else 0
        # in real time too: a sample published before its subscribers match is lost to them
        self.enabled = bool(cfg["lockstep.wait"])
        self.expected = [(pub, base + rec * per_rec) for pub, base, per_rec in expected]
        self.ready = not self.enabled
        self.node = node
        self._since = time.monotonic()
        self._told = self._since

    def check(self) -> bool:
        if not self.ready:
            self.ready = all(pub.get_subscription_count() >= want for pub, want in self.expected)
            if self.ready:
                self.node.get_logger().info("every publisher matched; lockstep can start")
            elif time.monotonic() - self._told > 2.0:
                # a stall at start-up is a discovery problem; say where it is
                self._told = time.monotonic()
                short = [f"{pub.topic_name} {pub.get_subscription_count()}/{want}"
                         for pub, want in self.expected if pub.get_subscription_count() < want]
                self.node.get_logger().warn(
                    f"waiting {self._told - self._since:.0f} s for subscribers: " + ", ".join(short))
        return self.ready


def diagnostic(name: str, level: bytes, message: str, values: dict[str, Any], stamp_msg: Time) -> Any:
    """A one-status ``DiagnosticArray`` (name ``sccdc/<node>``, values as text)."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    status = DiagnosticStatus(level=level, name=f"sccdc/{name}", message=message, hardware_id="sccdc")
    status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
    arr = DiagnosticArray()
    arr.header.stamp = stamp_msg
    arr.status = [status]
    return arr


def gate_level(*gates: Any) -> tuple[bytes, str]:
    """WARN with the last reason when any gate rejected something, else OK."""
    from diagnostic_msgs.msg import DiagnosticStatus

    bad = [g for g in gates if g.counters.rejected_total]
    if bad:
        return DiagnosticStatus.WARN, "rejected input: " + bad[-1].last_reason
    return DiagnosticStatus.OK, "inputs valid"


def stamp_ns(msg: Any) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def stamp(t_s: float) -> Time:
    """``builtin_interfaces/Time`` of a sim time in seconds (nanosecond rounding)."""
    ns = round(t_s * 1e9)
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def all_finite(values: Any) -> bool:
    return all(-math.inf < v < math.inf for v in values)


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
        from rclpy.experimental import EventsExecutor

        return EventsExecutor()
    return SingleThreadedExecutor()


def spin_nodes(
    makes: list[Callable[[], Node]],
    args: list[str] | None = None,
    finished: Callable[[list[Node]], bool] | None = None,
    executor_kind: str | None = None,
) -> int:
    """The Jazzy ``main()`` of demo_nodes_py for one or several nodes on one executor.

    Init, spin until SIGINT/SIGTERM (or ``finished(nodes)``), then let nodes with a
    ``drain`` record what is still in flight; on the way out every node's ``close()`` runs
    and ``exit_code()`` counts. A configuration error exits 2.
    """
    # Our own signal handlers instead of rclpy's: rclpy's shuts the context down at once,
    # so what close() logs could not reach /rosout ("publisher's context is invalid").
    # Ours only ask the loop to stop; it ends between callbacks, as rclpy's does.
    stop: list[int] = []
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda sig, _frame: stop.append(sig))
    nodes: list[Node] = []
    code = 0
    done = finished or (lambda _: False)
    executor: Any = None
    try:
        executor = make_executor(executor_kind)
        for make in makes:
            nodes.append(make())
            executor.add_node(nodes[-1])
        # spin_once in a loop: EventsExecutor.spin() fired no timer and ignored SIGINT and
        # SIGTERM here (rclpy 7.1.6); spin_once does both
        executor_errors = 0
        while rclpy.ok() and not stop and not done(nodes):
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
                code = 4
        if done(nodes):
            for node in nodes:
                drain = getattr(node, "drain", None)
                if drain is not None:
                    drain(lambda: executor.spin_once(timeout_sec=0.02))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ConfigError as exc:
        print(f"config error: {exc}", file=sys.stderr, flush=True)
        code = 2
    finally:
        for node in nodes:
            closer = getattr(node, "close", None)
            if closer is not None:
                closer()
            exit_code = getattr(node, "exit_code", None)
            code = code or (exit_code() if exit_code is not None else 0)
        if stop:
            # what close() had to say is out; after a signal, tear down in the order rclpy's
            # own handler did (context first), which the many runs before this change used
            rclpy.try_shutdown()
        for node in nodes:
            if executor is not None:
                executor.remove_node(node)  # detached first: destroying an attached node can hang
            node.destroy_node()
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        rclpy.try_shutdown()
    return code


def run(make: Callable[[], Node], args: list[str] | None = None) -> int:
    """``main()`` of a single-node executable."""
    return spin_nodes([make], args)
