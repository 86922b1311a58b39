<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>scoop_perception</name>
  <version>0.1.0</version>
  <description>Camera capture, yaw-aligned RGB-D patch extraction and scoop volume measurement.</description>
  <maintainer email="scoop@example.com">scoop developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>scoop_msgs</exec_depend>
  <exec_depend>scoop_description</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>scoop_node</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>

  <test_depend>rcl_interfaces</test_depend>
  <test_depend>scoop_bringup</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
