# The whole simulated graph of a sampling mission: the MuJoCo cell stands in for the UR5e,
# the RealSense and the compliance controller; everything above it is what the lander runs.
# Start it with `scoop_launch sim_mission` (or tools/mission.sh, which also runs a mission).
# Every node gets the cell geometry (cell.yaml); node-specific settings follow it.
# The mission node, the scorer and the arm driver respawn when they die (a crash, kill -9):
# scoop_mission then sends its goal again and the mission resumes from its record. Required
# nodes stop the graph only when they stay down (no respawn, or max_restarts spent).
nodes:
  - package: scoop_sim
    executable: sim_node
    name: scoop_sim
    parameters:
      - package://scoop_description/config/cell.yaml
      - {align_depth.enable: true}  # as config/vendor/realsense.yaml: realsense-ros's default is off
    required: true
  # What the real cell's operator does before a mission (scoop_bringup/README.md): the simulator's
  # controller manager, like the UR driver's, starts with cartesian_compliance_controller inactive
  # and scaled_joint_trajectory_controller holding the joints; one switch_controller call swaps them.
  - package: scoop_bringup
    executable: scoop_switch_controllers
    name: scoop_switch_controllers
    arguments: [--activate, cartesian_compliance_controller, --deactivate, scaled_joint_trajectory_controller,
                --strict, --controller-manager-timeout, "180"]   # the simulator may take a minute to start
    one_shot: true                # exits 0 once switched; scoop_mission waits for it before its goal
  - package: scoop_bringup
    executable: tf_node
    name: scoop_tf
    parameters:
      - package://scoop_description/config/cell.yaml
      - {tool0_controller: true}  # no UR driver here: the simulator's wrench frame hangs on tool0
    required: false               # /tf_static and /tf are for viewers and records; no node reads them
    respawn: true
    respawn_delay: 1.0
    max_restarts: 5
  - package: scoop_perception
    executable: capture_node
    name: scoop_capture
    parameters:
      - package://scoop_description/config/cell.yaml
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
      - {opening.x_min: -0.11}    # the simulated bowl is 0.11 m from its edge to its back wall
    required: true
  - package: scoop_model
    executable: scoring_node
    name: scoop_scorer
    parameters:
      - package://scoop_description/config/cell.yaml
      - {num_threads: 2}          # model_path empty = scoop_model's committed default model
    required: false               # without a model, vol-max missions still run; the others fail with SCORING_FAILED
    respawn: true
    respawn_delay: 1.0
    max_restarts: 5
  - package: scoop_planner
    executable: trajectory_node
    name: scoop_trajectory
    parameters:
      - package://scoop_description/config/cell.yaml
    required: true
  - package: scoop_arm_driver
    executable: arm_driver_node
    name: scoop_arm_driver
    parameters:
      - package://scoop_description/config/cell.yaml
      - {state_timeout: 2.0}      # the simulator shares 2 CPU cores with the graph: allow slow state updates
      - {use_sim_time: true}      # stream scoops on the simulator's /clock (it runs slower than real time when loaded)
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
      - {timeouts.wait_for_server: 30.0}  # a respawned scorer or driver needs ~10 s to serve again
    required: true
    respawn: true
    respawn_delay: 1.0
    max_restarts: 5
