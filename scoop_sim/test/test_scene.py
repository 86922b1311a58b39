"""The MJCF scene: UR5e kinematics from the DH table, the tool frame, warning-free stepping."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from scoop_description import CELL
from scoop_description.kinematics import fk_base_flange
from scoop_description.transforms import matrix_from_pose
from scoop_sim.kinematics import site_pose
from scoop_sim.scene import build_model, camera_fovy
from scoop_sim.sim import Q_READY


@pytest.mark.parametrize("resolution", [(640, 480), (160, 120)])
def test_every_scene_steps_without_mujoco_warnings(resolution):
    m = build_model(181, 121, *resolution)
    d = mujoco.MjData(m)
    d.qpos[:6] = Q_READY
    mujoco.mj_forward(m, d)
    for _ in range(500):
        d.qfrc_applied[:6] = d.qfrc_bias[:6]  # gravity compensation
        mujoco.mj_step(m, d)
    assert [int(w.number) for w in d.warning] == [0] * len(d.warning)
    assert np.all(np.isfinite(d.qpos))


def test_mjcf_kinematics_match_the_dh_table_and_cell_tool_frame():
    m = build_model(181, 121)
    d = mujoco.MjData(m)
    T_tray_base = matrix_from_pose(CELL.T_tray_base)
    for q in np.random.default_rng(0).uniform(-2.5, 2.5, (5, 6)):
        d.qpos[:6] = q
        mujoco.mj_kinematics(m, d)
        b = m.body("tool0").id
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = d.xmat[b].reshape(3, 3), d.xpos[b]
        np.testing.assert_allclose(T, T_tray_base @ fk_base_flange(q), atol=1e-9)
        T_tip = site_pose(d, m.site("scoop_tip").id)
        np.testing.assert_allclose(np.linalg.inv(T) @ T_tip, matrix_from_pose(CELL.T_flange_tip), atol=1e-6)


def test_camera_matches_cell_intrinsics():
    m = build_model(181, 121, 640, 480)
    cam = m.camera("overhead")
    assert m.cam_fovy[cam.id] == pytest.approx(camera_fovy(480))
    fy = 240 / np.tan(np.radians(m.cam_fovy[cam.id]) / 2)
    assert fy == pytest.approx(460.0)
    np.testing.assert_allclose(m.cam_pos[cam.id], CELL.T_tray_camera[:3])
