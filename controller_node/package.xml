<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>controller_node</name>
  <version>0.1.0</version>
  <description>railmpc controller node: a core controller behind a safety layer (clamp, slew, watchdog, latched e-stop) and a pluggable actuator driver (topic, null, can).</description>
  <maintainer email="railmpc@example.org">railmpc maintainers</maintainer>
  <license>MIT</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>railmpc_msgs_py</exec_depend>
  <exec_depend>railmpc_core</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-can</exec_depend>
  <exec_depend>python3-cantools</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
