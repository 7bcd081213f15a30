<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>sccdc_controller</name>
  <version>0.1.0</version>
  <description>State constraint control with disturbance compensation (Xu et al., IEEE Access 2019): ESOs, BLF backstepping, baselines, feasibility checks, offline simulator, tuner and the sccdc command line.</description>
  <maintainer email="sccdc@example.invalid">sccdc developers</maintainer>
  <license>Apache-2.0</license>

  <!-- ROS packages the nodes, the recorder and the launch file import -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sccdc_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <!-- Python packages with rosdep keys in rosdistro -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- PyPI-only: no rosdep key exists; ros2_ws/rosdep.yaml defines these (the README says how) -->
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>python3-optuna-pip</exec_depend>
  <exec_depend>python3-mujoco-pip</exec_depend>
  <exec_depend>python3-distributed-pip</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
