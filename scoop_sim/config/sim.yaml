# Parameters of the simulator process (apply after scoop_description/config/cell.yaml).
/scoop_sim:
  ros__parameters:
    seed: 0                  # first terrain's seed (topography, composition, hidden packing)
    terrain_spec: ""         # YAML terrain spec of the first terrain; empty = drawn from the seed
    width: 640               # px, camera image (intrinsics scale with it)
    height: 480
    real_time_factor: 1.0    # simulated s per wall s (physics step fixed by the scene: 4 ms)
    camera_rate: 2.0         # Hz, colour + aligned depth + camera_info (rendered only with subscribers)
    align_depth.enable: true # aligned depth published (realsense-ros's default: off)
    state_rate: 100.0        # Hz of /clock, /joint_states, current_pose, the F/T wrench
    camera_frame: camera_color_optical_frame

/cartesian_compliance_controller:
  ros__parameters:
    solver.publish_state_feedback: true   # ~/current_pose (FZI's default: false)
    stiffness.trans_x: 750.0   # N/m (ScoopAction STIFFNESS_HARD; soft = 250)
    stiffness.trans_y: 750.0
    stiffness.trans_z: 750.0
    stiffness.rot_x: 20.0      # Nm/rad (hard; soft = 6)
    stiffness.rot_y: 20.0
    stiffness.rot_z: 20.0
