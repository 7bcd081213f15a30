"""Launch the sccdc stack on a full ROS 2 install: the run ``sccdc run`` makes, node for node.

    ros2 launch sccdc_controller sccdc.launch.py config:=/path/to/example1.yaml controller:=sccdc bag:=run1

Starts the four executables ``sccdc run`` starts (plant, ESO, controller, recorder) with the
params file and the same overrides (``sccdc_controller.launching.stack_overrides``: the
controller, ``lockstep.recorder``, and for the recorder ``bag.path`` and
``bag.expect_samples = duration_s / dt_s + 1``). The recorder stops by itself when the run is
recorded, writing ``run.json`` and ``recording.json`` into the bag, so ``sccdc report BAG``
works on it; the launch then shuts down. Without launch (the PyPI wheels), ``sccdc run``.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from sccdc_controller.launching import stack_overrides


def _stack(context, *args, **kwargs):
    config = LaunchConfiguration("config").perform(context)
    common, recorder_params = stack_overrides(config, LaunchConfiguration("controller").perform(context),
                                              LaunchConfiguration("bag").perform(context))
    recorder = Node(package="sccdc_controller", executable="recorder_node", name="recorder",
                    parameters=[config, recorder_params], output="screen")
    return [
        recorder,
        Node(package="sccdc_controller", executable="eso_node", name="eso", parameters=[config, common],
             output="screen"),
        Node(package="sccdc_controller", executable="controller_node", name="controller",
             parameters=[config, common], output="screen"),
        Node(package="plant_sim", executable="plant_sim", name="plant_sim", parameters=[config, common],
             output="screen"),
        # the run is over when the recorder has it all: end the launch, as sccdc run does
        RegisterEventHandler(OnProcessExit(target_action=recorder, on_exit=[EmitEvent(event=Shutdown(
            reason="the recorder has the whole run"))])),
    ]


def generate_launch_description():
    default_config = os.path.join(get_package_share_directory("sccdc_controller"), "config", "example1.yaml")
    return LaunchDescription([
        DeclareLaunchArgument("config", default_value=default_config, description="example params file"),
        DeclareLaunchArgument("controller", default_value="sccdc", description="sccdc|fnrcdc|flc|rfc|pi"),
        DeclareLaunchArgument("bag", default_value="sccdc_bag", description="bag directory to write (new)"),
        OpaqueFunction(function=_stack),
    ])
