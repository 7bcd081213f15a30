"""Launch the sccdc stack on a full ROS 2 install (launch/launch_ros are not on PyPI).

    ros2 launch sccdc_controller sccdc.launch.py config:=/path/to/example1.yaml controller:=sccdc

Starts the same four executables as ``sccdc run`` (plant, ESO, controller, recorder) with
the example's params file. Here, without launch, ``sccdc run`` does the same.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    default_config = os.path.join(get_package_share_directory("sccdc_controller"), "config", "example1.yaml")
    config = LaunchConfiguration("config")
    overrides = {
        "controller.law": LaunchConfiguration("controller"),
        "lockstep.recorder": True,
        "bag.path": LaunchConfiguration("bag"),
    }
    return LaunchDescription([
        DeclareLaunchArgument("config", default_value=default_config, description="example params file"),
        DeclareLaunchArgument("controller", default_value="sccdc", description="sccdc|fnrcdc|flc|rfc|pi"),
        DeclareLaunchArgument("bag", default_value="sccdc_bag", description="bag directory to write"),
        Node(package="sccdc_controller", executable="recorder_node", name="recorder",
             parameters=[config, overrides], output="screen"),
        Node(package="sccdc_controller", executable="eso_node", name="eso",
             parameters=[config, overrides], output="screen"),
        Node(package="sccdc_controller", executable="controller_node", name="controller",
             parameters=[config, overrides], output="screen"),
        Node(package="plant_sim", executable="plant_sim", name="plant_sim",
             parameters=[config, overrides], output="screen"),
    ])
