"""MJCF of the UR5e with the scoop, built from Universal Robots' published parameters.

Kinematics: the standard DH table UR publishes for the UR5e ("DH parameters for
calculations of kinematics and dynamics"): a, d, alpha and the joint limits from
scoop_description (config/ur5e.yaml); masses and centres of mass (in DH frame i) from the
same table. UR does not publish inertia tensors there; each link's
inertia is that of a solid cylinder of the link's mass and size (stated per link).
Frames follow ur_description: `base_link` is DH frame 0 ("base") turned by pi about z, and
`tool0` (the flange) is DH frame 6. Joint limits: +-2 pi, the elbow +-pi (ur_description);
torque limits 150 Nm (size-3 joints) and 28 Nm (wrists), UR5e data sheet.

The scoop (tool frame `scoop_tip`, cell.T_flange_tip): origin at the middle of the cutting
edge, x along the blade away from the flange, z the opening normal. In that frame the bowl
spans x in [-SCOOP_LENGTH, 0], y in +-SCOOP_WIDTH/2; its bottom is flat at z = -SCOOP_LIP
behind x = -SCOOP_RAMP and ramps up to the edge (z = 0) in front; side and back walls rise to
z = SCOOP_WALL. A handle joins the back wall to the flange.
"""

from __future__ import annotations

import math

import numpy as np

from scoop_description import CELL, UR5E
from scoop_description.kinematics import dh_transform
from scoop_description.transforms import matrix_from_pose, quaternion_from_rotation, rot_y

UR5E_A = UR5E.dh_a  # m
UR5E_D = UR5E.dh_d  # m
UR5E_ALPHA = UR5E.dh_alpha  # rad
UR5E_MASS = (3.761, 8.058, 2.846, 1.37, 1.3, 0.365)  # kg
UR5E_COM = (  # m, in DH frame i
    (0.0, -0.02561, 0.00193),
    (0.2125, 0.0, 0.11336),
    (0.15, 0.0, 0.0265),
    (0.0, -0.0018, 0.01634),
    (0.0, 0.0018, 0.01634),
    (0.0, 0.0, -0.001159),
)
# (radius, length, axis of the cylinder in DH frame i) used for the inertia estimate
UR5E_CYLINDER = (
    (0.060, 0.15, "z"),
    (0.060, -UR5E_A[1], "x"),
    (0.045, 0.392, "x"),
    (0.040, 0.12, "z"),
    (0.040, 0.12, "z"),
    (0.040, 0.05, "z"),
)
JOINT_NAMES: tuple[str, ...] = UR5E.joint_names
JOINT_LIMITS = tuple(zip(UR5E.joint_lower, UR5E.joint_upper, strict=True))
TORQUE_LIMITS = (150.0, 150.0, 150.0, 28.0, 28.0, 28.0)  # Nm
JOINT_DAMPING = (2.0, 2.0, 1.5, 0.5, 0.5, 0.5)  # Nms/rad, viscous friction of the gearboxes
# kg m^2, motor rotor inertia seen through the ~101:1 harmonic drives (rotor ~3e-5 and
# ~7e-6 kg m^2 for the size-3 and size-1 joints, estimated): it dominates the wrist inertia
JOINT_ARMATURE = (0.3, 0.3, 0.3, 0.07, 0.07, 0.07)

SCOOP_WIDTH = CELL.scoop_width  # m
SCOOP_LENGTH = 0.11  # m, edge to back wall
SCOOP_RAMP = 0.04  # m, length of the ramp behind the edge
SCOOP_LIP = 0.03  # m, depth of the flat bottom below the edge
SCOOP_WALL = 0.015  # m, side/back wall height above the edge
SCOOP_THICKNESS = 0.002  # m, sheet thickness
SCOOP_MASS = 0.35  # kg, steel scoop and handle


def _fmt(v: np.ndarray | tuple) -> str:
    return " ".join(f"{float(x):.6g}" for x in v)


def _quat(R: np.ndarray) -> str:
    x, y, z, w = quaternion_from_rotation(R)
    return _fmt((w, x, y, z))


def _cyl_inertia(m: float, r: float, length: float, axis: str) -> np.ndarray:
    ia = 0.5 * m * r * r
    it = m * (3 * r * r + length * length) / 12.0
    return {"x": np.array([ia, it, it]), "y": np.array([it, ia, it]), "z": np.array([it, it, ia])}[axis]


def scoop_geoms_xml() -> str:
    """The scoop's geoms in the scoop_tip frame (opening normal +z, blade along +x)."""
    L, R, P, W, w, t = SCOOP_LENGTH, SCOOP_RAMP, SCOOP_LIP, SCOOP_WALL, SCOOP_WIDTH, SCOOP_THICKNESS
    ramp_len = math.hypot(R, P)
    # the ramp rises from the flat bottom (z = -P at x = -R) to the cutting edge (z = 0 at x = 0):
    # its long axis is (cos, 0, sin)(ramp_pitch), i.e. a rotation about y by -ramp_pitch
    ramp_pitch = math.atan2(P, R)
    ramp_q = _quat(rot_y(-ramp_pitch))
    flat = f'<geom name="scoop_bottom" type="box" size="{(L - R) / 2:.5g} {w / 2:.5g} {t / 2:.5g}" pos="{-(L + R) / 2:.5g} 0 {-P - t / 2:.5g}"/>'
    ramp = (
        f'<geom name="scoop_ramp" type="box" size="{ramp_len / 2:.5g} {w / 2:.5g} {t / 2:.5g}" '
        f'pos="{-R / 2:.5g} 0 {-P / 2 - t / 2:.5g}" quat="{ramp_q}"/>'
    )
    wall_h = P + W
    side = "".join(
        f'<geom name="scoop_side_{n}" type="box" size="{L / 2:.5g} {t / 2:.5g} {wall_h / 2:.5g}" '
        f'pos="{-L / 2:.5g} {s * (w / 2 + t / 2):.5g} {(W - P) / 2:.5g}"/>'
        for n, s in (("left", 1), ("right", -1))
    )
    back = (
        f'<geom name="scoop_back" type="box" size="{t / 2:.5g} {w / 2 + t:.5g} {wall_h / 2:.5g}" '
        f'pos="{-L - t / 2:.5g} 0 {(W - P) / 2:.5g}"/>'
    )
    handle_len = CELL.T_flange_tip[2] - L  # to the flange
    handle = (
        f'<geom name="scoop_handle" type="box" size="{handle_len / 2:.5g} 0.012 0.008" '
        f'pos="{-L - handle_len / 2:.5g} 0 0" contype="0" conaffinity="0"/>'
    )
    return flat + ramp + side + back + handle


