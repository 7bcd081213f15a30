"""The whole stack in one process on one executor (``sccdc run --composed``).

The same node classes as the separate executables; the parameters of ``--ros-args`` apply
to each. ``--executor events`` (default) uses ``rclpy.experimental.EventsExecutor``,
``--executor single`` the ``SingleThreadedExecutor`` (see bench/ros_bench.py for why).
"""

from __future__ import annotations

import argparse
import os
import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.utilities import remove_ros_args

from ..core.errors import ConfigError
from .common import EXECUTORS, make_executor


def main(args: list[str] | None = None) -> int:
    argv = sys.argv if args is None else args
    parser = argparse.ArgumentParser(prog="composed")
    parser.add_argument("--executor", choices=EXECUTORS, default=os.environ.get("SCCDC_EXECUTOR", "events"))
    opts = parser.parse_args(remove_ros_args(argv)[1:])
    rclpy.init(args=argv)
    from plant_sim.plant_node import PlantSimNode

    from .controller_node import ControllerNode
    from .eso_node import EsoNode
    from .recorder_node import RecorderNode

    nodes: list[Node] = []
    code = 0
    executor = make_executor(opts.executor)
    recorder: RecorderNode | None = None
    try:
        recorder = RecorderNode()
        nodes = [recorder, EsoNode(), ControllerNode(), PlantSimNode()]
        for node in nodes:
            executor.add_node(node)  # type: ignore[attr-defined]
        while rclpy.ok() and not recorder.finished:
            executor.spin_once(timeout_sec=0.1)  # type: ignore[attr-defined]
        if recorder.finished:
            recorder.drain(lambda: executor.spin_once(timeout_sec=0.02))  # type: ignore[attr-defined]
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ConfigError as exc:
        print(f"config error: {exc}", file=sys.stderr, flush=True)
        code = 2
    finally:
        if recorder is not None:
            recorder.close()
            if not recorder.audit()["recorded_equals_published"]:
                code = code or 3
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    raise SystemExit(main())
