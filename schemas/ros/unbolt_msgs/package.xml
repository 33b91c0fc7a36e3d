<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>unbolt_msgs</name>
  <version>0.1.0</version>
  <description>Messages of unbolt demonstration logs (action primitives, symbolic readings, episode boundaries, simulator ground truth) and the interface between unbolt's agent and a cell (the RunPrimitive action, the StartEpisode service, the Belief topic).</description>
  <maintainer email="unbolt@example.invalid">unbolt developers</maintainer>
  <license>MIT OR Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>
  <depend>builtin_interfaces</depend>
  <depend>action_msgs</depend>
  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
