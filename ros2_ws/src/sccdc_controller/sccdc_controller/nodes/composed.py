"""Nodes of the stack in one process on one executor (``sccdc run --composed`` / ``--compose``).

``--nodes eso,controller`` makes the control process of a robot's deployment (the plant's
driver and the recorder apart); the default is the whole stack.

The same node classes as the separate executables; the parameters of ``--ros-args`` apply
to each. ``--executor events`` (default) uses ``rclpy.experimental.EventsExecutor``,
``--executor single`` the ``SingleThreadedExecutor`` (see bench/ros_bench.py for why).
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Sequence

from rclpy.utilities import remove_ros_args

from .common import EXECUTORS, StackNode, Tap, precheck, spin_nodes
from .handoff import Handoff

NODES = ("recorder", "eso", "controller", "plant")


def main(args: list[str] | None = None) -> int:
    argv = sys.argv if args is None else args
    code = precheck(argv, "composed")
    if code:
        return code
    parser = argparse.ArgumentParser(prog="composed")
    parser.add_argument("--executor", choices=EXECUTORS, default=os.environ.get("SCCDC_EXECUTOR", "events"))
    parser.add_argument("--supervisor", action="store_true", help="also run the safety supervisor")
    parser.add_argument("--nodes", default=",".join(NODES),
                        help=f"the nodes of this process, comma-separated, of {', '.join(NODES)} (default: all); "
                             "e.g. eso,controller for a control process beside a plant's driver")
    try:
        own = remove_ros_args(argv)[1:]
    except Exception as exc:  # rcl's argument errors (RCLError)
        print(f"composed: invalid ROS arguments: {str(exc).splitlines()[0][:500]}", file=sys.stderr, flush=True)
        return 2
    opts = parser.parse_args(own)
    from plant_sim.plant_node import PlantSimNode

    from .controller_node import ControllerNode
    from .eso_node import EsoNode
    from .recorder_node import RecorderNode
    from .supervisor_node import SupervisorNode

    chosen = [n.strip() for n in opts.nodes.split(",") if n.strip()]
    unknown = [n for n in chosen if n not in NODES]
    if unknown or not chosen or len(set(chosen)) != len(chosen):
        print(f"composed: --nodes {opts.nodes!r}: expected distinct names of {', '.join(NODES)}", file=sys.stderr,
              flush=True)
        return 2
    tap = Tap(chosen)  # the loop's messages published here go to their readers here by call
    link = Handoff() if {"eso", "controller"} <= set(chosen) else None  # used where compose.handoff says so
    classes: dict[str, Callable[[], StackNode]] = {
        "recorder": lambda: RecorderNode(tap=tap), "eso": lambda: EsoNode(handoff=link, tap=tap),
        "controller": lambda: ControllerNode(handoff=link, tap=tap), "plant": lambda: PlantSimNode(tap=tap)}
    makes = [classes[n] for n in NODES if n in chosen]  # the recorder first: it decides the end, and takes the tap
    if opts.supervisor:
        makes.insert(1 if "recorder" in chosen else 0, lambda: SupervisorNode(tap=tap))

    def finished(nodes: Sequence[StackNode]) -> bool:
        # with the recorder here, it decides when the run is over; else a signal does
        return "recorder" in chosen and bool(nodes) and nodes[0].finished

    return spin_nodes(makes, argv, finished=finished, executor_kind=opts.executor)


if __name__ == "__main__":
    raise SystemExit(main())
