"""The example YAML: one schema, declared once, read by the nodes and by the offline tools.

Files use the ROS 2 params-file layout (``<node name>: {ros__parameters: {...}}``, with
``/**`` for parameters every node shares). Nested mappings flatten to dotted names
(``sccdc: {k: [...]}`` is the parameter ``sccdc.k``), exactly as rclpy does, so the
name a user passes to ``--set`` is the name a node declares.

Every parameter is declared in :data:`SCHEMA` with its type, description, range and
default (a default may be derived from other parameters, e.g. ``eso.xhat0 = plant.x0``).
:func:`validate` checks every value at configuration time, naming the parameter, the
value and the valid range, and builds the frozen, typed views of :class:`Config`
(``cfg.sccdc.L``, ``cfg.watchdog.deadline_s``) that the rest of the code reads; the run
loops do no structural checking.

YAML is read with budgets (:func:`load_yaml`): a file size cap, a bound on the number of
nodes after alias expansion (an "alias bomb" of a few hundred bytes otherwise expands to
gigabytes), a nesting depth, no recursive aliases, and no duplicate keys (YAML's
last-wins would silently drop the first value).
"""

from __future__ import annotations

import difflib
import json
import math
import re
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Literal, TypeVar, cast, get_args

import yaml

from .errors import ConfigError

LawName = Literal["sccdc", "fnrcdc", "flc", "rfc", "pi"]
EsoKind = Literal["none", "eso2", "eso3"]
Backend = Literal["python", "native"]
TimingMode = Literal["lockstep", "realtime"]
SafeMode = Literal["hold", "zero"]
Storage = Literal["mcap", "sqlite3"]
Engine = Literal["model", "mujoco"]
StateInterface = Literal["sccdc", "joint_state"]
CommandInterface = Literal["sccdc", "float64_multi_array"]
JointField = Literal["position", "velocity", "effort"]
AppliedSource = Literal["command", "effort"]
Kind = Literal["double", "integer", "string", "bool", "double_array", "string_array"]

LAWS: tuple[LawName, ...] = get_args(LawName)
ESO_KINDS: tuple[EsoKind, ...] = get_args(EsoKind)

#: the largest plant order whose law is built (derived and compiled) within 60 s and 2 GiB
#: on the project's 2-core machine: the chain of order 7 takes 4.9 s and 0.57 GiB, order 8
#: 47.6 s and 3.8 GiB (1.2 million DAG nodes: the DAG grows 5-8x per order); bench/perf.py,
#: section 2, measures it
MAX_ORDER = 7

#: YAML budgets (see the module docstring)
MAX_CONFIG_BYTES = 1 << 20
MAX_YAML_NODES = 100_000
MAX_YAML_DEPTH = 32
#: the longest ``--set`` value accepted
MAX_OVERRIDE_CHARS = 100_000


@dataclass(frozen=True, kw_only=True)
class Param:
    """Declaration of one parameter.

    ``length`` is ``"n"`` for one value per state channel, an int for a fixed length, or
    None for scalars. ``lo``/``hi`` bound every element (inclusive unless ``lo_open``);
    ``choices`` restricts strings. ``default`` is a fixed default; ``derived`` computes
    one from the other (already validated) parameters. An optional parameter without
    either is unset (e.g. ``plant.u_max``: no actuator limit). ``expression`` strings
    accept a number too (``--set reference.x1d=0``).
    """

    name: str
    kind: Kind
    description: str
    lo: float = -math.inf
    hi: float = math.inf
    lo_open: bool = False
    length: Literal["n"] | int | None = None
    default: Any = None
    derived: Callable[[Mapping[str, Any]], Any] | None = None
    required: bool = False
    read_only: bool = False
    choices: tuple[str, ...] = ()
    expression: bool = False

    def range_text(self) -> str:
        if self.choices:
            return "one of " + ", ".join(self.choices)
        if self.kind in ("string", "string_array", "bool"):
            return "an expression" if self.expression else self.kind
        left = "(" if self.lo_open else "["
        return f"{left}{self.lo:g}, {self.hi:g}]"


def _zeros(p: Mapping[str, Any]) -> tuple[float, ...]:
    return (0.0,) * int(p["plant.order"])


