# The work cell's geometry and limits: the one source of these numbers. The nodes get it as a ROS
# parameter file (applied to all nodes by the wildcard); the pure cores read the same file
# through scoop_description.loader (load_cell), so no other file repeats a number of it.
#
# Frames (REP 103/105): `tray` has its origin at the centre of the tray floor, x along
# the 0.9 m side, y along the 0.6 m side, z up. Poses are [x, y, z, roll, pitch, yaw]
# (m, rad, fixed-axis XYZ).
/**:
  ros__parameters:
    tray.size: [0.9, 0.6, 0.2]                       # inner length (x), width (y), wall height (z), m
    cell.T_tray_base: [0.0, -0.50, 0.30, 0.0, 0.0, 0.0]   # UR5e base_link in the tray frame
    cell.T_tray_camera: [0.0, 0.0, 0.90, 3.141592653589793, 0.0, 0.0]  # camera optical frame: z down, x along tray x
    camera.width: 640
    camera.height: 480
    camera.fx: 460.0
    camera.fy: 460.0
    camera.cx: 319.5
    camera.cy: 239.5
    # Tool frame `scoop_tip`: origin at the centre of the scoop's cutting edge, x along the
    # blade (pointing away from the flange), z the normal of the scoop's opening (up when the
    # scoop holds material), y = z cross x. Fixed on the UR5e flange (tool0) by:
    cell.T_flange_tip: [0.0, 0.0, 0.16, 0.0, -1.5707963267948966, 0.0]
    scoop.width: 0.08                                # m, blade width
    # The measuring pose: scoop_tip in the tray frame, opening up, in the camera's view.
    cell.T_tray_measure: [0.25, -0.15, 0.40, 0.0, 0.0, 0.0]
    # The observing pose: UR5e joints (rad) with the arm folded away from the tray, out of the
    # camera's view (every joint at tray y <= -0.40 m). At the measuring pose the arm hides about
    # a sixth of the tray from the camera, so the mission moves here before each observation, as
    # the databases are rendered; on the planner's preferred IK branch (elbow q3 < 0, sin q5 > 0).
    # The simulator parks the arm here.
    cell.q_observe: [-3.959, -1.2416, -2.2, -1.2713, 1.5713, 0.7534]
    # Force limit on the scoop (norm at scoop_tip) when an ExecuteScoop goal gives none (the arm
    # driver's parameter); the mission pulls a jammed scoop out with twice this.
    default_max_force: 80.0                          # N
    # After an abort (force limit) the arm driver pulls the tool straight up by this much at this
    # peak speed (its retract_height / retract_speed defaults); the simulator's offline scoops
    # (ScoopSim.execute) abort and retract the same way, so a database holds what the cell measures.
    retract_height: 0.1                              # m
    retract_speed: 0.1                               # m/s
    # The largest age of the controller's current_pose and of the F/T wrench while a scoop
    # streams: an older one aborts it (the arm driver's parameter). The preflight's "F/T live"
    # check and the simulated controller's wrench watch judge a stream's age by the same bound.
    state_timeout: 0.5                               # s
