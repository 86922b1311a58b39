# The UR5e's kinematic model: the one source of these numbers for the planner's analytic
# kinematics (scoop_planner.ur5e_kinematics) and the simulator's MJCF (scoop_sim.robot).
#
# dh: the standard Denavit-Hartenberg table Universal Robots publishes for the UR5e
# ("DH parameters for calculations of kinematics and dynamics"); link i is
# Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i), the chain ends at the flange `tool0`. base_link
# (ur_description) is the DH base frame turned by pi about z.
# joints: names in the UR ROS driver's order; position limits of ur_description (rad):
# +-2 pi everywhere except the elbow, +-pi.
dh:
  a: [0.0, -0.425, -0.3922, 0.0, 0.0, 0.0]                                              # m
  d: [0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996]                                         # m
  alpha: [1.5707963267948966, 0.0, 0.0, 1.5707963267948966, -1.5707963267948966, 0.0]   # rad: pi/2, 0, 0, pi/2, -pi/2, 0
joints:
  names: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint, wrist_2_joint, wrist_3_joint]
  lower: [-6.283185307179586, -6.283185307179586, -3.141592653589793, -6.283185307179586, -6.283185307179586, -6.283185307179586]
  upper: [6.283185307179586, 6.283185307179586, 3.141592653589793, 6.283185307179586, 6.283185307179586, 6.283185307179586]
