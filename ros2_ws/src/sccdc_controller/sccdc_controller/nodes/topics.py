"""Every topic name of the stack, relative, so a namespace or a remap moves the whole stack.

Under ``-r __ns:=/r1`` the state is ``/r1/plant/state``, and so on for every node, the
recorder included; two stacks in two namespaces run side by side in one domain. In the
root namespace the names resolve to the usual ``/plant/state``, ``/diagnostics``,
``/clock``.
"""

from __future__ import annotations

STATE = "plant/state"
ESTIMATE = "eso/estimate"
COMMAND = "controller/command"
STATUS = "controller/status"
DIAGNOSTICS = "diagnostics"
CLOCK = "clock"
STOP = "supervisor/stop"
#: the recorder's start-up handshake (latched): every reader of it has matched its publisher
RECORDER_READY = "recorder/ready"
#: ros2_control's conventions (joint_state_broadcaster, a forward command controller)
JOINT_STATES = "joint_states"
EFFORT_COMMANDS = "effort_controller/commands"

#: what the recorder records (relative), and the loop's topics among them (sccdc interfaces)
RECORDED = (STATE, ESTIMATE, COMMAND, STATUS, DIAGNOSTICS, CLOCK, STOP)
LOOP = (STATE, ESTIMATE, COMMAND, STATUS)


def recorded(state: str, command: str) -> tuple[str, ...]:
    """What the recorder records with the config's ``interface.state`` and ``interface.command``.

    plant/state is recorded with either interface: with joint_state the plant publishes it
    too, as the evaluation's truth (x_true, Delta); a real robot has none.
    """
    cmd = EFFORT_COMMANDS if command == "float64_multi_array" else COMMAND
    return (STATE, *((JOINT_STATES,) if state == "joint_state" else ()), ESTIMATE, cmd, STATUS, DIAGNOSTICS, CLOCK,
            STOP)


def loop(command: str) -> tuple[str, ...]:
    """The topics whose headers carry our sequence numbers (audited; a sample is complete with all)."""
    return (STATE, ESTIMATE, *((COMMAND,) if command != "float64_multi_array" else ()), STATUS)
