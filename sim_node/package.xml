<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>sim_node</name>
  <version>0.1.0</version>
  <description>railmpc sim node: the core's discrete vehicle (railmpc_core.plant) in lock-step or at 1 kHz wall clock, with an actuator-side command timeout.</description>
  <maintainer email="railmpc@example.org">railmpc maintainers</maintainer>
  <license>MIT</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>railmpc_msgs_py</exec_depend>
  <exec_depend>railmpc_core</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