#: every parameter of an example, declared once (``plant.constants.*`` is a pattern)
SCHEMA: tuple[Param, ...] = (
    Param(name="dt_s", kind="double", lo=1e-7, hi=1.0, lo_open=True, required=True,
          description="control period: ESO and law sampled, input held (ZOH) [s]"),
    Param(name="duration_s", kind="double", lo=1e-6, hi=1e6, lo_open=True, required=True,
          description="length of a run [s]"),
    Param(name="plant.order", kind="integer", lo=1, hi=MAX_ORDER, required=True, read_only=True,
          description=f"plant order n (number of states); at most {MAX_ORDER}, the order whose law "
                      "derives within 60 s and 2 GiB on a 2-core machine"),
    Param(name="plant.mu", kind="string_array", length="n", required=True, read_only=True, expression=True,
          description="mu_i(x1..xi) of eq. (1): gain on x_{i+1} (on u for i = n)"),
    Param(name="plant.G", kind="string_array", length="n", required=True, read_only=True, expression=True,
          description="G_i(x1..xi) of eq. (1): known drift of channel i"),
    Param(name="plant.delta", kind="string_array", length="n", required=True, read_only=True, expression=True,
          description="Delta_i(x, t) of eq. (1): true lumped disturbance (simulation only, unknown to the "
                      "controller)"),
    Param(name="plant.x0", kind="double_array", lo=-1e9, hi=1e9, length="n", required=True,
          description="initial state x(0) [state units]"),
    Param(name="plant.k_c", kind="double_array", lo=0.0, hi=1e12, lo_open=True, length="n", required=True,
          description="state constraints |x_i| <= k_ci [state units]"),
    Param(name="plant.units", kind="string_array", length="n", derived=lambda p: ("",) * int(p["plant.order"]),
          description="unit of each state, for figures (empty: dimensionless)"),
    Param(name="plant.substeps", kind="integer", lo=1, hi=10000, default=4,
          description="RK4 steps of the continuous plant per control period"),
    Param(name="plant.u_max", kind="double", lo=0.0, hi=1e12, lo_open=True,
          description="actuator limit |u| <= u_max, applied by the plant (unset: unlimited, as in the paper)"),
    Param(name="plant.du_max", kind="double", lo=0.0, hi=1e15, lo_open=True,
          description="actuator rate limit |du/dt| <= du_max [input units/s] (unset: unlimited)"),
    Param(name="plant.noise_std", kind="double_array", lo=0.0, hi=1e9, length="n", derived=_zeros,
          description="standard deviation of the white measurement noise on each x_i [state units]; the "
                      "observer and the law see x + noise, the metrics the true x"),
    Param(name="plant.noise_seed", kind="integer", lo=0, hi=2**32 - 1, default=0,
          description="seed of the measurement noise"),
    Param(name="plant.engine", kind="string", choices=get_args(Engine), default="model", read_only=True,
          description="the true plant: model = eq. (1) with plant.delta (RK4), mujoco = the MJCF model of "
                      "plant.mjcf stepped by MuJoCo (its joints mapped to x by interface.joints/fields/scale)"),
    Param(name="plant.mjcf", kind="string", default="", read_only=True,
          description="plant.engine mujoco: the MJCF model file, relative to the params file's folder; its "
                      "option timestep must divide dt_s"),
    Param(name="plant.actuator", kind="string", default="", read_only=True,
          description="plant.engine mujoco: the motor actuator u drives (empty: the model's only actuator); its "
                      "ctrlrange must be +-plant.u_max"),
    Param(name="interface.state", kind="string", choices=get_args(StateInterface), default="sccdc", read_only=True,
          description="where the ESO and the controller read the state: sccdc = plant/state (sccdc_msgs/PlantState), "
                      "joint_state = joint_states (sensor_msgs/JointState, as ros2_control's joint_state_broadcaster "
                      "publishes), mapped by interface.joints/fields/scale"),
    Param(name="interface.command", kind="string", choices=get_args(CommandInterface), default="sccdc",
          read_only=True,
          description="where the controller sends u: sccdc = controller/command (sccdc_msgs/ControlCommand), "
                      "float64_multi_array = effort_controller/commands (std_msgs/Float64MultiArray, a forward "
                      "command controller's input)"),
    Param(name="interface.joints", kind="string_array", length="n", derived=lambda p: ("",) * int(p["plant.order"]),
          read_only=True, description="joint_state interface and mujoco engine: the joint each x_i is a field of"),
    Param(name="interface.fields", kind="string_array", length="n", choices=get_args(JointField),
          derived=lambda p: ("position",) * int(p["plant.order"]), read_only=True,
          description="the JointState field each x_i is: position, velocity or effort of its joint"),
    Param(name="interface.scale", kind="double_array", lo=0.0, hi=1e9, lo_open=True, length="n",
          derived=lambda p: (1.0,) * int(p["plant.order"]), read_only=True,
          description="x_i = scale_i * field (e.g. a gear ratio, or rad -> deg); the field is x_i / scale_i"),
    Param(name="interface.applied", kind="string", choices=get_args(AppliedSource), default="command",
          read_only=True,
          description="joint_state interface: the input the ESO assumes applied, command = our own last command "
                      "through the actuator model (plant.u_max, plant.du_max), effort = the effort the plant reports "
                      "for interface.effort_joint"),
    Param(name="interface.effort_joint", kind="string", default="", read_only=True,
          description="interface.applied effort: the joint whose JointState effort is the applied u"),
    Param(name="interface.command_size", kind="integer", lo=1, hi=1024, default=1, read_only=True,
          description="float64_multi_array: values per command (the forward controller's joints); u goes to "
                      "interface.command_index, 0 to the others"),
    Param(name="interface.command_index", kind="integer", lo=0, hi=1023, default=0, read_only=True,
          description="float64_multi_array: the index of u in the command's data"),
    Param(name="reference.x1d", kind="string", required=True, read_only=True, expression=True,
          description="desired output trajectory x1d(t), an expression in t"),
    Param(name="reference.fade_s", kind="double", lo=0.0, hi=1e6, default=0.0, read_only=True,
          description="smooth start: x1d is multiplied by a ramp rising over fade_s whose first n "
                      "derivatives vanish at t = 0 (0: off) [s]"),
    Param(name="eso.kind", kind="string_array", length="n", choices=ESO_KINDS, required=True, read_only=True,
          description="observer per channel: eso2 = eq. (4), eso3 = position-only eq. (34) (uses x_{i-1}), none"),
    Param(name="eso.omega", kind="double_array", lo=0.0, hi=1e7, length="n", required=True,
          description="observer bandwidth omega_i (0 for channels without ESO) [rad/s]"),
    Param(name="eso.l", kind="double_array", lo=0.0, hi=1e4, lo_open=True, length=2, default=(2.0, 1.0),
          description="l1, l2 of the Hurwitz polynomial s^2 + l1 s + l2 (eso2)"),
    Param(name="eso.l_position", kind="double_array", lo=0.0, hi=1e4, lo_open=True, length=3,
          default=(3.0, 3.0, 1.0),
          description="l1, l2, l3 of the Hurwitz polynomial s^3 + l1 s^2 + l2 s + l3 (eso3)"),
    Param(name="eso.xhat0", kind="double_array", lo=-1e9, hi=1e9, length="n", derived=lambda p: p["plant.x0"],
          description="initial state estimates x_hat_i(0) (default: x(0)) [state units]"),
    Param(name="eso.xe0", kind="double_array", lo=-1e9, hi=1e9, length="n", derived=_zeros,
          description="initial disturbance estimates xe_hat_i(0) (default: 0)"),
    Param(name="eso.innovation_limit", kind="double_array", lo=0.0, hi=1e12, lo_open=True, length="n",
          derived=lambda p: tuple(0.05 * k for k in p["plant.k_c"]),
          description="controller: observer health; |x_i - x_hat_i| beyond this (default 0.05 k_ci) means the "
                      "observer diverges, and the controller falls back to FLC (no disturbance compensation)"),
    Param(name="controller.law", kind="string", choices=LAWS, default="sccdc",
          description="control law the controller runs"),
    Param(name="controller.backend", kind="string", choices=get_args(Backend), default="python", read_only=True,
          description="how the derived law is evaluated: python (generated straight-line Python) or native "
                      "(the same program compiled as C, bitwise equal, needs a C compiler)"),
    Param(name="sccdc.k", kind="double_array", lo=0.0, hi=1e9, lo_open=True, length="n", required=True,
          description="SCCDC feedback gains k_i of eqs. (10), (14), (21)"),
    Param(name="sccdc.b", kind="double_array", lo=0.0, hi=1e9, lo_open=True, length="n", required=True,
          description="SCCDC BLF weights b_i of eqs. (8), (12), (19)"),
    Param(name="sccdc.L", kind="double_array", lo=0.0, hi=1e12, lo_open=True, length="n", required=True,
          description="SCCDC barriers L_i on z_i [state units]"),
    Param(name="fnrcdc.k", kind="double_array", lo=0.0, hi=1e9, lo_open=True, length="n", required=True,
          description="FNRCDC feedback gains k_i"),
    Param(name="flc.k", kind="double_array", lo=0.0, hi=1e9, lo_open=True, length="n", required=True,
          description="FLC feedback gains k_i"),
    Param(name="rfc.k", kind="double_array", lo=0.0, hi=1e9, lo_open=True, length="n", required=True,
          description="RFC linear feedback gains k_i"),
    Param(name="pi.kp", kind="double", lo=0.0, hi=1e9, default=0.0,
          description="PI proportional gain on e = x1d - x1"),
    Param(name="pi.ki", kind="double", lo=0.0, hi=1e9, default=0.0,
          description="PI integral gain on e = x1d - x1"),
    # -- the ROS stack (ignored by the offline tools) ---------------------------------
    Param(name="timing.mode", kind="string", choices=get_args(TimingMode), default="lockstep",
          description="lockstep: the plant advances one dt_s per command, publishing /clock (deterministic); "
                      "realtime: the plant integrates on a wall-clock timer of period dt_s"),
    Param(name="realtime.cpu_plant", kind="integer", lo=-1, hi=4095, default=-1, read_only=True,
          description="the CPU the plant's process is pinned to, every thread of it (-1: not pinned); a process "
                      "holding several nodes takes the control CPU if it runs the ESO or the controller"),
    Param(name="realtime.cpu_control", kind="integer", lo=-1, hi=4095, default=-1, read_only=True,
          description="the CPU of the ESO's and the controller's process (-1: not pinned)"),
    Param(name="realtime.cpu_recorder", kind="integer", lo=-1, hi=4095, default=-1, read_only=True,
          description="the CPU of the recorder's process (-1: not pinned); on two CPUs leave it unpinned: it is "
                      "the stack's largest CPU user, and on the plant's CPU it starves behind the plant's "
                      "SCHED_FIFO threads"),
    Param(name="realtime.fifo_priority", kind="integer", lo=0, hi=99, default=0, read_only=True,
          description="SCHED_FIFO priority of the loop thread of the plant's and the control process, their other "
                      "threads (DDS) one below (0: the normal scheduler); needs CAP_SYS_NICE or an rtprio limit, "
                      "refused with exit 2 where not permitted"),
    Param(name="realtime.cpu_dma_latency_us", kind="integer", lo=-1, hi=1_000_000, default=-1, read_only=True,
          description="a PM QoS request the plant's and the control process hold while they run, as cyclictest "
                      "does (/dev/cpu_dma_latency): no CPU enters an idle state whose exit takes longer than this; "
                      "0 keeps an idle CPU polling instead of halting (on the project's VM the first work after a halt "
                      "ran 10-20x slower: README, Performance); system-wide while held, it costs power; needs "
                      "write access to the device (root), refused with exit 2 where not permitted (-1: untouched)"),
    Param(name="realtime.queue_depth", kind="integer", lo=1, hi=100_000, default=100, read_only=True,
          description="in real time, the samples each stack publisher keeps for a reader that lags (KEEP_LAST): "
                      "a reader further behind loses the oldest, which its sequence audit counts, instead of "
                      "blocking the loop (KEEP_ALL blocks a publish for up to 100 ms, then fails it); a deep "
                      "history costs the loop itself (docs/performance.md runs 1000 beside the default)"),
    Param(name="realtime.recorder_depth", kind="integer", lo=1, hi=1_000_000, default=10_000, read_only=True,
          description="in real time, the samples each of the recorder's subscriptions keeps; they are best effort "
                      "there, so a recorder that lags never makes a loop publisher repair what it missed (its "
                      "sequence audit counts what it lost)"),
    Param(name="realtime.input_depth", kind="integer", lo=1, hi=100_000, default=1, read_only=True,
          description="in real time, the samples the ESO's and the controller's input subscriptions keep: 1 acts "
                      "on the newest sample, and a backlog after a stall is dropped (the ESO steps across the gap, "
                      "counted as one) instead of answered sample by stale sample, each a period late"),
    Param(name="compose.handoff", kind="bool", default=False, read_only=True,
          description="the ESO and the controller share a process, and the controller is handed each sample and "
                      "its estimate by call instead of by topic (sccdc run sets it where they share one; sccdc run "
                      "--handoff topic keeps the topics); the plant then expects one stack reader of its state. "
                      "With the plant in that process too, in lockstep and without a supervisor, the ESO takes "
                      "the plant's state and the plant the controller's command by call as well"),
    Param(name="lockstep.retry_s", kind="double", lo=1e-3, hi=60.0, default=0.5,
          description="wall time without a command before the plant re-sends its state [s]"),
    Param(name="lockstep.wait", kind="bool", default=True,
          description="each node publishes its first sample only once every publisher of it is matched with its "
                      "expected subscribers (plant, ESO, controller, and the recorder when lockstep.recorder), and "
                      "the plant once the recorder has latched recorder/ready (each of its readers matched)"),
    Param(name="lockstep.recorder", kind="bool", default=False,
          description="a recorder subscribes to every stack topic (in either timing mode): the nodes wait for it"),
    Param(name="bag.path", kind="string", default="",
          description="recorder: directory of the bag to write (must not exist)"),
    Param(name="bag.storage", kind="string", choices=get_args(Storage), default="mcap",
          description="recorder: rosbag2 storage format"),
    Param(name="bag.split_s", kind="double", lo=1e-3, hi=1e9, default=1.0,
          description="recorder: length of one bag split, in the bag's time base [s]"),
    Param(name="bag.take_period_s", kind="double", lo=0.0, hi=1.0, default=0.01, read_only=True,
          description="recorder: how often it takes what reached its subscriptions, in wall time [s]; 0 takes "
                      "each message as it arrives, one wake-up each (those wake-ups were half of its CPU in "
                      "lockstep, CPU the loop shares: docs/performance.md). In real time a taken message's log "
                      "time is the middleware's receive stamp; with 0, the clock when its callback runs"),
    Param(name="bag.expect_samples", kind="integer", lo=0, hi=10**12, derived=lambda p: 0,
          description="recorder: stop once this many plant samples (and what answers them) are recorded; 0: "
                      "run until stopped (the launch file sets duration_s / dt_s + 1)"),
    Param(name="report.first_figure", kind="integer", lo=1, hi=999, default=1,
          description="number of the first figure of compare/report (the paper's numbering: 1 for Example 1, "
                      "8 for Example 2)"),
    Param(name="sweep.duration_s", kind="double", lo=1e-6, hi=1e6, lo_open=True, derived=lambda p: p["duration_s"],
          description="sweep: length of each run [s] (default: duration_s)"),
    Param(name="sweep.x0_lo", kind="double_array", lo=-1e9, hi=1e9, length="n", derived=lambda p: p["plant.x0"],
          description="sweep: lower corner of the box initial states are drawn from"),
    Param(name="sweep.x0_hi", kind="double_array", lo=-1e9, hi=1e9, length="n", derived=lambda p: p["plant.x0"],
          description="sweep: upper corner of the box initial states are drawn from"),
    Param(name="sweep.xe0_lo", kind="double_array", lo=-1e9, hi=1e9, length="n", derived=_zeros,
          description="sweep: lower bound of the initial disturbance-estimate error"),
    Param(name="sweep.xe0_hi", kind="double_array", lo=-1e9, hi=1e9, length="n", derived=_zeros,
          description="sweep: upper bound of the initial disturbance-estimate error"),
    Param(name="sweep.mass_scale", kind="double_array", lo=0.0, hi=100.0, lo_open=True, length=2,
          default=(1.0, 1.0),
          description="sweep, plant.engine mujoco: [lo, hi] of the factor every body's mass and inertia of the "
                      "MJCF is drawn with (the truth's mismatch; the controller keeps its nominal model)"),
    Param(name="supervisor.enabled", kind="bool", default=False,
          description="a safety supervisor runs: plant and controller honour its stop (from exactly one "
                      "publisher), and in lockstep it subscribes to the plant state"),
    Param(name="supervisor.margin", kind="double", lo=0.0, hi=0.99, default=0.0,
          description="safety supervisor: trip once some |x_i| > (1 - margin) k_ci (0: at the constraint itself)"),
    Param(name="watchdog.deadline_periods", kind="double", lo=1.0, hi=1e6, default=10.0,
          description="controller, real time: plant/state and eso/estimate are stale after this many periods "
                      "without a sample (the deadline QoS of both topics, offered by their publishers)"),
    Param(name="watchdog.max_age_periods", kind="double", lo=0.0, hi=1e6, default=10.0,
          description="controller, real time: a state stamped more than this many periods before its arrival is "
                      "stale (stamps are the plant's wall clock: needs synchronized clocks across hosts); 0 disables"),
    Param(name="watchdog.lease_s", kind="double", lo=1e-3, hi=3600.0, default=0.5,
          description="liveliness lease of plant/state and eso/estimate (AUTOMATIC): a publisher silent for this "
                      "long, e.g. a frozen or killed process, has lost liveliness [s]"),
    Param(name="watchdog.safe_mode", kind="string", choices=get_args(SafeMode), default="hold",
          description="command while the inputs are stale or a source is untrusted; hold = the last command the "
                      "law computed from trusted, fresh data, zero = u = 0 (the real-time plant also applies u = 0 "
                      "when commands stop for watchdog.deadline_periods, as a drive's command timeout would)"),
    Param(name="watchdog.recover_samples", kind="integer", lo=1, hi=10**6, default=10,
          description="controller: fresh samples with no stale event among them before leaving safe mode (then "
                      "the feasibility check at the current sample must pass too)"),
    Param(name="watchdog.recover_z_fraction", kind="double", lo=0.0, hi=1.0, lo_open=True, default=0.5,
          description="controller: leave safe mode only where every |z_i| <= this fraction of L_i (the BLF gain "
                      "1/(L_i^2 - z_i^2) is moderate there)"),
    Param(name="input_gate.max_abs", kind="double", lo=1.0, hi=1e300, default=1e9,
          description="input gate: largest magnitude accepted in any incoming value"),
    Param(name="sources.expected_publishers", kind="integer", lo=0, hi=64, default=1,
          description="every node acts on an input topic only while it has exactly this many publishers (a "
                      "second one is a forged source); 0 disables the check"),
    Param(name="sources.match_lag_s", kind="double", lo=0.0, hi=10.0, default=0.2, read_only=True,
          description="longest spell of messages on an input whose reader still counts no publisher (the "
                      "middleware delivered before it counted the match) that a node withholds as a match under "
                      "way; longer, it is an untrusted source [s]; 0: every such message opens an episode"),
    Param(name="diagnostics.period_s", kind="double", lo=1e-4, hi=1e3, default=0.1,
          description="sim-time period of the nodes' /diagnostics [s]"),
    Param(name="diagnostics.warn_margin", kind="double", lo=0.0, hi=1.0, default=0.05,
          description="controller: WARN when a margin k_ci - |x_i| falls below this fraction of k_ci"),
)

