<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>scoop_model</name>
  <version>0.1.0</version>
  <description>Deep GP with CoDeGa meta-training, baselines, datasets, training, evaluation and the scoring service.</description>
  <maintainer email="scoop@example.com">scoop developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>scoop_msgs</exec_depend>
  <exec_depend>scoop_node</exec_depend>
  <exec_depend>scoop_perception</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>python3-gpytorch</exec_depend>
  <exec_depend>python3-linear-operator</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-pyarrow</exec_depend>
  <exec_depend>python3-safetensors</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-torch</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>

  <test_depend>rcl_interfaces</test_depend>
  <test_depend>scoop_bringup</test_depend>
  <test_depend>python3-pytest</test_depend>

  <!-- gpytorch and safetensors come from PyPI (requirements/base.in); no rosdep keys -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
