"""Launch the sccdc stack on a full ROS 2 install: the run ``sccdc run`` makes, process for process.

    ros2 launch sccdc_controller sccdc.launch.py config:=/path/to/example1.yaml controller:=sccdc bag:=run1

Starts the processes ``sccdc run`` starts by default (``sccdc_controller.runner.process_groups``
of ``runner.chosen_compose``): in lockstep the plant, the ESO, and the controller with the
recorder in one process (the ``composed`` executable, ``--nodes recorder,controller``: the
raw ring's three processes); in real time the four executables apart. Each gets the params
file and the same overrides (``sccdc_controller.launching.stack_overrides``: the controller,
``lockstep.recorder``, and for the recorder ``bag.path`` and ``bag.expect_samples =
duration_s / dt_s + 1``). The recorder stops by itself when the run is recorded, writing
``run.json`` and ``recording.json`` into the bag, so ``sccdc report BAG`` works on it; its
process then ends and the launch shuts down. Without launch (the PyPI wheels), ``sccdc run``.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from sccdc_controller.launching import stack_overrides, stack_processes

#: the node name of each single-node executable (their own defaults, named for launch's log prefix)
NAMES = {"recorder": "recorder", "eso": "eso", "controller": "controller", "plant": "plant_sim"}


def _stack(context, *args, **kwargs):
    config = LaunchConfiguration("config").perform(context)
    common, recorder_params = stack_overrides(config, LaunchConfiguration("controller").perform(context),
                                              LaunchConfiguration("bag").perform(context))
    actions = []
    recorder = None
    for group, package, executable, arguments in stack_processes(config):
        params = [config, recorder_params if "recorder" in group else common]
        # a process of several nodes takes no name: one would rename every node in it
        named = {"name": NAMES[group[0]]} if len(group) == 1 else {}
        node = Node(package=package, executable=executable, arguments=list(arguments), parameters=params,
                    output="screen", **named)
        if "recorder" in group:
            recorder = node
        actions.append(node)
    # the run is over when the recorder has it all: end the launch, as sccdc run does
    actions.append(RegisterEventHandler(OnProcessExit(target_action=recorder, on_exit=[EmitEvent(event=Shutdown(
        reason="the recorder has the whole run"))])))
    return actions


def generate_launch_description():
    default_config = os.path.join(get_package_share_directory("sccdc_controller"), "config", "example1.yaml")
    return LaunchDescription([
        DeclareLaunchArgument("config", default_value=default_config, description="example params file"),
        DeclareLaunchArgument("controller", default_value="sccdc", description="sccdc|fnrcdc|flc|rfc|pi"),
        DeclareLaunchArgument("bag", default_value="sccdc_bag", description="bag directory to write (new)"),
        OpaqueFunction(function=_stack),
    ])