CONSTANT_PREFIX = "plant.constants."
CONSTANT_PARAM = Param(
    name="plant.constants.<name>", kind="double", lo=-1e12, hi=1e12, read_only=True,
    description="named plant constant usable in plant expressions",
)
SWEEP_CONSTANT_PREFIX = "sweep.constants."
SWEEP_CONSTANT_PARAM = Param(
    name="sweep.constants.<name>", kind="double_array", lo=-1e12, hi=1e12, length=2,
    description="sweep: [lo, hi] the true plant's constant <name> is drawn from (the controller keeps the nominal)",
)
PATTERNS = (CONSTANT_PARAM, SWEEP_CONSTANT_PARAM)
_BY_NAME = {p.name: p for p in SCHEMA}
_IDENT = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,63}")
_RESERVED = {"t", "pi", "e", "u"}


def declaration(name: str) -> Param:
    """The declaration of parameter ``name`` (``plant.constants.m`` matches the pattern)."""
    if name in _BY_NAME:
        return _BY_NAME[name]
    if name.startswith(CONSTANT_PREFIX):
        return CONSTANT_PARAM
    if name.startswith(SWEEP_CONSTANT_PREFIX):
        return SWEEP_CONSTANT_PARAM
    close = difflib.get_close_matches(name, list(_BY_NAME), n=3)
    hint = f"; did you mean {', '.join(close)}?" if close else ""
    raise ConfigError(f"unknown parameter {name[:200]!r}{hint}")


