<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>scoop_bringup</name>
  <version>0.1.0</version>
  <description>Graph files, the scoop_launch process supervisor, launch files and test harness for the scoop graph.</description>
  <maintainer email="scoop@example.com">scoop developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>scoop_msgs</exec_depend>
  <exec_depend>scoop_description</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>controller_manager_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>scoop_node</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>python3-foxglove-sdk</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-pytest</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>diagnostic_msgs</test_depend>
  <test_depend>rcl_interfaces</test_depend>
  <test_depend>python3-mcap-ros2</test_depend>
  <test_depend>python3-websockets</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
