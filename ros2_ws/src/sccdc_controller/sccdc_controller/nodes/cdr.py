"""Fields read straight from serialized (CDR) messages, without building message objects.

The recorder takes every message as the bytes that arrived and writes them unchanged; it
needs only the stamp and the sequence numbers, which sit at fixed places after the
``std_msgs/Header``: the 4-byte encapsulation header, ``stamp.sec`` (int32),
``stamp.nanosec`` (uint32), ``frame_id`` (uint32 length with its NUL, then the bytes),
then ``seq`` and ``state_seq`` (uint64, 8-aligned relative to the end of the encapsulation
header). Deserializing every message for this was a quarter of a composed cycle.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from typing import Any

_HEADER = struct.Struct("<iiI")  # sec, nanosec (read as int, it is < 1e9), frame_id length
_U64X2 = struct.Struct("<QQ")
_U64X2_F64 = struct.Struct("<QQd")
_CLOCK = struct.Struct("<iI")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_F64 = struct.Struct("<d")
_STAMP = struct.Struct("<iII")  # sec, nanosec (unsigned: a Time is built from it), frame_id length


class CdrError(ValueError):
    """The bytes are not a message of the expected layout."""


def _check(data: bytes) -> None:
    if len(data) < 16 or data[0] != 0 or data[1] not in (0, 1):
        raise CdrError("not a CDR message (short, or no CDR encapsulation header)")
    if data[1] != 1:
        raise CdrError("big-endian CDR is not read here")


def stamp_and_seqs(data: bytes) -> tuple[int, int, int]:
    """``(stamp_ns, seq, state_seq)`` of a message that starts with a Header and two uint64.

    For PlantState ``state_seq`` is the next field's bytes and meaningless; the caller
    uses ``seq`` there.
    """
    stamp_ns, start = _header(data)
    if start + 16 > len(data):
        raise CdrError("truncated header or sequence numbers")
    seq, state_seq = _U64X2.unpack_from(data, start)
    return stamp_ns, int(seq), int(state_seq)


def stamp_ns(data: bytes) -> int:
    """``header.stamp`` of a message that starts with a ``std_msgs/Header``, in ns."""
    return _header(data)[0]


def _header(data: bytes) -> tuple[int, int]:
    """``(stamp_ns, offset)`` of a message that starts with a Header; offset: the next field, 8-aligned.

    What follows the Header in every message read here starts with a uint64.
    """
    _check(data)
    sec, nsec, length = _HEADER.unpack_from(data, 4)  # ints already; an int() generator cost more than the rest
    if length > len(data):
        raise CdrError("truncated header")
    return sec * 1_000_000_000 + nsec, _align(16 + length, 8)


def clock_ns(data: bytes) -> int:
    """The time of a ``rosgraph_msgs/Clock``."""
    if len(data) < 12 or data[1] != 1:
        raise CdrError("not a little-endian CDR Clock")
    sec, nsec = _CLOCK.unpack_from(data, 4)
    return int(sec) * 1_000_000_000 + int(nsec)


def command(data: bytes) -> tuple[int, int, int, float]:
    """``(stamp_ns, seq, state_seq, u)`` of an ``sccdc_msgs/ControlCommand`` (u right after the seqs)."""
    stamp_ns, start = _header(data)
    if start + 24 > len(data):
        raise CdrError("truncated command")
    seq, state_seq, u = _U64X2_F64.unpack_from(data, start)
    return stamp_ns, int(seq), int(state_seq), float(u)


def estimate(data: bytes) -> tuple[int, int, int, tuple[float, ...], tuple[float, ...], tuple[float, ...],
                                    tuple[float, ...]]:
    """``(stamp_ns, seq, state_seq, q, xe_hat, q_next, q_next_du)`` of an ``sccdc_msgs/EsoEstimate``."""
    stamp_ns, start = _header(data)
    if start + 16 > len(data):
        raise CdrError("truncated sequence numbers")
    seq, state_seq = _U64X2.unpack_from(data, start)
    q, at = _f64_sequence(data, start + 16)
    xe_hat, at = _f64_sequence(data, at)
    q_next, at = _f64_sequence(data, at)
    q_next_du, _ = _f64_sequence(data, at)
    return stamp_ns, int(seq), int(state_seq), q, xe_hat, q_next, q_next_du


def plant_state(data: bytes) -> tuple[int, int, int, tuple[float, ...], tuple[float, ...], tuple[float, ...],
                                       float]:
    """``(stamp.sec, stamp.nanosec, seq, x, x_true, delta, u_applied)`` of an ``sccdc_msgs/PlantState``."""
    _check(data)
    sec, nsec, length = (int(v) for v in _STAMP.unpack_from(data, 4))
    if length > len(data):
        raise CdrError("truncated header")
    start = _align(16 + length, 8)
    if start + 8 > len(data):
        raise CdrError("truncated sequence number")
    seq = int(_U64.unpack_from(data, start)[0])
    x, at = _f64_sequence(data, start + 8)
    x_true, at = _f64_sequence(data, at)
    delta, at = _f64_sequence(data, at)
    at = _align(at, 8)
    if at + 8 > len(data):
        raise CdrError("truncated u_applied")
    return sec, nsec, seq, x, x_true, delta, float(_F64.unpack_from(data, at)[0])


def plant_truth(data: bytes) -> tuple[float, ...]:
    """The true state of an ``sccdc_msgs/PlantState``: ``x_true``, or ``x`` where it is empty.

    After ``seq``: ``x`` (uint32 count, then float64s 8-aligned relative to the payload
    start) and ``x_true`` the same way; an empty sequence has no padding before the next
    field's count.
    """
    x, at = _f64_sequence(data, _header(data)[1] + 8)  # after seq
    x_true, _ = _f64_sequence(data, at)
    return x_true or x


def status_failure(data: bytes) -> str:
    """``failure`` of an ``sccdc_msgs/ConstraintStatus``, its last field, found by walking the CDR.

    Fast CDR leaves padding and the buffer's tail uninitialized, so the bytes of an empty
    string cannot be matched at the end of the message.
    """
    _, at = _string(data, _header(data)[1] + 16)  # controller, after seq and state_seq
    at = _align(at, 8) + 8  # u
    for _ in range(3):  # z, barrier, margin
        _, at = _f64_sequence(data, at)
    at = _align(at, 8) + 8 + 2  # blf, feasible, violation
    text, _ = _string(data, at)
    return text


def _align(at: int, size: int) -> int:
    """``at`` rounded up to a multiple of ``size`` relative to the payload (after the 4-byte header)."""
    return 4 + ((at - 4 + size - 1) & ~(size - 1))


def _string(data: bytes, at: int) -> tuple[str, int]:
    at = _align(at, 4)
    if at + 4 > len(data):
        raise CdrError("truncated string length")
    n = _U32.unpack_from(data, at)[0]
    at += 4
    if n == 0 or at + n > len(data):
        raise CdrError(f"a string of {n} bytes (with its NUL) in a message of {len(data)} bytes")
    return data[at:at + n - 1].decode("utf-8", "replace"), at + n


def _f64_sequence(data: bytes, at: int) -> tuple[tuple[float, ...], int]:
    at = _align(at, 4)
    if at + 4 > len(data):
        raise CdrError("truncated sequence length")
    n = _U32.unpack_from(data, at)[0]
    at += 4
    if n == 0:
        return (), at
    at = _align(at, 8)
    if at + 8 * n > len(data):
        raise CdrError(f"a sequence of {n} float64 in a message of {len(data)} bytes")
    return struct.unpack_from(f"<{n}d", data, at), at + 8 * n


# ------------------------------------------------------------------------------------
# writing: the loop's messages as the bytes Fast DDS puts on the wire
# ------------------------------------------------------------------------------------
# Classic little-endian CDR as Fast DDS sends it, the layout the readers above take: each
# primitive aligned to its size relative to the payload (after the 4-byte encapsulation
# header), a string as a uint32 length with its NUL, a sequence as a uint32 count and, only
# if it holds any, its elements aligned; the payload padded to a multiple of 4.
# rclpy.serialization.serialize_message is no substitute: its bytes differ from the wire's
# (padding after an empty float64 sequence's count, no tail padding) and rosbags refuses
# them as mis-sized. A message's layout depends only on its sequence and string lengths, so
# each shape compiles once to one struct.Struct and a message packs in one call.
_FIELDS: dict[str, tuple[str, ...]] = {
    # "h": Header, "Q": uint64, "d": float64, "D": float64[], "s": string, "?": bool
    "PlantState": ("h", "Q", "D", "D", "D", "d"),
    "ControlCommand": ("h", "Q", "Q", "d"),
    "EsoEstimate": ("h", "Q", "Q", "D", "D", "D", "D"),
    "ConstraintStatus": ("h", "Q", "Q", "s", "d", "D", "D", "D", "d", "?", "?", "s"),
}
_SIZE = {"Q": 8, "d": 8, "?": 1}
_LAYOUTS: dict[tuple[Any, ...], struct.Struct] = {}
_CLOCK_OUT = struct.Struct("<4siI")
_ENCAPSULATION = b"\x00\x01\x00\x00"


def _layout(kinds: tuple[str, ...], lengths: tuple[int, ...]) -> struct.Struct:
    """The struct of one shape: ``lengths`` holds the frame_id's, then each string's and sequence's."""
    fmt = ["<4s"]
    at = 0  # offset in the payload
    sizes = iter(lengths)

    def put(code: str, size: int, count: int = 1) -> None:
        nonlocal at
        pad = -at % size
        if pad:
            fmt.append(f"{pad}x")
        fmt.append(f"{count}{code}" if count != 1 else code)
        at += pad + size * count

    def text() -> None:
        nonlocal at
        put("I", 4)
        n = next(sizes)
        fmt.append(f"{n}sx")  # the bytes, then the NUL
        at += n + 1

    for kind in kinds:
        if kind == "h":
            put("i", 4)
            put("I", 4)
            text()
        elif kind == "s":
            text()
        elif kind == "D":
            put("I", 4)
            n = next(sizes)
            if n:
                put("d", 8, n)
        else:
            put(kind, _SIZE[kind])
    if at % 4:
        fmt.append(f"{-at % 4}x")
    return struct.Struct("".join(fmt))


