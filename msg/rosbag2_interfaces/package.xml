<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rosbag2_interfaces</name>
  <version>0.26.0</version>
  <description>The service and message definitions of ros2 bag's player and recorder, built by gnc_replay where ROS 2 does not provide them, so clients written for the rosbag2 player drive gnc_replay's player unchanged.</description>
  <maintainer email="gnc-replay@example.org">gnc_replay developers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>builtin_interfaces</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
