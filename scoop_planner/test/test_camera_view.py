"""When the arm stops hiding the tray from the camera: out of view at the observing pose, in view
at the measuring pose, and the first sample of a move from which it stays out of view."""

from __future__ import annotations

import numpy as np
import pytest

from scoop_description import CELL
from scoop_planner.camera_view import CameraView
from scoop_planner.errors import PlannerError
from scoop_planner.measure_move import plan_to_observe
from scoop_planner.trajectory import ScoopTrajectoryPlanner

Q_OBSERVE = np.array(CELL.q_observe)


@pytest.fixture(scope="module")
def move():
    planner = ScoopTrajectoryPlanner()
    q_measure = planner.measure_pose_joints(Q_OBSERVE)
    return plan_to_observe(q_measure, Q_OBSERVE, planner)


def test_the_arm_hides_the_tray_at_the_measuring_pose_and_not_at_the_observing_pose(move):
    view = CameraView()
    assert view.hides(move.joint_positions[0]) and not view.hides(Q_OBSERVE)


def test_the_move_to_the_observing_pose_clears_the_view_early_and_for_good(move):
    view = CameraView()
    q = move.joint_positions
    first = view.clear_from(q)
    assert view.hides(q[first - 1]) and not any(view.hides(s) for s in q[first:])
    share = move.time_from_start[first] / move.time_from_start[-1]
    print(f"clear at {move.time_from_start[first]:.2f} s of {move.time_from_start[-1]:.2f} s")
    assert share < 0.6  # time left to score and plan while the arm moves on


def test_a_thicker_arm_clears_later_and_one_that_never_clears_gives_the_path_length(move):
    q = move.joint_positions
    firsts = [CameraView(arm_radius=r).clear_from(q) for r in (0.05, 0.08, 0.12)]
    assert firsts == sorted(firsts)
    assert CameraView(arm_radius=1.0).clear_from(q) == len(q)


def test_a_scoop_held_under_the_camera_hides_the_tray():
    view = CameraView()
    planner = ScoopTrajectoryPlanner()
    T_tray_tip = np.eye(4)
    T_tray_tip[:3, 3] = (0.0, 0.0, 0.5)  # above the tray's centre, arm reaching in
    q, _n = planner.kinematics.ik_nearest(planner.config.cell.T_base_tray @ T_tray_tip, Q_OBSERVE)
    assert q is not None and view.hides(q)


def test_bad_sizes_are_refused_with_what_is_allowed():
    with pytest.raises(PlannerError, match="arm_radius must be a finite distance"):
        CameraView(arm_radius=float("nan"))
    with pytest.raises(PlannerError, match="spacing"):
        CameraView(spacing=0.0)
