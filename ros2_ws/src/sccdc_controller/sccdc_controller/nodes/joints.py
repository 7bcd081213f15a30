"""Standard interfaces in the nodes: JointState in, Float64MultiArray out (message <-> array).

The reading and its rules are the core's (:mod:`sccdc_controller.core.interfaces`); this
module only moves fields between ROS messages and the stack's own sample, a
``PlantState`` built in memory, so every gate, cache and check downstream is the one the
``sccdc`` interface uses.
"""

from __future__ import annotations

from typing import Any

from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from sccdc_msgs.msg import ControlCommand, PlantState

from ..core.config import Config
from ..core.interfaces import JointMap, JointStateError, SampleClock, command_data, command_u, tag, tagged_seq
from . import cdr, common, topics


class JointStateReader:
    """``sensor_msgs/JointState`` -> the stack's sample (raises JointStateError when unreadable)."""

    def __init__(self, cfg: Config) -> None:
        self.map = JointMap.from_config(cfg)
        self.clock = SampleClock(cfg.dt_s, cfg.timing.mode == "lockstep")
        self.effort_joint = cfg.interface.effort_joint if cfg.interface.applied == "effort" else ""

    def take(self, node: Any, msg: JointState, gate: Any) -> PlantState | None:
        """The sample of ``msg``, or None after counting it in ``gate`` and logging why it is unreadable."""
        try:
            return self.sample(msg)
        except JointStateError as exc:
            gate.reject("unreadable", f"{topics.JOINT_STATES}: {exc}")
            node.get_logger().error(f"rejected {gate.last_reason}", throttle_duration_sec=1.0)
            return None

    def sample(self, msg: JointState, u_applied: float = 0.0) -> PlantState:
        x = self.map.read(list(msg.name), msg.position, msg.velocity, msg.effort)
        out = PlantState()
        out.header.stamp = msg.header.stamp
        out.seq = self.clock.seq(common.stamp_ns(msg))
        out.x = list(x)
        out.u_applied = self.map.effort_of(self.effort_joint, list(msg.name), msg.effort) if self.effort_joint \
            else u_applied
        return out


class CommandSink:
    """Sends a command as the config's interface says: ControlCommand or Float64MultiArray."""

    def __init__(self, node: Any, cfg: Config) -> None:
        i = cfg.interface
        self.float64 = i.command == "float64_multi_array"
        self.size, self.index = i.command_size, i.command_index
        if self.float64:
            self.pub = node.create_publisher(Float64MultiArray, topics.EFFORT_COMMANDS, common.stream_qos(cfg))
        else:
            self.pub = node.loop_publisher(ControlCommand, topics.COMMAND, common.stream_qos(cfg))

    def publish(self, cmd: common.CommandOut) -> None:
        if not self.float64:
            self.pub.publish(cmd)
            return
        msg = Float64MultiArray()
        # the sample it answers, where a forward command controller does not look (core.interfaces)
        msg.layout.dim = [MultiArrayDimension(label=tag(int(cmd.state_seq)), size=self.size, stride=self.size)]
        msg.data = command_data(float(cmd.u), self.size, self.index)
        self.pub.publish(msg)


class CommandSource:
    """The command stream a node watches, as ``(seq, state_seq, stamp_ns, u)`` whatever its type.

    An ``sccdc_msgs/ControlCommand`` is read from its CDR bytes (subscribe with ``raw =
    self.raw``): no message object is built for four numbers.
    """

    def __init__(self, cfg: Config) -> None:
        i = cfg.interface
        self.float64 = i.command == "float64_multi_array"
        self.size, self.index = i.command_size, i.command_index
        self.msg_type: Any = Float64MultiArray if self.float64 else ControlCommand
        self.topic = topics.EFFORT_COMMANDS if self.float64 else topics.COMMAND
        self.raw = not self.float64
        self.untagged = 0

    def read(self, msg: Any, latest_sample: int) -> tuple[int, int, int, float]:
        """Raises ValueError for a command of the wrong length or layout (the gate counts it)."""
        if not self.float64:
            stamp_ns, seq, state_seq, u = cdr.command(msg)
            return seq, state_seq, stamp_ns, u
        u = command_u(msg.data, self.size, self.index)
        labels = [d.label for d in msg.layout.dim]
        tagged = tagged_seq(labels[0]) if labels else None
        if tagged is None:  # someone else's controller: the command answers the latest sample
            self.untagged += 1
            tagged = latest_sample
        return tagged, tagged, tagged, u


class JointPublisher:
    """A simulated plant's ``joint_states``, as a ros2_control robot's broadcaster publishes them.

    A MuJoCo truth reports every hinge and slide joint of its model (position, velocity,
    and the actuator's effort); the model engine only the mapped joints. The mapped fields
    carry the measured state, ``x_i / scale_i`` (noise included), which a reader turns
    back into the very ``x`` the sampled plant reports (``SampledPlant.x``).
    """

    def __init__(self, node: Any, cfg: Config, plant: Any) -> None:
        self.plant = plant
        self.map = JointMap.from_config(cfg)
        self.truth = plant.truth if hasattr(plant.truth, "joint_arrays") else None
        self.effort_joint = cfg.interface.effort_joint if cfg.interface.applied == "effort" else ""
        self.names = self.truth.joint_names() if self.truth is not None else list(
            dict.fromkeys([*self.map.names, *([self.effort_joint] if self.effort_joint else [])]))
        self.index = {name: k for k, name in enumerate(self.names)}
        self.pub = node.create_publisher(JointState, topics.JOINT_STATES, common.watched_qos(cfg))

    def publish(self, stamp: common.StampLike) -> None:
        m = len(self.names)
        if self.truth is not None:
            pos, vel, eff = self.truth.joint_arrays()
        else:
            pos, vel, eff = [0.0] * m, [0.0] * m, [0.0] * m
        arrays = {"position": pos, "velocity": vel, "effort": eff}
        for (joint, fname), v in self.map.field_values(self.plant.x_raw).items():
            arrays[fname][self.index[joint]] = v
        if self.effort_joint and self.truth is None:
            eff[self.index[self.effort_joint]] = self.plant.u_applied
        self.pub.publish(joint_state_of(self.names, pos, vel, eff, stamp))


def joint_state_of(names: list[str], position: list[float], velocity: list[float], effort: list[float],
                   stamp: common.StampLike) -> JointState:
    msg = JointState()
    msg.header.stamp = common.ros_time(stamp)
    msg.name = names
    msg.position = position
    msg.velocity = velocity
    msg.effort = effort
    return msg


__all__ = ["CommandSink", "CommandSource", "JointPublisher", "JointStateError", "JointStateReader",
           "joint_state_of"]