def _packer(name: str, lengths: tuple[int, ...]) -> struct.Struct:
    """The struct of one shape of message ``name``, compiled at its first use."""
    key = (name, lengths)
    layout = _LAYOUTS.get(key)
    if layout is None:
        if len(_LAYOUTS) > 256:  # shapes are few (a failure text is one more); never grow without bound
            _LAYOUTS.clear()
        layout = _LAYOUTS[key] = _layout(_FIELDS[name], lengths)
    return layout


# One writer per message: its fields in _FIELDS' order, each sequence as its count and then
# its elements, each string as its length with the NUL and then its bytes, all to one pack
# (a loop over the kinds per message was 8 % of a composed cycle).
def _plant_state(m: Any) -> bytes:
    h = m.header
    fr, st, x, xt, d = h.frame_id.encode("utf-8"), h.stamp, m.x, m.x_true, m.delta
    return _packer("PlantState", (len(fr), len(x), len(xt), len(d))).pack(
        _ENCAPSULATION, st.sec, st.nanosec, len(fr) + 1, fr, m.seq, len(x), *x, len(xt), *xt, len(d), *d,
        m.u_applied)


def _control_command(m: Any) -> bytes:
    h = m.header
    fr, st = h.frame_id.encode("utf-8"), h.stamp
    return _packer("ControlCommand", (len(fr),)).pack(
        _ENCAPSULATION, st.sec, st.nanosec, len(fr) + 1, fr, m.seq, m.state_seq, m.u)