# ------------------------------------------------------------------------------------
# YAML with budgets
# ------------------------------------------------------------------------------------
class _Loader(yaml.SafeLoader):
    """Safe YAML that reads a scalar as rcl's parameter parser reads it.

    The nodes take their values from rcl's parser (``--params-file``), the offline tools from
    this one, and a scalar that the two typed differently would run a different loop offline.
    PyYAML follows YAML 1.1: it reads ``1e-6`` (an exponent without a dot) as a string, and
    ``1:30`` (sexagesimal, 90), ``1_000``, ``0b101`` as integers and ``2026-12-19`` as a date,
    where rcl reads a number in ``1e-6`` and strings in the others. Here the numbers are rcl's:
    integers in decimal, octal (``010``) or hexadecimal, floats as ``strtod`` reads them
    (decimal, hexadecimal ``0x1p3``, ``inf``, ``nan``) and YAML's ``.inf``/``.nan``; booleans
    add rcl's ``y``/``n``; no timestamps. (``null`` and ``~`` stay None, where rcl reads strings.)
    """


# the resolvers PyYAML keeps per first character, less the ones replaced below
_Loader.yaml_implicit_resolvers = {
    first: [(tag, rx) for tag, rx in resolvers
            if tag not in ("tag:yaml.org,2002:int", "tag:yaml.org,2002:float", "tag:yaml.org,2002:timestamp")]
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()}
_Loader.add_implicit_resolver("tag:yaml.org,2002:bool", re.compile(r"^(?:y|Y|n|N)$"), list("yYnN"))
# integers before floats: "010" is both, and rcl's strtoll takes it first (8, octal)
_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:int", re.compile(r"^[-+]?(?:0|[1-9][0-9]*|0[0-7]+|0[xX][0-9a-fA-F]+)$"),
    list("-+0123456789"))
_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^(?:[-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][-+]?[0-9]+)?"  # decimal
               r"|[-+]?0[xX](?:[0-9a-fA-F]+(?:\.[0-9a-fA-F]*)?|\.[0-9a-fA-F]+)(?:[pP][-+]?[0-9]+)?"  # strtod's hex
               r"|[-+]?(?:[iI][nN][fF](?:[iI][nN][iI][tT][yY])?|[nN][aA][nN])"  # strtod's words
               r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$"),  # YAML's
    list("-+0123456789.iInN"))


def _strtod(text: str) -> float | str:
    """``text`` as rcl reads a number with ``strtod``: a float, or ``text`` itself where it is out of range.

    rcl keeps a scalar as a string where ``strtod`` reports ERANGE: beyond the doubles
    (``1e99999``), or a nonzero number that rounds to zero or below the normal doubles
    (``1e-400``, ``1e-310``; a hexadecimal one only where it rounds to zero).
    """
    body = text.lstrip("+-")
    if body[:1] == "." and body[1:2].isalpha():  # YAML's .inf and .nan: Python's float reads inf and nan
        return float(text.replace(".", "", 1))
    if body[:1].isalpha():  # strtod's inf, infinity, nan
        return float(text)
    hexadecimal = body[:2] in ("0x", "0X")
    try:
        value = float.fromhex(text) if hexadecimal else float(text)
    except OverflowError:
        return text
    mantissa = body[2:].split("p")[0].split("P")[0] if hexadecimal else body.split("e")[0].split("E")[0]
    nonzero = any(c not in "0." for c in mantissa)
    if math.isinf(value) or (nonzero and (value == 0.0 or (not hexadecimal and abs(value) < sys.float_info.min))):
        return text
    return value


