<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>scoop_description</name>
  <version>0.1.0</version>
  <description>The work cell's geometry (tray, camera, UR5e base, scoop tool, measuring pose) and the UR5e's kinematic model: one source for every package, with a pure loader.</description>
  <maintainer email="scoop@example.com">scoop developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
