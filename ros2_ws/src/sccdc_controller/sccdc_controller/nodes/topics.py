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
#: ros2_control's conventions (joint_state_broadcaster, a forward command controller)
JOINT_STATES = "joint_states"
EFFORT_COMMANDS = "effort_controller/commands"

#: what the recorder records (relative), and the loop's topics among them
RECORDED = (STATE, ESTIMATE, COMMAND, STATUS, DIAGNOSTICS, CLOCK, STOP)
LOOP = (STATE, ESTIMATE, COMMAND, STATUS)
