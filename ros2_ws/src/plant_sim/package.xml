<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>plant_sim</name>
  <version>0.1.0</version>
  <description>Plant simulator node of the sccdc stack: the configured plant (the model, or a MuJoCo model) stepped by the core's sampled plant.</description>
  <maintainer email="sccdc@example.invalid">sccdc developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>sccdc_controller</exec_depend>
  <exec_depend>sccdc_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
