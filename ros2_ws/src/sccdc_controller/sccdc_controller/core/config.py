"""The example YAML: one schema, declared once, read by the nodes and by the offline tools.

Files use the ROS 2 params-file layout (``<node name>: {ros__parameters: {...}}``, with
``/**`` for parameters every node shares). Nested mappings flatten to dotted names
(``sccdc: {k: [...]}`` is the parameter ``sccdc.k``), exactly as rclpy does, so the
name a user passes to ``--set`` is the name a node declares.

Every parameter is declared in :data:`SCHEMA` with its type, description and range.
Validation happens here, at configuration time, and names the parameter, the value and
the valid range; the run loops then do no structural checking.
"""

from __future__ import annotations

import difflib
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from .errors import ConfigError

LAWS = ("sccdc", "fnrcdc", "flc", "rfc", "pi")
ESO_KINDS = ("none", "eso2", "eso3")


@dataclass(frozen=True)
class Param:
    """Declaration of one parameter.

    ``length`` is ``"n"`` for one value per state channel, an int for a fixed length,
    or ``None`` for scalars. ``lo``/``hi`` bound every element (inclusive unless
    ``lo_open``); ``choices`` restricts strings.
    """

    name: str
    kind: str  # double | integer | string | bool | double_array | string_array
    description: str
    lo: float = -math.inf
    hi: float = math.inf
    lo_open: bool = False
    length: str | int | None = None
    default: Any = None
    required: bool = True
    read_only: bool = False
    choices: tuple[str, ...] = ()

    def range_text(self) -> str:
        if self.choices:
            return "one of " + ", ".join(self.choices)
        if self.kind in ("string", "string_array", "bool"):
            return self.kind
        left = "(" if self.lo_open else "["
        return f"{left}{self.lo:g}, {self.hi:g}]"


def _p(*args: Any, **kwargs: Any) -> Param:
    return Param(*args, **kwargs)


