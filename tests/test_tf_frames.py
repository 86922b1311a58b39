"""The cell's /tf tree (scoop_description.tf_tree) agrees with the planner's kinematics and the
simulator's scene: scoop_tip from the tree (and from the shipped URDF) is where the planner's IK
puts it and where MuJoCo has the scoop's site, and the camera is where the simulator renders from."""

from __future__ import annotations

import mujoco
import numpy as np

from scoop_description import CELL
from scoop_description.tf_tree import (
    BASE_LINK,
    CAMERA_FRAME,
    SCOOP_TIP,
    TRAY,
    arm_transforms,
    lookup,
    static_transforms,
)
from scoop_description.transforms import matrix_from_pose
from scoop_description.urdf import cell_urdf, link_transform
from scoop_planner.ur5e_kinematics import UR5eKinematics
from scoop_sim.kinematics import site_pose
from scoop_sim.scene import build_model

EDGES = static_transforms(CELL)
URDF = cell_urdf()


def test_scoop_tip_from_the_tree_is_the_planners_forward_kinematics_and_inverts_its_ik():
    kin = UR5eKinematics(T_flange_tool=matrix_from_pose(CELL.T_flange_tip))
    rng = np.random.default_rng(3)
    for q in [np.array(CELL.q_observe), *rng.uniform(-np.pi, np.pi, (5, 6))]:
        T = lookup(EDGES + arm_transforms(q), BASE_LINK, SCOOP_TIP)
        np.testing.assert_allclose(T, kin.fk(q), atol=1e-12)
        for q_ik in kin.ik_all(T):  # every IK solution of that pose gives the same tip on /tf
            np.testing.assert_allclose(
                lookup(EDGES + arm_transforms(q_ik), BASE_LINK, SCOOP_TIP), T, atol=1e-9
            )


def test_the_trees_tray_frame_is_the_simulators_world():
    m = build_model(61, 41)
    d = mujoco.MjData(m)
    for q in np.random.default_rng(4).uniform(-2.5, 2.5, (3, 6)):
        d.qpos[:6] = q
        mujoco.mj_kinematics(m, d)
        T_tip = site_pose(d, m.site("scoop_tip").id)
        np.testing.assert_allclose(lookup(EDGES + arm_transforms(q), TRAY, SCOOP_TIP), T_tip, atol=1e-6)
        # the shipped URDF (scoop_description/urdf) puts scoop_tip there too
        T_tray_tip = np.linalg.inv(link_transform(URDF, q, TRAY)) @ link_transform(URDF, q, SCOOP_TIP)
        np.testing.assert_allclose(T_tray_tip, T_tip, atol=1e-6)
    # MuJoCo's camera looks along its -z with y up; the optical frame along +z with y down
    mujoco.mj_camlight(m, d)  # camera poses are not part of mj_kinematics
    c = m.camera("overhead").id
    T_cam = np.eye(4)
    T_cam[:3, :3], T_cam[:3, 3] = d.cam_xmat[c].reshape(3, 3) @ np.diag([1.0, -1.0, -1.0]), d.cam_xpos[c]
    np.testing.assert_allclose(lookup(EDGES, TRAY, CAMERA_FRAME), T_cam, atol=1e-6)
