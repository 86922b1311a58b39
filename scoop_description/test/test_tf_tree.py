"""The cell's frame tree: its edges are cell.yaml's poses and the DH chain, composed the tf way."""

from __future__ import annotations

import numpy as np
import pytest

from scoop_description import CELL, UR5E
from scoop_description.kinematics import dh_frames, fk_base_flange
from scoop_description.tf_tree import (
    BASE_LINK,
    CAMERA_FRAME,
    SCOOP_TIP,
    TOOL0,
    TOOL0_CONTROLLER,
    TRAY,
    UR_BASE,
    FrameError,
    FrameTransform,
    arm_transforms,
    joint_vector,
    lookup,
    static_transforms,
)
from scoop_description.transforms import invert_transform, matrix_from_pose

Q = np.array([-3.1, -1.4, -1.9, -1.3, 1.6, 0.4])


def tree(q=Q, **kwargs) -> list[FrameTransform]:
    return static_transforms(CELL, **kwargs) + arm_transforms(q)


def test_base_link_to_camera_is_the_cells_camera_in_the_base_frame():
    T_base_camera = invert_transform(matrix_from_pose(CELL.T_tray_base)) @ matrix_from_pose(
        CELL.T_tray_camera
    )
    np.testing.assert_allclose(lookup(tree(), BASE_LINK, CAMERA_FRAME), T_base_camera, atol=1e-12)
    np.testing.assert_allclose(
        lookup(tree(), TRAY, BASE_LINK), matrix_from_pose(CELL.T_tray_base), atol=1e-12
    )
    # and the other way round: the inverse
    np.testing.assert_allclose(
        lookup(tree(), CAMERA_FRAME, BASE_LINK), invert_transform(T_base_camera), atol=1e-12
    )


def test_scoop_tip_is_forward_kinematics_then_the_tool_frame():
    for q in (Q, np.array(CELL.q_observe), np.zeros(6)):
        expected = fk_base_flange(q) @ matrix_from_pose(CELL.T_flange_tip)
        np.testing.assert_allclose(lookup(tree(q), BASE_LINK, SCOOP_TIP), expected, atol=1e-12)
        # the tip in the tray frame crosses the root: tray <- base_link <- tool0 <- scoop_tip
        T_tray_tip = matrix_from_pose(CELL.T_tray_base) @ expected
        np.testing.assert_allclose(lookup(tree(q), TRAY, SCOOP_TIP), T_tray_tip, atol=1e-12)


def test_ur_base_is_dh_frame_zero():
    np.testing.assert_allclose(lookup(tree(), BASE_LINK, UR_BASE), dh_frames(Q)[0], atol=1e-12)
    base_tool0 = invert_transform(dh_frames(Q)[0]) @ dh_frames(Q)[6]
    np.testing.assert_allclose(lookup(tree(), UR_BASE, TOOL0), base_tool0, atol=1e-12)


def test_a_calibration_replaces_the_cells_camera_pose_and_options_drop_edges():
    calibrated = [0.01, -0.02, 0.91, 3.1, 0.01, -0.02]
    edges = tree(T_tray_camera=calibrated, camera_frame="cam")
    np.testing.assert_allclose(lookup(edges, TRAY, "cam"), matrix_from_pose(calibrated), atol=1e-12)
    children = {e.child for e in static_transforms(CELL, camera=False, arm=False)}
    assert children == {TRAY, SCOOP_TIP}
    assert {e.child for e in static_transforms(CELL, arm=False, tool=False)} == {TRAY, CAMERA_FRAME}
    with_tcp = {e.child for e in static_transforms(CELL, tool0_controller=True)}
    assert with_tcp == {TRAY, CAMERA_FRAME, UR_BASE, SCOOP_TIP, TOOL0_CONTROLLER}
    np.testing.assert_allclose(lookup(tree(tool0_controller=True), TOOL0, TOOL0_CONTROLLER), np.eye(4))


def test_lookup_refuses_what_is_not_a_tree():
    with pytest.raises(FrameError, match="not in the tree"):
        lookup(tree(), BASE_LINK, "nowhere")
    with pytest.raises(FrameError, match="not connected"):
        lookup(static_transforms(CELL, arm=False), BASE_LINK, SCOOP_TIP)
    with pytest.raises(FrameError, match="two parents"):
        lookup([*tree(), FrameTransform(TRAY, TOOL0, np.eye(4))], BASE_LINK, TOOL0)
    with pytest.raises(FrameError, match="cycle"):
        lookup([FrameTransform("a", "b", np.eye(4)), FrameTransform("b", "a", np.eye(4))], "a", "b")


def test_joint_vector_orders_by_name_and_refuses_missing_or_bad_joints():
    names = list(reversed(UR5E.joint_names))
    q = joint_vector(names, list(reversed(Q.tolist())))
    np.testing.assert_array_equal(q, Q)
    extra = joint_vector([*UR5E.joint_names, "gripper"], [*Q.tolist(), 9.0])
    np.testing.assert_array_equal(extra, Q)
    with pytest.raises(FrameError, match="lacks wrist_3_joint"):
        joint_vector(UR5E.joint_names[:5], Q[:5])
    with pytest.raises(FrameError, match="finite"):
        joint_vector(UR5E.joint_names, [*Q[:5], float("nan")])
    with pytest.raises(FrameError, match="positions"):
        joint_vector(UR5E.joint_names, Q[:5])