#: every parameter of an example, declared once (``plant.constants.*`` is a pattern)
SCHEMA: tuple[Param, ...] = (
    _p("dt_s", "double", "control period: ESO and law sampled, input held (ZOH) [s]", 1e-7, 1.0, True),
    _p("duration_s", "double", "length of a run [s]", 1e-6, 1e6, True),
    _p("plant.order", "integer", "plant order n (number of states)", 1, 12, read_only=True),
    _p("plant.mu", "string_array", "mu_i(x1..xi) of eq. (1): gain on x_{i+1} (on u for i = n)",
       length="n", read_only=True),
    _p("plant.G", "string_array", "G_i(x1..xi) of eq. (1): known drift of channel i",
       length="n", read_only=True),
    _p("plant.delta", "string_array",
       "Delta_i(x, t) of eq. (1): true lumped disturbance (simulation only, unknown to the controller)",
       length="n", read_only=True),
    _p("plant.x0", "double_array", "initial state x(0) [state units]", -1e9, 1e9, length="n"),
    _p("plant.k_c", "double_array", "state constraints |x_i| <= k_ci [state units]", 0.0, 1e12,
       lo_open=True, length="n"),
    _p("plant.units", "string_array", "unit of each state, for figures (empty: dimensionless)",
       length="n", required=False),
    _p("plant.substeps", "integer", "RK4 steps of the continuous plant per control period", 1, 10000,
       default=4, required=False),
    _p("reference.x1d", "string", "desired output trajectory x1d(t), an expression in t",
       read_only=True),
    _p("eso.kind", "string_array",
       "observer per channel: eso2 = eq. (4), eso3 = position-only eq. (34) (uses x_{i-1}), none",
       length="n", choices=ESO_KINDS, read_only=True),
    _p("eso.omega", "double_array", "observer bandwidth omega_i (0 for channels without ESO) [rad/s]",
       0.0, 1e7, length="n"),
    _p("eso.l", "double_array", "l1, l2 of the Hurwitz polynomial s^2 + l1 s + l2 (eso2)", 0.0, 1e4,
       lo_open=True, length=2, default=[2.0, 1.0], required=False),
    _p("eso.l_position", "double_array",
       "l1, l2, l3 of the Hurwitz polynomial s^3 + l1 s^2 + l2 s + l3 (eso3)", 0.0, 1e4, lo_open=True,
       length=3, default=[3.0, 3.0, 1.0], required=False),
    _p("eso.xhat0", "double_array", "initial state estimates x_hat_i(0) (default: x(0)) [state units]",
       -1e9, 1e9, length="n", required=False),
    _p("eso.xe0", "double_array", "initial disturbance estimates xe_hat_i(0) (default: 0)",
       -1e9, 1e9, length="n", required=False),
    _p("controller.law", "string", "control law the controller runs", choices=LAWS, default="sccdc",
       required=False),
    _p("controller.backend", "string",
       "how the derived law is evaluated: python (generated straight-line Python) or native (the same "
       "program compiled as C, bitwise equal, needs a C compiler)", choices=("python", "native"),
       default="python", required=False, read_only=True),
    _p("sccdc.k", "double_array", "SCCDC feedback gains k_i of eqs. (10), (14), (21)", 0.0, 1e9,
       lo_open=True, length="n"),
    _p("sccdc.b", "double_array", "SCCDC BLF weights b_i of eqs. (8), (12), (19)", 0.0, 1e9,
       lo_open=True, length="n"),
    _p("sccdc.L", "double_array", "SCCDC barriers L_i on z_i [state units]", 0.0, 1e12,
       lo_open=True, length="n"),
    _p("fnrcdc.k", "double_array", "FNRCDC feedback gains k_i", 0.0, 1e9, lo_open=True, length="n"),
    _p("flc.k", "double_array", "FLC feedback gains k_i", 0.0, 1e9, lo_open=True, length="n"),
    _p("rfc.k", "double_array", "RFC linear feedback gains k_i", 0.0, 1e9, lo_open=True, length="n"),
    _p("pi.kp", "double", "PI proportional gain on e = x1d - x1", 0.0, 1e9, default=0.0, required=False),
    _p("pi.ki", "double", "PI integral gain on e = x1d - x1", 0.0, 1e9, default=0.0, required=False),
    # -- the ROS stack (ignored by the offline tools) ---------------------------------
    _p("timing.mode", "string",
       "lockstep: the plant advances one dt_s per command, publishing /clock (deterministic); "
       "realtime: the plant integrates on a wall-clock timer of period dt_s",
       choices=("lockstep", "realtime"), default="lockstep", required=False),
    _p("lockstep.retry_s", "double", "wall time without a command before the plant re-sends its state [s]",
       1e-3, 60.0, default=0.5, required=False),
    _p("lockstep.wait", "bool",
       "each node publishes its first sample only once every publisher of it is matched "
       "with its expected subscribers (plant, ESO, controller, and the recorder when lockstep.recorder)",
       default=True, required=False),
    _p("lockstep.recorder", "bool", "lockstep: a recorder subscribes to every stack topic",
       default=False, required=False),
    _p("bag.path", "string", "recorder: directory of the bag to write (must not exist)", default="",
       required=False),
    _p("bag.storage", "string", "recorder: rosbag2 storage format", choices=("mcap", "sqlite3"),
       default="mcap", required=False),
    _p("bag.split_s", "double", "recorder: sim-time length of one bag split [s]", 1e-3, 1e9, default=1.0,
       required=False),
    _p("bag.expect_samples", "integer",
       "recorder: stop once this many plant samples (and what answers them) are recorded; 0: run until "
       "stopped", 0, 10**12, default=0, required=False),
    _p("report.first_figure", "integer", "number of the first figure of compare/report (the paper's "
       "numbering: 1 for Example 1, 8 for Example 2)", 1, 999, default=1, required=False),
    _p("sweep.duration_s", "double", "sweep: length of each run [s] (default: duration_s)", 1e-6, 1e6,
       required=False),
    _p("sweep.x0_lo", "double_array", "sweep: lower corner of the box initial states are drawn from",
       -1e9, 1e9, length="n", required=False),
    _p("sweep.x0_hi", "double_array", "sweep: upper corner of the box initial states are drawn from",
       -1e9, 1e9, length="n", required=False),
    _p("sweep.xe0_lo", "double_array", "sweep: lower bound of the initial disturbance-estimate error",
       -1e9, 1e9, length="n", required=False),
    _p("sweep.xe0_hi", "double_array", "sweep: upper bound of the initial disturbance-estimate error",
       -1e9, 1e9, length="n", required=False),
    _p("supervisor.margin", "double",
       "safety supervisor: trip once some |x_i| > (1 - margin) k_ci (0: at the constraint itself)", 0.0, 0.99,
       default=0.0, required=False),
    _p("lockstep.supervisor", "bool", "lockstep: a safety supervisor subscribes to the plant state",
       default=False, required=False),
    _p("eso.innovation_limit", "double_array",
       "controller: observer health; |x_i - x_hat_i| beyond this (default 0.05 k_ci) means the observer "
       "diverges, and the controller falls back to FLC (no disturbance compensation)", 0.0, 1e12,
       lo_open=True, length="n", required=False),
    _p("watchdog.deadline_periods", "double",
       "controller, real time: plant/state and eso/estimate are stale after this many periods without a "
       "sample (the deadline QoS of both topics, offered by their publishers)", 1.0, 1e6, default=10.0,
       required=False),
    _p("watchdog.max_age_periods", "double",
       "controller, real time: a state stamped more than this many periods before its arrival is stale "
       "(stamps are the plant's wall clock: needs synchronized clocks across hosts); 0 disables",
       0.0, 1e6, default=10.0, required=False),
    _p("watchdog.lease_s", "double",
       "liveliness lease of plant/state and eso/estimate (AUTOMATIC): a publisher silent for this long, "
       "e.g. a frozen or killed process, has lost liveliness [s]", 1e-3, 3600.0, default=0.5, required=False),
    _p("watchdog.safe_mode", "string",
       "controller: command while the inputs are stale; hold = the last command the law computed from "
       "fresh data, zero = u = 0 (the real-time plant then also applies u = 0 when commands stop "
       "for watchdog.deadline_periods, as a drive's command timeout would)", choices=("hold", "zero"),
       default="hold", required=False),
    _p("watchdog.recover_samples", "integer",
       "controller: fresh samples with no stale event among them before leaving safe mode (then the "
       "feasibility check at the current sample must pass too)", 1, 10**6, default=10, required=False),
    _p("watchdog.recover_z_fraction", "double",
       "controller: leave safe mode only where every |z_i| <= this fraction of L_i (the BLF gain "
       "1/(L_i^2 - z_i^2) is moderate there)", 0.0, 1.0, True, default=0.5, required=False),
    _p("gate.max_abs", "double", "input gate: largest magnitude accepted in any incoming value", 1.0, 1e300,
       default=1e9, required=False),
    _p("gate.expected_publishers", "integer",
       "controller: act only while plant/state and eso/estimate each have exactly this many publishers "
       "(a second one is a forged source); 0 disables the check", 0, 64, default=1, required=False),
    _p("diagnostics.period_s", "double", "controller: sim-time period of /diagnostics [s]", 1e-4, 1e3,
       default=0.1, required=False),
    _p("diagnostics.warn_margin", "double",
       "controller: WARN when a margin k_ci - |x_i| falls below this fraction of k_ci", 0.0, 1.0,
       default=0.05, required=False),
)

