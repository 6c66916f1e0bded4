<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>railmpc_bringup</name>
  <version>0.1.0</version>
  <description>railmpc bring-up: the railmpc up orchestrator (separate node processes, own ROS domain, clean stop, JSON summary) and the shipped parameters.</description>
  <maintainer email="railmpc@example.org">railmpc maintainers</maintainer>
  <license>MIT</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>railmpc_msgs_py</exec_depend>
  <exec_depend>track_node</exec_depend>
  <exec_depend>sim_node</exec_depend>
  <exec_depend>controller_node</exec_depend>
  <exec_depend>recorder</exec_depend>
  <exec_depend>railmpc_core</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
