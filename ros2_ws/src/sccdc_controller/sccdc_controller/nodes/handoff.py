"""The in-process link between the ESO and the controller of one control process.

With both nodes in one process (``--compose eso,controller``, ``--composed``), a topic
between them costs a serialization, a DDS delivery and an executor dispatch each way,
per sample, twice over (plant/state to the controller, eso/estimate to it), plus the
command back to the ESO where a JointState input needs it. The link replaces those
deliveries with calls:

- the ESO hands each sample and its observer state ``q`` to the controller, which answers
  at once, inside the ESO's callback; the estimate message is built and published
  afterwards, for the recorder and any other reader, so the state-to-command path holds
  one DDS hop in, one out, and no message built on the way but the command (none at all
  with the plant in the process too, in lockstep: :class:`.common.Tap`);
- the controller hands each command it sends to the ESO's command watch.

What guards the loop stays on that path: the ESO's input and publisher gates run on the
sample first (a sample they refuse reaches no controller). The state gate is one object
shared by both nodes, so each sample is checked once (a second check of the same sample
would only find it a repeat of itself) and the controller's diagnostics count what it
counted; the controller's estimate gate still checks ``q`` (lengths, finiteness,
magnitude, order). In real time the deadline and liveliness events of plant/state, now
requested by the ESO's subscription, go to the controller's watchdog. The numbers are the
same either way (the same calls on the same values), so a composed run still equals the
offline simulator bit for bit.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from rclpy.event_handler import SubscriptionEventCallbacks

from sccdc_msgs.msg import PlantState

from ..core.config import Config
from ..core.errors import ConfigError
from . import topics
from .common import CommandOut, stamp_ns

if TYPE_CHECKING:
    from .controller_node import ControllerNode
    from .eso_node import EsoNode


class Handoff:
    """Set by the two nodes as they are built; used once both exist (before the first spin)."""

    def __init__(self) -> None:
        self.eso: EsoNode | None = None
        self.controller: ControllerNode | None = None

    def join(self) -> None:
        """Called by each node at the end of its construction: once both exist, one state gate."""
        if self.eso is not None and self.controller is not None:
            self.controller.state_gate = self.eso.state_gate

    def _controller(self) -> ControllerNode:
        if self.controller is None:
            raise RuntimeError("the ESO was handed no controller: compose both or neither")
        return self.controller

    def _eso(self) -> EsoNode:
        if self.eso is None:
            raise RuntimeError("the controller was handed no ESO: compose both or neither")
        return self.eso

    def state_events(self) -> SubscriptionEventCallbacks:
        """QoS event callbacks of the ESO's plant/state subscription, for the controller's watchdog."""

        def deadline(info: Any) -> None:
            self._controller().on_deadline(topics.STATE, info)

        def liveliness(info: Any) -> None:
            self._controller().on_liveliness(topics.STATE, info)

        return SubscriptionEventCallbacks(deadline=deadline, liveliness=liveliness)

    def sample(self, st: PlantState, q: tuple[float, ...]) -> None:
        """A sample the (shared) state gate passed as new, with ``q`` after it: answered now."""
        self._controller().on_handed(st, q)

    def repeat(self, st: PlantState) -> None:
        """A sample the plant re-sent: the controller re-sends its answer (or answers, if it could not yet)."""
        self._controller().on_handed_repeat(st)

    def command(self, cmd: CommandOut) -> None:
        """A command the controller sent, to the ESO's watch of the command stream."""
        self._eso().take_command(cmd.seq, cmd.state_seq, stamp_ns(cmd), cmd.u)


def chosen(cfg: Config, node: str, link: Handoff | None) -> Handoff | None:
    """The link a node uses: the one it was given where ``compose.handoff`` is on, else None.

    Raises ConfigError (exit 2) where the parameter asks for a link this process does not have.
    """
    if not cfg.params["compose.handoff"]:
        return None
    if link is None:
        raise ConfigError(f"compose.handoff = true, but this {node} runs without the "
                          f"{'controller' if node == 'ESO' else 'ESO'}: it needs both in one process "
                          "(composed --nodes eso,controller, or the whole stack); valid here: false")
    return link