CONSTANT_PREFIX = "plant.constants."
CONSTANT_PARAM = Param(
    "plant.constants.<name>", "double", "named plant constant usable in plant expressions",
    -1e12, 1e12, read_only=True,
)
SWEEP_CONSTANT_PREFIX = "sweep.constants."
SWEEP_CONSTANT_PARAM = Param(
    "sweep.constants.<name>", "double_array",
    "sweep: [lo, hi] the true plant's constant <name> is drawn from (the controller keeps the nominal)",
    -1e12, 1e12, length=2, required=False,
)
_BY_NAME = {p.name: p for p in SCHEMA}
_IDENT = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")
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
    raise ConfigError(f"unknown parameter {name!r}{hint}")


class _Loader(yaml.SafeLoader):
    """Safe YAML with YAML 1.2 floats: ``1e-6`` is a number, as in ROS 2's own parser.

    PyYAML follows YAML 1.1, which reads an exponent without a dot as a string.
    """


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:\d+\.?\d*|\.\d+)[eE][-+]?\d+$"),
    list("-+0123456789."),
)


def _yaml(text: str) -> Any:
    return yaml.load(text, Loader=_Loader)  # noqa: S506 - _Loader is a SafeLoader


def _flatten(prefix: str, value: Any, out: dict[str, Any], where: str) -> None:
    if isinstance(value, Mapping):
        for key, sub in value.items():
            if not isinstance(key, str):
                raise ConfigError(f"{where}: non-string key {key!r} under {prefix or 'ros__parameters'}")
            _flatten(f"{prefix}.{key}" if prefix else key, sub, out, where)
    else:
        out[prefix] = value


