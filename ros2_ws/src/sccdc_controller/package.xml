<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>sccdc_controller</name>
  <version>0.1.0</version>
  <description>State constraint control with disturbance compensation (Xu et al., IEEE Access 2019): ESOs, BLF backstepping, baselines, feasibility checks, offline simulator and the sccdc command line.</description>
  <maintainer email="sccdc@example.invalid">sccdc developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sccdc_msgs</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