def _construct_int(loader: yaml.SafeLoader, node: yaml.Node) -> int | float | str:
    text = str(loader.construct_scalar(node))  # type: ignore[arg-type]
    sign, digits = (-1, text[1:]) if text[0] == "-" else (1, text.lstrip("+"))
    # beyond int64 rcl's strtoll gives up and strtod reads the text (an octal one as decimal);
    # the length check first keeps int() from Python's limit on long decimal strings
    if len(digits) <= 25:
        if digits[:2] in ("0x", "0X"):
            value = sign * int(digits[2:], 16)
        else:
            value = sign * int(digits, 8 if len(digits) > 1 and digits[0] == "0" else 10)
        if -(2**63) <= value < 2**63:
            return value
    return _strtod(text)


def _construct_float(loader: yaml.SafeLoader, node: yaml.Node) -> float | str:
    return _strtod(str(loader.construct_scalar(node)))  # type: ignore[arg-type]


def _construct_bool(loader: yaml.SafeLoader, node: yaml.Node) -> bool:
    return str(loader.construct_scalar(node)).lower() in ("y", "yes", "true", "on")  # type: ignore[arg-type]


_Loader.add_constructor("tag:yaml.org,2002:int", _construct_int)
_Loader.add_constructor("tag:yaml.org,2002:bool", _construct_bool)
_Loader.add_constructor("tag:yaml.org,2002:float", _construct_float)


class _Dumper(yaml.SafeDumper):
    """Safe YAML that writes what :class:`_Loader` (and rcl) read back as written.

    The emitter writes a string plain only where its resolvers read it back as a string;
    SafeDumper's are YAML 1.1's, so it wrote ``1e3`` or ``y`` plain, which are read as a
    number and a boolean here. With the loader's resolvers such strings are quoted.
    """


# the same dict, not a copy: what the loader reads as another type, the dumper must quote
_Dumper.yaml_implicit_resolvers = _Loader.yaml_implicit_resolvers


def dump_yaml(doc: Any) -> str:
    """``doc`` as block YAML (lists in flow style) that :func:`load_yaml` and rcl read back as ``doc``."""
    return yaml.dump(doc, Dumper=_Dumper, sort_keys=False, default_flow_style=None)


def _check_tree(root: yaml.Node, where: str) -> None:
    """Refuse recursive aliases, duplicate keys, deep nesting and large expansions."""
    sizes: dict[int, int] = {}
    active: set[int] = set()

    def visit(node: yaml.Node, depth: int) -> int:
        key = id(node)
        if key in sizes:
            return sizes[key]
        if key in active:
            raise ConfigError(f"{where}: recursive YAML: an alias at line {node.start_mark.line + 1} refers to "
                              "the node that contains it")
        if depth > MAX_YAML_DEPTH:
            raise ConfigError(f"{where}: YAML nested deeper than {MAX_YAML_DEPTH} levels (line "
                              f"{node.start_mark.line + 1}); a params file needs a few")
        active.add(key)
        total = 1
        if isinstance(node, yaml.MappingNode):
            seen: dict[tuple[str, str], int] = {}
            for k, v in node.value:
                if isinstance(k, yaml.ScalarNode):
                    ident = (k.tag, k.value)
                    if ident in seen:
                        raise ConfigError(
                            f"{where}: duplicate key {k.value[:100]!r} at lines {seen[ident]} and "
                            f"{k.start_mark.line + 1}; YAML would keep only the last value")
                    seen[ident] = k.start_mark.line + 1
                total += visit(k, depth + 1) + visit(v, depth + 1)
        elif isinstance(node, yaml.SequenceNode):
            for v in node.value:
                total += visit(v, depth + 1)
        if total > MAX_YAML_NODES:
            raise ConfigError(f"{where}: YAML expands to more than {MAX_YAML_NODES} nodes (anchors and aliases "
                              "multiply it); refused")
        active.discard(key)
        sizes[key] = total
        return total

    visit(root, 0)


def load_yaml(text: str, where: str) -> Any:
    """Parse YAML text safely within the budgets of this module (see its docstring)."""
    if len(text) > MAX_CONFIG_BYTES:
        raise ConfigError(f"{where}: {len(text)} characters of YAML; the limit is {MAX_CONFIG_BYTES}")
    loader: _Loader | None = None
    try:
        loader = _Loader(text)  # the reader already refuses unprintable characters here
        node = loader.get_single_node()
        if node is None:
            return None
        _check_tree(node, where)
        return loader.construct_document(node)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{where}: not valid YAML: {str(exc)[:500]}") from None
    except RecursionError:
        raise ConfigError(f"{where}: YAML nested too deeply to parse") from None
    finally:
        if loader is not None:
            loader.dispose()


def read_text_file(path: str | Path, what: str, limit: int = MAX_CONFIG_BYTES) -> str:
    """A UTF-8 text file's content, with an error naming the file for every way it can fail."""
    p = Path(path)
    try:
        if p.is_dir():
            raise ConfigError(f"{p}: is a directory; expected a {what}")
        size = p.stat().st_size
        if size > limit:
            raise ConfigError(f"{p}: {size} bytes; a {what} is at most {limit} bytes")
        data = p.read_bytes()
    except FileNotFoundError:
        raise ConfigError(f"{p}: no such {what}") from None
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read the {what}: {exc.strerror or exc}") from None
    if b"\x00" in data:
        raise ConfigError(f"{p}: holds NUL bytes, so it is not a text file (UTF-16 or binary?); expected a "
                          f"UTF-8 {what}")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{p}: not UTF-8 text (byte {exc.start}); expected a UTF-8 {what}") from None


def _flatten(prefix: str, value: Any, out: dict[str, Any], where: str) -> None:
    if isinstance(value, Mapping):
        for key, sub in value.items():
            if not isinstance(key, str):
                raise ConfigError(f"{where}: non-string key {key!r:.100} under {prefix or 'ros__parameters'}")
            _flatten(f"{prefix}.{key}" if prefix else key, sub, out, where)
    else:
        out[prefix] = value


def parse_params_text(text: str, where: str) -> dict[str, Any]:
    """Flat ``{dotted name: raw value}`` of ROS 2 params-file text, merged over its node blocks."""
    doc = load_yaml(text, where)
    if not isinstance(doc, Mapping) or not doc:
        raise ConfigError(f"{where}: expected node blocks such as '/**: {{ros__parameters: ...}}'")
    flat: dict[str, Any] = {}
    for node, block in doc.items():
        if not isinstance(block, Mapping) or set(block) != {"ros__parameters"}:
            raise ConfigError(f"{where}: block {str(node)[:100]!r} must hold exactly one key, ros__parameters")
        part: dict[str, Any] = {}
        _flatten("", block["ros__parameters"], part, where)
        for name, value in part.items():
            if name in flat and flat[name] != value:
                raise ConfigError(f"{where}: parameter {name!r} is set differently in two node blocks")
            flat[name] = value
    return flat


def read_params_file(path: str | Path) -> dict[str, Any]:
    """Flat ``{dotted name: raw value}`` of a ROS 2 params file, merged over its node blocks."""
    return parse_params_text(read_text_file(path, "params file"), str(path))


def set_args(sets: Sequence[str]) -> list[str]:
    """The ``--set NAME=VALUE`` arguments that give ``sets`` again (for a rerun command line)."""
    return [arg for text in sets for arg in ("--set", text)]