def read_params_file(path: str | Path) -> dict[str, Any]:
    """Flat ``{dotted name: raw value}`` of a ROS 2 params file, merged over its node blocks."""
    p = Path(path)
    try:
        doc = _yaml(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{p}: no such config file") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{p}: not valid YAML: {exc}") from None
    if not isinstance(doc, Mapping) or not doc:
        raise ConfigError(f"{p}: expected node blocks such as '/**: {{ros__parameters: ...}}'")
    flat: dict[str, Any] = {}
    for node, block in doc.items():
        if not isinstance(block, Mapping) or set(block) != {"ros__parameters"}:
            raise ConfigError(f"{p}: block {node!r} must hold exactly one key, ros__parameters")
        part: dict[str, Any] = {}
        _flatten("", block["ros__parameters"], part, str(p))
        for name, value in part.items():
            if name in flat and flat[name] != value:
                raise ConfigError(f"{p}: parameter {name!r} is set differently in two node blocks")
            flat[name] = value
    return flat


def set_args(sets: Sequence[str]) -> list[str]:
    """The ``--set NAME=VALUE`` arguments that give ``sets`` again (for a rerun command line)."""
    return [arg for text in sets for arg in ("--set", text)]


def parse_override(text: str) -> tuple[str, Any]:
    """``NAME=VALUE`` of ``--set``, the value parsed as YAML (``[0.1, 2]``, ``3e-4``)."""
    if "=" not in text:
        raise ConfigError(f"--set {text!r}: expected NAME=VALUE, e.g. sccdc.k=[40,50]")
    name, raw = text.split("=", 1)
    name = name.strip()
    try:
        value = _yaml(raw)
    except yaml.YAMLError as exc:
        raise ConfigError(f"--set {name}: value {raw!r} is not valid YAML: {exc}") from None
    declaration(name)
    return name, value