def robot_body_xml() -> str:
    """The UR5e kinematic tree with the scoop, to be placed in a worldbody."""
    T_tb = matrix_from_pose(CELL.T_tray_base)
    T_fl_tip = matrix_from_pose(CELL.T_flange_tip)
    parts = [
        f'<body name="base_link" pos="{_fmt(T_tb[:3, 3])}" quat="{_quat(T_tb[:3, :3])}">',
        '<geom class="ur_visual" type="cylinder" size="0.075 0.045" pos="0 0 0.045" rgba="0.25 0.3 0.35 1"/>',
        '<body name="base" quat="0 0 0 1">',  # DH frame 0
    ]
    closing = ["</body>", "</body>"]
    parent_T = np.eye(4)  # transform of the current body in the previous DH frame (identity for link 1)
    link_names = (
        "shoulder_link",
        "upper_arm_link",
        "forearm_link",
        "wrist_1_link",
        "wrist_2_link",
        "wrist_3_link",
    )
    for i in range(6):
        pos, R = parent_T[:3, 3], parent_T[:3, :3]
        T_i = dh_transform(UR5E_A[i], UR5E_D[i], UR5E_ALPHA[i])  # frame i in body i (theta = 0)
        com = T_i[:3, :3] @ np.array(UR5E_COM[i]) + T_i[:3, 3]
        r, length, axis = UR5E_CYLINDER[i]
        inertia_dh = _cyl_inertia(UR5E_MASS[i], r, length, axis)
        inertia = np.abs(T_i[:3, :3]) @ inertia_dh  # principal axes of frame i expressed in body i
        lo, hi = JOINT_LIMITS[i]
        parts.append(f'<body name="{link_names[i]}" pos="{_fmt(pos)}" quat="{_quat(R)}">')
        parts.append(f'<inertial pos="{_fmt(com)}" mass="{UR5E_MASS[i]}" diaginertia="{_fmt(inertia)}"/>')
        parts.append(
            f'<joint name="{JOINT_NAMES[i]}" axis="0 0 1" range="{lo:.6g} {hi:.6g}" '
            f'damping="{JOINT_DAMPING[i]}" armature="{JOINT_ARMATURE[i]}" actuatorfrcrange="{-TORQUE_LIMITS[i]} {TORQUE_LIMITS[i]}"/>'
        )
        # visual: a capsule from this joint's origin to the next frame's origin
        p1 = T_i[:3, 3]
        if np.linalg.norm(p1) > 1e-6:
            rad = 0.05 if i < 3 else 0.04
            parts.append(
                f'<geom class="ur_visual" type="capsule" fromto="0 0 0 {_fmt(p1)}" size="{rad}" rgba="0.6 0.65 0.7 1"/>'
            )
        parts.append('<geom class="ur_visual" type="cylinder" size="0.05 0.06" rgba="0.2 0.45 0.7 1"/>')
        closing.append("</body>")
        parent_T = T_i
    # tool0 (flange) = DH frame 6, fixed to wrist_3_link
    parts.append(f'<body name="tool0" pos="{_fmt(parent_T[:3, 3])}" quat="{_quat(parent_T[:3, :3])}">')
    parts.append(
        f'<body name="scoop" childclass="scoop" pos="{_fmt(T_fl_tip[:3, 3])}" quat="{_quat(T_fl_tip[:3, :3])}">'
        f'<inertial pos="{-SCOOP_LENGTH * 0.6:.4g} 0 0" mass="{SCOOP_MASS}" diaginertia="4e-4 6e-4 6e-4"/>'
        '<site name="scoop_tip" pos="0 0 0" size="0.004" group="5"/>'
    )
    parts.append(scoop_geoms_xml())
    parts.append(
        '<body name="scoop_content" pos="0 0 0"><!-- geom off the body frame: MuJoCo then honours run-time geom_pos --><geom name="content" class="content" type="box" '
        'size="0.001 0.001 0.001" pos="-0.05 0 -0.01"/></body>'
    )
    parts.append("</body>")  # scoop
    parts.append("</body>")  # tool0
    parts.extend(reversed(closing))
    return "\n".join(parts)


def robot_defaults_xml() -> str:
    """Default classes used by robot_body_xml."""
    return (
        '<default class="ur_visual"><geom contype="0" conaffinity="0" group="1"/></default>'
        '<default class="scoop"><geom contype="1" conaffinity="2" rgba="0.75 0.75 0.78 1" friction="0.4 0.005 0.0001" '
        'solref="0.004 1" group="1"/></default>'
        '<default class="content"><geom contype="0" conaffinity="0" group="2" rgba="0.8 0.7 0.5 1"/></default>'
    )
