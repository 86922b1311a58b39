# Our nodes of a sampling mission on the real cell: the UR5e under Universal_Robots_ROS2_Driver
# with FZI's cartesian_compliance_controller (vendor/ur_compliance_controller.yaml) and the
# RealSense under realsense-ros 4.x (vendor/realsense.yaml) stand where scoop_sim stands in
# sim_mission.yaml.
# Start the vendor stacks first (README, "Running on the real cell"), then `scoop_launch
# real_cell` in the same ROS_DOMAIN_ID. No node here starts, configures or switches a vendor
# controller: FZI's cartesian_compliance_controller is loaded inactive (spawner --inactive) and
# the operator switches it on in place of the UR driver's scaled_joint_trajectory_controller,
# which holds the same joints, once the arm is at its start pose (README, step 5):
#   ros2 control switch_controllers --deactivate scaled_joint_trajectory_controller \
#     --activate cartesian_compliance_controller --strict
# or, with this workspace only: scoop_switch_controllers --activate cartesian_compliance_controller
#   --deactivate scaled_joint_trajectory_controller --strict   (the same request; exit 0 = switched).
# sim_mission.yaml does that switch at start with a one_shot entry; it is not here because on the
# arm it is a safety step an operator takes (and repeats after the UR driver's controller_stopper
# deactivates the controller when the robot program stops).
#
# Every name our nodes use to reach the vendor stacks is written out below, though most equal
# the nodes' defaults (what the simulator serves), so this file shows the whole wiring;
# tests/test_real_cell_config.py checks it against the vendor YAML files.
nodes:
  - package: scoop_bringup
    executable: tf_node
    name: scoop_tf
    parameters:
      - package://scoop_description/config/cell.yaml
      # the UR driver's robot_state_publisher owns base_link -> ... -> tool0 (and base) and, from
      # the cell's URDF (README, step 1), tool0 -> scoop_tip; its tcp_pose_broadcaster publishes
      # base -> tool0_controller: here only base_link -> tray and tray -> camera_color_optical_frame
      - arm: false
        tool: false
        tool0_controller: false
        calibration: cell          # external: a hand-eye calibration's publisher owns tray -> camera
        camera_frame: camera_color_optical_frame   # realsense-ros: camera name camera
    required: false
    respawn: true
    respawn_delay: 1.0
    max_restarts: 5
  - package: scoop_perception
    executable: capture_node
    name: scoop_capture
    parameters:
      - package://scoop_description/config/cell.yaml
      - color_topic: /camera/camera/color/image_raw                    # realsense-ros: namespace camera, name camera
        depth_topic: /camera/camera/aligned_depth_to_color/image_raw   # only with align_depth.enable
        camera_info_topic: /camera/camera/color/camera_info
        camera_pose_source: tf      # tray -> camera_color_optical_frame from /tf_static: scoop_tf's, or a calibration's
    required: true
  - package: scoop_perception
    executable: patch_node
    name: scoop_patches
    parameters:
      - package://scoop_description/config/cell.yaml
      - {max_patches: 20000}
    required: true
  - package: scoop_perception
    executable: volume_node
    name: scoop_volume
    parameters:
      - package://scoop_description/config/cell.yaml
      # opening.*: the bowl interior in scoop_tip (perception's defaults, 0.10 m behind the edge);
      # measure the real scoop and set them here
    required: true
  - package: scoop_model
    executable: scoring_node
    name: scoop_scorer
    parameters:
      - package://scoop_description/config/cell.yaml
      - {num_threads: 2}          # model_path empty = scoop_model's committed default model
    required: false               # without a model, vol-max missions still run
    respawn: true
    respawn_delay: 1.0
    max_restarts: 5
  - package: scoop_planner
    executable: trajectory_node
    name: scoop_trajectory
    parameters:
      - package://scoop_description/config/cell.yaml
      - {joint_states_topic: /joint_states}   # the UR driver's joint_state_broadcaster
    required: true
  - package: scoop_arm_driver
    executable: arm_driver_node
    name: scoop_arm_driver
    parameters:
      - package://scoop_description/config/cell.yaml
      - use_sim_time: false                                  # wall time: the real arm has no /clock
        controller: /cartesian_compliance_controller         # its target_frame, current_pose, set_parameters
        base_frame: base_link                                # = the controller's robot_base_link
        wrench_topic: /force_torque_sensor_broadcaster/wrench
        zero_ft_service: /io_and_status_controller/zero_ftsensor
    required: true
    respawn: true
    respawn_delay: 1.0
    max_restarts: 5
  - package: scoop_bringup
    executable: lifecycle_node    # the driver is a lifecycle node: it commands nothing until activated
    name: scoop_lifecycle
    parameters:
      - {node_names: [/scoop_arm_driver]}   # configured and activated at start, and again after a respawn
    required: false
    respawn: true
    respawn_delay: 1.0
    max_restarts: 5
  - package: scoop_planner
    executable: mission_node
    name: scoop_mission
    parameters:
      - package://scoop_description/config/cell.yaml
      - package://scoop_planner/config/mission.yaml
      - joint_states_topic: /joint_states
        timeouts.wait_for_server: 30.0    # a respawned scorer or driver needs ~10 s to serve again
        # the early capture's arm model (spheres on the DH links) holds the simulated arm; the real
        # UR5e's links sit up to 0.14 m off those lines: capture after the move until it is checked
        observe.early_capture: false
    required: true
    respawn: true
    respawn_delay: 1.0
    max_restarts: 5