def _check_number(decl: Param, value: Any, label: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{label} = {value!r}: expected a number in {decl.range_text()}")
    v = float(value)
    if not math.isfinite(v):
        raise ConfigError(f"{label} = {value!r}: not finite; valid range {decl.range_text()}")
    below = v <= decl.lo if decl.lo_open else v < decl.lo
    if below or v > decl.hi:
        raise ConfigError(f"{label} = {value!r} is outside the valid range {decl.range_text()}")
    return v


def check_value(decl: Param, name: str, value: Any, n: int | None) -> Any:
    """Validate one value against its declaration; return it normalised (floats, tuples)."""
    kind = decl.kind
    if kind == "double":
        return _check_number(decl, value, name)
    if kind == "integer":
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{name} = {value!r}: expected an integer in {decl.range_text()}")
        _check_number(decl, value, name)
        return int(value)
    if kind == "bool":
        if not isinstance(value, bool):
            raise ConfigError(f"{name} = {value!r}: expected true or false")
        return value
    if kind == "string":
        if not isinstance(value, str):
            raise ConfigError(f"{name} = {value!r}: expected a string")
        if decl.choices and value not in decl.choices:
            raise ConfigError(f"{name} = {value!r}: expected {decl.range_text()}")
        return value
    if not isinstance(value, (list, tuple)):
        raise ConfigError(f"{name} = {value!r}: expected a list")
    want = n if decl.length == "n" else decl.length
    if want is not None and len(value) != want:
        what = f"the plant order n = {n}" if decl.length == "n" else str(want)
        raise ConfigError(f"{name} has {len(value)} elements; expected {what}")
    if kind == "double_array":
        return tuple(_check_number(decl, v, f"{name}[{i}]") for i, v in enumerate(value))
    out = []
    for i, v in enumerate(value):
        if not isinstance(v, str):
            raise ConfigError(f"{name}[{i}] = {v!r}: expected a string")
        if decl.choices and v not in decl.choices:
            raise ConfigError(f"{name}[{i}] = {v!r}: expected {decl.range_text()}")
        out.append(v)
    return tuple(out)


def validate(raw: Mapping[str, Any], source: str = "<config>") -> dict[str, Any]:
    """Check every raw parameter against :data:`SCHEMA`; fill defaults; return normalised values."""
    for name in raw:
        declaration(name)
    order_raw = raw.get("plant.order")
    if order_raw is None:
        raise ConfigError(f"{source}: missing required parameter 'plant.order'")
    n = check_value(_BY_NAME["plant.order"], "plant.order", order_raw, None)
    out: dict[str, Any] = {}
    for decl in SCHEMA:
        if decl.name in raw:
            out[decl.name] = check_value(decl, decl.name, raw[decl.name], n)
        elif decl.required:
            raise ConfigError(
                f"{source}: missing required parameter {decl.name!r} ({decl.description})"
            )
        elif decl.default is not None:
            out[decl.name] = check_value(decl, decl.name, decl.default, n)
    for name, value in raw.items():
        if name.startswith(CONSTANT_PREFIX):
            short = name[len(CONSTANT_PREFIX):]
            if not _IDENT.match(short) or short in _RESERVED or re.fullmatch(r"x\d+", short):
                raise ConfigError(
                    f"{name}: constant names must be identifiers other than t, u, pi, e and x1..xn"
                )
            out[name] = check_value(CONSTANT_PARAM, name, value, n)
        elif name.startswith(SWEEP_CONSTANT_PREFIX):
            out[name] = check_value(SWEEP_CONSTANT_PARAM, name, value, n)
    out.setdefault("eso.xhat0", out["plant.x0"])
    out.setdefault("eso.xe0", (0.0,) * n)
    out.setdefault("plant.units", ("",) * n)
    out.setdefault("eso.innovation_limit", tuple(0.05 * k for k in out["plant.k_c"]))
    out.setdefault("sweep.duration_s", out["duration_s"])
    out.setdefault("sweep.x0_lo", out["plant.x0"])
    out.setdefault("sweep.x0_hi", out["plant.x0"])
    out.setdefault("sweep.xe0_lo", (0.0,) * n)
    out.setdefault("sweep.xe0_hi", (0.0,) * n)
    return out


@dataclass(frozen=True)
class Config:
    """A validated example: flat normalised parameters plus typed views."""

    params: Mapping[str, Any]
    source: str = "<config>"
    overrides: tuple[str, ...] = field(default=())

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
    def constants(self) -> dict[str, float]:
        p = self.params
        return {k[len(CONSTANT_PREFIX):]: float(v) for k, v in p.items() if k.startswith(CONSTANT_PREFIX)}

    def __getitem__(self, name: str) -> Any:
        return self.params[name]

    def with_overrides(self, sets: Sequence[str]) -> Config:
        """A new validated config with ``NAME=VALUE`` overrides applied."""
        raw = dict(self.params)
        for text in sets:
            name, value = parse_override(text)
            raw[name] = value
        return Config(validate(raw, self.source), self.source, self.overrides + tuple(sets))


def load(path: str | Path, sets: Sequence[str] = ()) -> Config:
    """Read, override and validate an example YAML."""
    raw = read_params_file(path)
    for text in sets:
        name, value = parse_override(text)
        raw[name] = value
    return Config(validate(raw, str(path)), str(path), tuple(sets))