def parse_override(text: str) -> tuple[str, Any]:
    """``NAME=VALUE`` of ``--set``, the value parsed as YAML (``[0.1, 2]``, ``3e-4``)."""
    if "=" not in text:
        raise ConfigError(f"--set {text[:200]!r}: expected NAME=VALUE, e.g. sccdc.k=[40,50]")
    name, raw = text.split("=", 1)
    name = name.strip()
    if len(raw) > MAX_OVERRIDE_CHARS:
        raise ConfigError(f"--set {name[:200]}: a value of {len(raw)} characters; at most {MAX_OVERRIDE_CHARS}")
    declaration(name)
    value = load_yaml(raw, f"--set {name}")
    return name, value


# ------------------------------------------------------------------------------------
# validation
# ------------------------------------------------------------------------------------
def _check_number(decl: Param, value: Any, label: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{label} = {value!r:.200}: expected a number in {decl.range_text()}")
    try:
        v = float(value)
    except OverflowError:
        raise ConfigError(f"{label}: an integer of {len(str(abs(value)))} digits is beyond any float; valid "
                          f"range {decl.range_text()}") from None
    if not math.isfinite(v):
        raise ConfigError(f"{label} = {value!r}: not finite; valid range {decl.range_text()}")
    below = v <= decl.lo if decl.lo_open else v < decl.lo
    if below or v > decl.hi:
        raise ConfigError(f"{label} = {value!r} is outside the valid range {decl.range_text()}")
    return v


def _check_string(decl: Param, value: Any, label: str) -> str:
    if decl.expression and isinstance(value, (int, float)) and not isinstance(value, bool):
        _check_number(Param(name=label, kind="double", description=""), value, label)
        return repr(value)
    if not isinstance(value, str):
        raise ConfigError(f"{label} = {value!r:.200}: expected " + ("an expression (text or a number)"
                                                                    if decl.expression else "a string"))
    if decl.choices and value not in decl.choices:
        raise ConfigError(f"{label} = {value[:200]!r}: expected {decl.range_text()}")
    return value


def check_value(decl: Param, name: str, value: Any, n: int | None) -> Any:
    """Validate one value against its declaration; return it normalised (floats, tuples)."""
    kind = decl.kind
    if kind == "double":
        return _check_number(decl, value, name)
    if kind == "integer":
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{name} = {value!r:.200}: expected an integer in {decl.range_text()}")
        _check_number(decl, value, name)
        return int(value)
    if kind == "bool":
        if not isinstance(value, bool):
            raise ConfigError(f"{name} = {value!r:.200}: expected true or false")
        return value
    if kind == "string":
        return _check_string(decl, value, name)
    if not isinstance(value, (list, tuple)):
        raise ConfigError(f"{name} = {value!r:.200}: expected a list")
    want = n if decl.length == "n" else decl.length
    if want is not None and len(value) != want:
        what = f"the plant order n = {n}" if decl.length == "n" else str(want)
        raise ConfigError(f"{name} has {len(value)} elements; expected {what}")
    if kind == "double_array":
        return tuple(_check_number(decl, v, f"{name}[{i}]") for i, v in enumerate(value))
    return tuple(_check_string(decl, v, f"{name}[{i}]") for i, v in enumerate(value))


def validate(raw: Mapping[str, Any], source: str = "<config>") -> dict[str, Any]:
    """Check every raw parameter against :data:`SCHEMA`; fill defaults; return normalised values."""
    for name in raw:
        declaration(name)
    order_raw = raw.get("plant.order")
    if order_raw is None:
        raise ConfigError(f"{source}: missing required parameter 'plant.order'")
    n = check_value(_BY_NAME["plant.order"], "plant.order", order_raw, None)
    out: dict[str, Any] = {}
    derived: list[Param] = []
    for decl in SCHEMA:
        if decl.name in raw and raw[decl.name] is not None:
            out[decl.name] = check_value(decl, decl.name, raw[decl.name], n)
        elif decl.required:
            raise ConfigError(f"{source}: missing required parameter {decl.name!r} ({decl.description})")
        elif decl.default is not None:
            out[decl.name] = check_value(decl, decl.name, decl.default, n)
        elif decl.derived is not None:
            derived.append(decl)
    for decl in derived:  # from values validated above
        out[decl.name] = check_value(decl, decl.name, decl.derived(out), n)  # type: ignore[misc]
    for name, value in raw.items():
        if name.startswith(CONSTANT_PREFIX):
            short = name[len(CONSTANT_PREFIX):]
            if not _IDENT.fullmatch(short) or short in _RESERVED or re.fullmatch(r"x\d+", short):
                raise ConfigError(f"{name[:200]!r}: constant names must be identifiers of at most 64 "
                                  "characters other than t, u, pi, e and x1..xn")
            out[name] = check_value(CONSTANT_PARAM, name, value, n)
        elif name.startswith(SWEEP_CONSTANT_PREFIX):
            short = name[len(SWEEP_CONSTANT_PREFIX):]
            if CONSTANT_PREFIX + short not in raw:
                raise ConfigError(f"{name[:200]}: {short!r} is not a plant constant (plant.constants.{short[:64]} "
                                  "is not set); a sweep draws only constants the plant has")
            out[name] = check_value(SWEEP_CONSTANT_PARAM, name, value, n)
    _check_interface(out, source)
    _check_recorder(out, source)
    return out


def _check_recorder(p: Mapping[str, Any], source: str) -> None:
    """In real time the recorder's best-effort history must hold what arrives between two takes, twice over."""
    take_s = p["bag.take_period_s"]
    if p["timing.mode"] != "realtime" or take_s == 0:
        return
    need = 2 * math.ceil(take_s / p["dt_s"] - 1e-9)
    if p["realtime.recorder_depth"] < need:
        raise ConfigError(
            f"{source}: realtime.recorder_depth = {p['realtime.recorder_depth']} holds fewer samples than reach "
            f"the recorder in two of its takes (bag.take_period_s = {take_s:g} s at dt_s = {p['dt_s']:g} s: "
            f"{need}); the best-effort recorder would lose the rest. Valid: realtime.recorder_depth >= {need}, "
            f"or bag.take_period_s <= {p['realtime.recorder_depth'] // 2 * p['dt_s']:g} (0 takes each message "
            "as it arrives)")


def _check_interface(p: Mapping[str, Any], source: str) -> None:
    """What the interfaces and the MuJoCo engine need of one another (each error names its parameter)."""
    joints = p["interface.joints"]
    mapped = p["interface.state"] == "joint_state" or p["plant.engine"] == "mujoco"
    if mapped:
        why = "interface.state is joint_state" if p["interface.state"] == "joint_state" else "plant.engine is mujoco"
        for i, name in enumerate(joints):
            if not name.strip():
                raise ConfigError(f"{source}: interface.joints[{i}] is empty, but {why}: name the joint x{i + 1} is "
                                  f"the {p['interface.fields'][i]} of (one joint name per state, {len(joints)} in all)")
            if len(name) > 256:
                raise ConfigError(f"{source}: interface.joints[{i}] is {len(name)} characters long; at most 256")
    if p["interface.command_index"] >= p["interface.command_size"]:
        raise ConfigError(f"{source}: interface.command_index = {p['interface.command_index']} is not below "
                          f"interface.command_size = {p['interface.command_size']} (valid: 0 to "
                          f"{p['interface.command_size'] - 1})")
    if p["interface.applied"] == "effort":
        if p["interface.state"] != "joint_state":
            raise ConfigError(f"{source}: interface.applied = 'effort' reads the applied input from a JointState; "
                              "it needs interface.state = 'joint_state'")
        if not p["interface.effort_joint"].strip():
            raise ConfigError(f"{source}: interface.applied = 'effort' needs interface.effort_joint, the joint whose "
                              "effort is the applied u")
    if p["plant.engine"] == "mujoco":
        if not p["plant.mjcf"].strip():
            raise ConfigError(f"{source}: plant.engine = 'mujoco' needs plant.mjcf, the MJCF model file")
        bad = [i for i, f in enumerate(p["interface.fields"]) if f == "effort"]
        if bad:
            raise ConfigError(f"{source}: interface.fields[{bad[0]}] = 'effort': the MuJoCo engine's states are "
                              "joint positions and velocities (valid: position, velocity)")


# ------------------------------------------------------------------------------------
# typed views
# ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PlantView:
    order: int
    mu: tuple[str, ...]
    G: tuple[str, ...]
    delta: tuple[str, ...]
    x0: tuple[float, ...]
    k_c: tuple[float, ...]
    units: tuple[str, ...]
    substeps: int
    u_max: float | None
    du_max: float | None
    noise_std: tuple[float, ...]
    noise_seed: int
    engine: Engine
    mjcf: str
    actuator: str
    constants: Mapping[str, float]

    @property
    def limited(self) -> bool:
        """Whether the plant limits its input (amplitude or rate)."""
        return self.u_max is not None or self.du_max is not None


@dataclass(frozen=True)
class ReferenceView:
    x1d: str
    fade_s: float


@dataclass(frozen=True)
class EsoView:
    kind: tuple[EsoKind, ...]
    omega: tuple[float, ...]
    l: tuple[float, ...]  # noqa: E741 - the paper's l1, l2
    l_position: tuple[float, ...]
    xhat0: tuple[float, ...]
    xe0: tuple[float, ...]
    innovation_limit: tuple[float, ...]


@dataclass(frozen=True)
class ControllerView:
    law: LawName
    backend: Backend


@dataclass(frozen=True)
class SccdcGains:
    k: tuple[float, ...]
    b: tuple[float, ...]
    L: tuple[float, ...]


@dataclass(frozen=True)
class FeedbackGains:
    k: tuple[float, ...]


@dataclass(frozen=True)
class PiGains:
    kp: float
    ki: float


@dataclass(frozen=True)
class TimingView:
    mode: TimingMode


@dataclass(frozen=True)
class LockstepView:
    retry_s: float
    wait: bool
    recorder: bool


@dataclass(frozen=True)
class BagView:
    path: str
    storage: Storage
    split_s: float
    expect_samples: int


@dataclass(frozen=True)
class ReportView:
    first_figure: int


@dataclass(frozen=True)
class SweepView:
    duration_s: float
    x0_lo: tuple[float, ...]
    x0_hi: tuple[float, ...]
    xe0_lo: tuple[float, ...]
    xe0_hi: tuple[float, ...]
    mass_scale: tuple[float, ...]
    constants: Mapping[str, tuple[float, float]]


@dataclass(frozen=True)
class InterfaceView:
    state: StateInterface
    command: CommandInterface
    joints: tuple[str, ...]
    fields: tuple[JointField, ...]
    scale: tuple[float, ...]
    applied: AppliedSource
    effort_joint: str
    command_size: int
    command_index: int


@dataclass(frozen=True)
class SupervisorView:
    enabled: bool
    margin: float


@dataclass(frozen=True)
class WatchdogView:
    deadline_periods: float
    max_age_periods: float
    lease_s: float
    safe_mode: SafeMode
    recover_samples: int
    recover_z_fraction: float
    deadline_s: float  # derived: periods x dt_s
    max_age_s: float  # derived; 0: the age check is off


@dataclass(frozen=True)
class InputGateView:
    max_abs: float


@dataclass(frozen=True)
class SourcesView:
    expected_publishers: int
    match_lag_s: float


@dataclass(frozen=True)
class DiagnosticsView:
    period_s: float
    warn_margin: float
    every: int  # derived: samples between two reports


V = TypeVar("V")


def _view(cls: type[V], params: Mapping[str, Any], prefix: str, **derived: Any) -> V:
    kw = {f.name: params.get(f"{prefix}.{f.name}") for f in fields(cls)  # type: ignore[arg-type]
          if f.name not in derived}
    return cls(**kw, **derived)


#: view attribute of :class:`Config` -> the parameter prefix it reads
VIEWS: dict[str, str] = {
    "plant": "plant", "reference": "reference", "eso": "eso", "controller": "controller", "sccdc": "sccdc",
    "fnrcdc": "fnrcdc", "flc": "flc", "rfc": "rfc", "pi": "pi", "timing": "timing", "lockstep": "lockstep",
    "bag": "bag", "report": "report", "sweep": "sweep", "supervisor": "supervisor", "watchdog": "watchdog",
    "input_gate": "input_gate", "sources": "sources", "diagnostics": "diagnostics", "interface": "interface",
}


@dataclass(frozen=True)
class Config:
    """A validated example: flat normalised parameters (what nodes declare) plus typed views."""

    params: Mapping[str, Any]
    source: str = "<config>"
    overrides: tuple[str, ...] = field(default=())
    given_names: frozenset[str] = field(default=frozenset())
    plant: PlantView = field(init=False, repr=False)
    reference: ReferenceView = field(init=False, repr=False)
    eso: EsoView = field(init=False, repr=False)
    controller: ControllerView = field(init=False, repr=False)
    sccdc: SccdcGains = field(init=False, repr=False)
    fnrcdc: FeedbackGains = field(init=False, repr=False)
    flc: FeedbackGains = field(init=False, repr=False)
    rfc: FeedbackGains = field(init=False, repr=False)
    pi: PiGains = field(init=False, repr=False)
    timing: TimingView = field(init=False, repr=False)
    lockstep: LockstepView = field(init=False, repr=False)
    bag: BagView = field(init=False, repr=False)
    report: ReportView = field(init=False, repr=False)
    sweep: SweepView = field(init=False, repr=False)
    supervisor: SupervisorView = field(init=False, repr=False)
    watchdog: WatchdogView = field(init=False, repr=False)
    input_gate: InputGateView = field(init=False, repr=False)
    sources: SourcesView = field(init=False, repr=False)
    diagnostics: DiagnosticsView = field(init=False, repr=False)
    interface: InterfaceView = field(init=False, repr=False)

    def __post_init__(self) -> None:
        p = self.params
        dt = float(p["dt_s"])
        views: dict[str, Any] = {
            "plant": _view(PlantView, p, "plant", constants={
                k[len(CONSTANT_PREFIX):]: float(v) for k, v in p.items() if k.startswith(CONSTANT_PREFIX)}),
            "sweep": _view(SweepView, p, "sweep", constants={
                k[len(SWEEP_CONSTANT_PREFIX):]: (float(min(v)), float(max(v)))
                for k, v in p.items() if k.startswith(SWEEP_CONSTANT_PREFIX)}),
            "watchdog": _view(WatchdogView, p, "watchdog",
                              deadline_s=float(p["watchdog.deadline_periods"]) * dt,
                              max_age_s=float(p["watchdog.max_age_periods"]) * dt),
            "diagnostics": _view(DiagnosticsView, p, "diagnostics",
                                 every=max(1, round(float(p["diagnostics.period_s"]) / dt))),
        }
        simple = {"reference": ReferenceView, "eso": EsoView, "controller": ControllerView, "sccdc": SccdcGains,
                  "fnrcdc": FeedbackGains, "flc": FeedbackGains, "rfc": FeedbackGains, "pi": PiGains,
                  "timing": TimingView, "lockstep": LockstepView, "bag": BagView, "report": ReportView,
                  "supervisor": SupervisorView, "input_gate": InputGateView, "sources": SourcesView,
                  "interface": InterfaceView}
        for attr, cls in simple.items():
            views[attr] = _view(cast(type[Any], cls), p, VIEWS[attr])
        for attr, view in views.items():
            object.__setattr__(self, attr, view)

    @property
    def n(self) -> int:
        return int(self.params["plant.order"])

    @property
    def dt_s(self) -> float:
        return float(self.params["dt_s"])

    @property
    def duration_s(self) -> float:
        return float(self.params["duration_s"])

    @property
    def steps(self) -> int:
        """Control periods of a run (``duration_s / dt_s``, rounded)."""
        return round(self.duration_s / self.dt_s)

    @property
    def given(self) -> dict[str, Any]:
        """The parameters that were set (not filled by a default or a derivation)."""
        return {k: v for k, v in self.params.items() if k in self.given_names}

    def with_overrides(self, sets: Sequence[str]) -> Config:
        """A new validated config with ``NAME=VALUE`` overrides applied.

        Derived defaults follow: an override of ``plant.x0`` moves ``eso.xhat0`` with it
        unless that was given itself.
        """
        raw = self.given
        for text in sets:
            name, value = parse_override(text)
            raw[name] = value
        return make(raw, self.source, self.overrides + tuple(sets))

    def with_values(self, values: Mapping[str, Any], label: str = "") -> Config:
        """A new validated config with already-parsed values set (the tuner's, the sweep's)."""
        raw = self.given
        raw.update(values)
        return make(raw, self.source, self.overrides + ((label,) if label else ()))


def make(raw: Mapping[str, Any], source: str = "<config>", overrides: Sequence[str] = ()) -> Config:
    """Validate raw values and build the :class:`Config`."""
    return Config(validate(raw, source), source, tuple(overrides), frozenset(k for k, v in raw.items()
                                                                             if v is not None))


def load(path: str | Path, sets: Sequence[str] = ()) -> Config:
    """Read, override and validate an example YAML."""
    raw = read_params_file(path)
    for text in sets:
        name, value = parse_override(text)
        raw[name] = value
    return make(raw, str(path), sets)


def from_text(text: str, where: str, sets: Sequence[str] = ()) -> Config:
    """:func:`load` of params-file text (a bag's embedded config)."""
    raw = parse_params_text(text, where)
    for item in sets:
        name, value = parse_override(item)
        raw[name] = value
    return make(raw, where, sets)


# ------------------------------------------------------------------------------------
# writing values back into a params file, every other line kept
# ------------------------------------------------------------------------------------
_KEY_LINE = re.compile(r"^(?P<indent>\s*)(?P<key>[^\s#:][^:#]*?):(?P<rest>.*)$")


def yaml_text(value: Any) -> str:
    """A typed value as the YAML text that rcl's parser and :func:`load` read back as that value.

    For a params file and for ``-p NAME:=TEXT`` alike (ROS reads YAML there too): strings
    are JSON-quoted (JSON strings are YAML double-quoted scalars), so a path such as
    ``"123"`` stays a string; ConfigError for what no parameter holds.
    """
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(yaml_text(v) for v in value) + "]"
    raise ConfigError(f"cannot write {value!r:.100} into a params file")


def rewrite_params_text(text: str, values: Mapping[str, Any], where: str = "<params>") -> str:
    """``text`` with each dotted parameter of ``values`` set, comments and other lines kept.

    A parameter on a line of its own gets its value replaced there (the line's comment
    stays); one the file lacks is inserted into the first node block, under the deepest
    mapping of its path that exists. The result is read back and must give ``values``.
    """
    lines = text.splitlines()
    stack: list[tuple[int, str]] = []  # (indent, key) of the enclosing mappings
    where_is: dict[str, int] = {}  # dotted path of a mapping or parameter -> its line
    ends: dict[str, int] = {}  # dotted path of a mapping -> its last line
    first_block = None
    for i, line in enumerate(lines):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        m = _KEY_LINE.match(line)
        if m is None:
            continue
        indent = len(m.group("indent"))
        while stack and stack[-1][0] >= indent:
            stack.pop()
        stack.append((indent, m.group("key").strip()))
        if len(stack) >= 2 and stack[1][1] == "ros__parameters":
            if first_block is None:
                first_block = stack[0][1]
            if stack[0][1] == first_block and len(stack) > 2:
                dotted = ".".join(k for _, k in stack[2:])
                where_is.setdefault(dotted, i)
                for depth in range(3, len(stack) + 1):
                    ends[".".join(k for _, k in stack[2:depth])] = i
        if len(stack) == 2 and stack[1][1] == "ros__parameters" and stack[0][1] == first_block:
            where_is.setdefault("", i)
            ends.setdefault("", i)
        if first_block is not None and stack[0][1] == first_block:
            ends[""] = i
    if first_block is None:
        raise ConfigError(f"{where}: no node block with ros__parameters to write into")
    out = list(lines)
    inserts: dict[int, list[str]] = {}
    for name, value in values.items():
        declaration(name)
        line_no = where_is.get(name)
        if line_no is not None:
            m = _KEY_LINE.match(out[line_no])
            assert m is not None
            rest = m.group("rest")
            comment = rest[rest.index("#"):] if "#" in rest and not rest.strip().startswith(("'", '"')) else ""
            out[line_no] = (f"{m.group('indent')}{m.group('key')}: {yaml_text(value)}"
                            + (f"  {comment}" if comment else ""))
            continue
        parts = name.split(".")
        depth = max(d for d in range(len(parts)) if ".".join(parts[:d]) in where_is or d == 0)
        parent = ".".join(parts[:depth])
        at = ends[parent] if parent in ends else where_is[""]
        base = len(lines[where_is[parent]]) - len(lines[where_is[parent]].lstrip()) + 2
        new = [" " * (base + 2 * j) + f"{key}:" for j, key in enumerate(parts[depth:-1])]
        new.append(" " * (base + 2 * (len(parts) - depth - 1)) + f"{parts[-1]}: {yaml_text(value)}")
        inserts.setdefault(at, []).extend(new)
    for at in sorted(inserts, reverse=True):
        out[at + 1:at + 1] = inserts[at]
    result = "\n".join(out) + "\n"
    back = parse_params_text(result, where)
    for name, value in values.items():
        got = back.get(name)
        want = list(value) if isinstance(value, tuple) else value
        if (list(got) if isinstance(got, tuple) else got) != want:
            raise ConfigError(f"{where}: writing {name} = {value!r:.100} did not read back ({got!r:.100})")
    return result
