# The perception nodes on their own (camera topics from scoop_sim or a RealSense driver).
nodes:
  - package: scoop_perception
    executable: capture_node
    name: scoop_capture
    parameters: [package://scoop_description/config/cell.yaml, perception.yaml]
  - package: scoop_perception
    executable: patch_node
    name: scoop_patches
    parameters: [package://scoop_description/config/cell.yaml, perception.yaml]
  - package: scoop_perception
    executable: volume_node
    name: scoop_volume
    parameters: [package://scoop_description/config/cell.yaml, perception.yaml]