def _eso_estimate(m: Any) -> bytes:
    h = m.header
    fr, st, q, xe, qn, qd = h.frame_id.encode("utf-8"), h.stamp, m.q, m.xe_hat, m.q_next, m.q_next_du
    return _packer("EsoEstimate", (len(fr), len(q), len(xe), len(qn), len(qd))).pack(
        _ENCAPSULATION, st.sec, st.nanosec, len(fr) + 1, fr, m.seq, m.state_seq, len(q), *q, len(xe), *xe,
        len(qn), *qn, len(qd), *qd)


def _constraint_status(m: Any) -> bytes:
    h = m.header
    fr, st, c, f = h.frame_id.encode("utf-8"), h.stamp, m.controller.encode("utf-8"), m.failure.encode("utf-8")
    z, b, mg = m.z, m.barrier, m.margin
    return _packer("ConstraintStatus", (len(fr), len(c), len(z), len(b), len(mg), len(f))).pack(
        _ENCAPSULATION, st.sec, st.nanosec, len(fr) + 1, fr, m.seq, m.state_seq, len(c) + 1, c, m.u,
        len(z), *z, len(b), *b, len(mg), *mg, m.blf, m.feasible, m.violation, len(f) + 1, f)


_WRITERS: dict[str, Callable[[Any], bytes]] = {"PlantState": _plant_state, "ControlCommand": _control_command,
                            "EsoEstimate": _eso_estimate, "ConstraintStatus": _constraint_status}


def encode(msg: Any) -> bytes:
    """The CDR bytes of one of the loop's messages (PlantState, EsoEstimate, ControlCommand,
    ConstraintStatus, rosgraph_msgs/Clock), as a subscription of it receives them.

    ``msg``: the rosidl message, or any object with its fields and ``KIND``, its type's name
    (the nodes' ``common.StateOut`` and the like).
    """
    name = getattr(msg, "KIND", None) or type(msg).__name__  # a node's light message, or rosidl's
    if name == "Clock":
        return _CLOCK_OUT.pack(_ENCAPSULATION, msg.clock.sec, msg.clock.nanosec)
    writer = _WRITERS.get(name)
    if writer is None:
        raise TypeError(f"no CDR writer for {type(msg).__module__}.{name}")
    return writer(msg)
