"""Standard ROS interfaces, the pure part: a JointState read as x, a command as an array.

ros2_control's ``joint_state_broadcaster`` publishes ``sensor_msgs/JointState`` (names, and
position, velocity and effort arrays that may be empty); a forward command controller
takes ``std_msgs/Float64MultiArray`` with one value per joint it drives. The config maps
each state ``x_i`` to a field of a named joint with a scale (``interface.joints``,
``interface.fields``, ``interface.scale``): ``x_i = scale_i * field``. The same map
tells the MuJoCo engine which joint coordinate each state is (:mod:`.mujoco_plant`).

A JointState carries no sample number. :class:`SampleClock` gives one: in lockstep the
stamp is the sample's sim time ``k dt``, so ``k = round(stamp / dt)`` and every node
derives the same number from the same message; in real time the plant's stamps jitter,
so the number counts the distinct stamps a node has seen, and the nodes join one
another's outputs by stamp, not by number.

The command's sample tag: a forward command controller reads only ``data`` (its length
must equal its joint count), so our controller names the sample a command answers in the
label of the array's one layout dimension (``sccdc sample K``); our plant and ESO read it
back, anyone else ignores it. A command without the tag answers the latest sample.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass

from .config import Config
from .errors import ConfigError

FIELDS = ("position", "velocity", "effort")
TAG_PREFIX = "sccdc sample "
_TAG = re.compile(r"sccdc sample (\d{1,19})")


class JointStateError(ValueError):
    """A JointState the map cannot read (a joint or a field missing); nothing acts on it."""


@dataclass(frozen=True)
class JointMap:
    """``x_i = scale_i * <field_i> of <joint_i>`` (validated by the config schema)."""

    joints: tuple[str, ...]
    fields: tuple[str, ...]
    scale: tuple[float, ...]

    @classmethod
    def from_config(cls, cfg: Config) -> JointMap:
        i = cfg.interface
        if not all(j.strip() for j in i.joints):
            raise ConfigError("interface.joints: every state needs the joint it is a field of")
        return cls(tuple(i.joints), tuple(i.fields), tuple(i.scale))

    @property
    def names(self) -> tuple[str, ...]:
        """The distinct joints, in the order of first use."""
        return tuple(dict.fromkeys(self.joints))

    def read(self, names: Sequence[str], position: Sequence[float], velocity: Sequence[float],
             effort: Sequence[float]) -> tuple[float, ...]:
        """The state of one JointState (raises :class:`JointStateError`; NaN passes to the gate)."""
        index = {name: k for k, name in enumerate(names)}
        arrays = {"position": position, "velocity": velocity, "effort": effort}
        x = []
        for i, (joint, fname, s) in enumerate(zip(self.joints, self.fields, self.scale, strict=True)):
            k = index.get(joint)
            if k is None:
                shown = ", ".join(list(names)[:8]) + (" ..." if len(names) > 8 else "")
                raise JointStateError(f"x{i + 1}: joint {joint!r} is not in the message (joints: {shown or 'none'})")
            arr = arrays[fname]
            if len(arr) != len(names):
                raise JointStateError(f"x{i + 1}: the message has {len(arr)} {fname} values for {len(names)} joints "
                                      f"(x{i + 1} is the {fname} of {joint!r})")
            x.append(s * float(arr[k]))
        return tuple(x)

    def effort_of(self, joint: str, names: Sequence[str], effort: Sequence[float]) -> float:
        """The effort the message reports for ``joint`` (the applied input)."""
        try:
            k = list(names).index(joint)
        except ValueError:
            raise JointStateError(f"interface.effort_joint {joint!r} is not in the message") from None
        if len(effort) != len(names):
            raise JointStateError(f"the message has {len(effort)} effort values for {len(names)} joints; the applied "
                                  f"input is the effort of {joint!r}")
        return float(effort[k])

    def field_values(self, x: Sequence[float]) -> dict[tuple[str, str], float]:
        """``{(joint, field): x_i / scale_i}``: what a plant publishes for the state x."""
        return {(j, f): v / s for j, f, v, s in zip(self.joints, self.fields, x, self.scale, strict=True)}

    def round_trip(self, x: Sequence[float]) -> tuple[float, ...]:
        """x as a reader of the published fields sees it: ``scale * (x / scale)`` (not always x, bitwise)."""
        return tuple(s * (v / s) for v, s in zip(x, self.scale, strict=True))


class SampleClock:
    """The sample number of a message without one (see the module docstring)."""

    def __init__(self, dt_s: float, lockstep: bool) -> None:
        self.dt_ns = dt_s * 1e9
        self.lockstep = lockstep
        self.last_stamp_ns: int | None = None
        self.count = -1

    def seq(self, stamp_ns: int) -> int:
        if self.lockstep:
            return round(stamp_ns / self.dt_ns)
        if self.last_stamp_ns is None or stamp_ns > self.last_stamp_ns:
            self.count += 1
            self.last_stamp_ns = stamp_ns
        elif stamp_ns < self.last_stamp_ns:
            return max(0, self.count - 1)  # an older sample: the gate sees it reordered
        return self.count


def command_data(u: float, size: int, index: int) -> list[float]:
    """The data of a Float64MultiArray command: ``u`` at ``index``, 0 elsewhere."""
    data = [0.0] * size
    data[index] = u
    return data


def tag(seq: int) -> str:
    return f"{TAG_PREFIX}{seq}"


def tagged_seq(label: str) -> int | None:
    """The sample a command's layout label names, or None (no tag: the latest sample)."""
    m = _TAG.fullmatch(label)
    return int(m.group(1)) if m else None


def command_u(data: Sequence[float], size: int, index: int) -> float:
    """``u`` of a Float64MultiArray command (ValueError on a wrong length; NaN passes to the gate)."""
    if len(data) != size:
        raise ValueError(f"the command has {len(data)} values, expected interface.command_size = {size}")
    return float(data[index])
