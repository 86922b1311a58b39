<?xml version="1.0"?>
<robot name="scoop_cell">
  <link name="base_link" />
  <link name="base" />
  <link name="tray">
    <visual>
      <origin xyz="0.0 0.0 -0.01" rpy="0.0 0.0 0.0" />
      <geometry>
        <box size="0.94 0.64 0.02" />
      </geometry>
      <material name="tray_1">
        <color rgba="0.6 0.6 0.6 1" />
      </material>
    </visual>
    <visual>
      <origin xyz="0.46 0.0 0.1" rpy="0.0 0.0 0.0" />
      <geometry>
        <box size="0.02 0.64 0.2" />
      </geometry>
      <material name="tray_2">
        <color rgba="0.6 0.6 0.6 1" />
      </material>
    </visual>
    <visual>
      <origin xyz="-0.46 0.0 0.1" rpy="0.0 0.0 0.0" />
      <geometry>
        <box size="0.02 0.64 0.2" />
      </geometry>
      <material name="tray_3">
        <color rgba="0.6 0.6 0.6 1" />
      </material>
    </visual>
    <visual>
      <origin xyz="0.0 0.31 0.1" rpy="0.0 0.0 0.0" />
      <geometry>
        <box size="0.9 0.02 0.2" />
      </geometry>
      <material name="tray_4">
        <color rgba="0.6 0.6 0.6 1" />
      </material>
    </visual>
    <visual>
      <origin xyz="0.0 -0.31 0.1" rpy="0.0 0.0 0.0" />
      <geometry>
        <box size="0.9 0.02 0.2" />
      </geometry>
      <material name="tray_5">
        <color rgba="0.6 0.6 0.6 1" />
      </material>
    </visual>
  </link>
  <link name="camera_color_optical_frame" />
  <link name="tool0" />
  <link name="scoop_tip">
    <visual>
      <origin xyz="-0.06 0.0 0.02" rpy="0.0 0.0 0.0" />
      <geometry>
        <box size="0.12 0.08 0.04" />
      </geometry>
      <material name="scoop_tip_1">
        <color rgba="0.8 0.5 0.2 1" />
      </material>
    </visual>
  </link>
  <link name="dh_1" />
  <link name="dh_2" />
  <link name="dh_3" />
  <link name="dh_4" />
  <link name="dh_5" />
  <link name="dh_6" />
  <joint name="base_link-base_fixed_joint" type="fixed">
    <parent link="base_link" />
    <child link="base" />
    <origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 3.141592653589793" />
  </joint>
  <joint name="base_link-tray_fixed_joint" type="fixed">
    <parent link="base_link" />
    <child link="tray" />
    <origin xyz="0.0 0.5 -0.3" rpy="0.0 0.0 0.0" />
  </joint>
  <joint name="tray-camera_fixed_joint" type="fixed">
    <parent link="tray" />
    <child link="camera_color_optical_frame" />
    <origin xyz="0.0 0.0 0.9" rpy="3.141592653589793 0.0 0.0" />
  </joint>
  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base" />
    <child link="dh_1" />
    <origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0" />
    <axis xyz="0 0 1" />
    <limit lower="-6.283185307" upper="6.283185307" effort="150" velocity="3.14159" />
  </joint>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="dh_1" />
    <child link="dh_2" />
    <origin xyz="0.0 0.0 0.1625" rpy="1.5707963267948966 0.0 0.0" />
    <axis xyz="0 0 1" />
    <limit lower="-6.283185307" upper="6.283185307" effort="150" velocity="3.14159" />
  </joint>
  <joint name="elbow_joint" type="revolute">
    <parent link="dh_2" />
    <child link="dh_3" />
    <origin xyz="-0.425 0.0 0.0" rpy="0.0 0.0 0.0" />
    <axis xyz="0 0 1" />
    <limit lower="-3.141592654" upper="3.141592654" effort="150" velocity="3.14159" />
  </joint>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="dh_3" />
    <child link="dh_4" />
    <origin xyz="-0.3922 0.0 0.0" rpy="0.0 0.0 0.0" />
    <axis xyz="0 0 1" />
    <limit lower="-6.283185307" upper="6.283185307" effort="28" velocity="3.14159" />
  </joint>
  <joint name="wrist_2_joint" type="revolute">
    <parent link="dh_4" />
    <child link="dh_5" />
    <origin xyz="0.0 0.0 0.1333" rpy="1.5707963267948966 0.0 0.0" />
    <axis xyz="0 0 1" />
    <limit lower="-6.283185307" upper="6.283185307" effort="28" velocity="3.14159" />
  </joint>
  <joint name="wrist_3_joint" type="revolute">
    <parent link="dh_5" />
    <child link="dh_6" />
    <origin xyz="0.0 0.0 0.0997" rpy="-1.5707963267948966 0.0 0.0" />
    <axis xyz="0 0 1" />
    <limit lower="-6.283185307" upper="6.283185307" effort="28" velocity="3.14159" />
  </joint>
  <joint name="flange-tool0_fixed_joint" type="fixed">
    <parent link="dh_6" />
    <child link="tool0" />
    <origin xyz="0.0 0.0 0.0996" rpy="0.0 0.0 0.0" />
  </joint>
  <joint name="tool0-scoop_tip_fixed_joint" type="fixed">
    <parent link="tool0" />
    <child link="scoop_tip" />
    <origin xyz="0.0 0.0 0.16" rpy="0.0 -1.5707963267948963 0.0" />
  </joint>
</robot>
