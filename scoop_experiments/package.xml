<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>scoop_experiments</name>
  <version>0.1.0</version>
  <description>The experiments on top of every other package: data collection (scoop_collect), the closed-loop protocol (scoop_closed_loop), the sampling-mission CLI (scoop_mission) and every benchmark.</description>
  <maintainer email="scoop@example.com">scoop developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>scoop_description</exec_depend>
  <exec_depend>scoop_msgs</exec_depend>
  <exec_depend>scoop_perception</exec_depend>
  <exec_depend>scoop_sim</exec_depend>
  <exec_depend>scoop_model</exec_depend>
  <exec_depend>scoop_planner</exec_depend>
  <exec_depend>scoop_bringup</exec_depend>
  <exec_depend>scoop_arm_driver</exec_depend>
  <exec_depend>scoop_node</exec_depend>
  <exec_depend>action_msgs</exec_depend>
  <exec_depend>controller_manager_msgs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-pyarrow</exec_depend>
  <exec_depend>python3-ray</exec_depend>
  <exec_depend>python3-torch</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>geometry_msgs</test_depend>
  <test_depend>sensor_msgs</test_depend>
  <test_depend>python3-mcap</test_depend>
  <test_depend>python3-mcap-ros2</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-safetensors</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
