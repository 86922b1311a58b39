import numpy as np
import pytest

from scoop_description import CELL
from scoop_planner.errors import PlannerError
from scoop_planner.measure_move import plan_to_measure
from scoop_planner.scoop_path import PHASE_DRAG, PHASE_TO_MEASURE
from scoop_planner.trajectory import ScoopTrajectoryPlanner

PARKED = np.array([-np.pi / 2, -1.9, 2.2, -1.87, -np.pi / 2, 0.0])  # arm folded away from the tray


def test_the_move_ends_at_the_measuring_pose_from_the_start_joints_within_slowed_limits():
    planner = ScoopTrajectoryPlanner()
    traj = plan_to_measure(PARKED, planner, speed_scale=0.35)
    np.testing.assert_allclose(traj.joint_positions[0], PARKED, atol=1e-9)
    c = planner.config
    goal = c.cell.T_base_tray @ c.cell.T_tray_measure
    np.testing.assert_allclose(traj.T_base_tip[-1], goal, atol=1e-6)
    assert np.all(np.diff(traj.time_from_start) > 0)
    assert np.all(np.abs(traj.joint_velocities) <= 0.35 * c.joint_limits.max_velocity + 1e-6)
    assert np.all(traj.phase == PHASE_TO_MEASURE)
    z_tip = (c.cell.T_tray_base @ traj.T_base_tip)[:, 2, 3]
    assert z_tip.max() <= 1.0  # the scoop stays inside the cell's workspace
    slow = plan_to_measure(PARKED, planner, speed_scale=0.2)
    assert slow.duration > traj.duration


def test_the_move_stays_low_and_on_the_arms_ik_branch():
    planner = ScoopTrajectoryPlanner()
    home = planner.measure_pose_joints()
    scoop = planner.plan(0.0, 0.0, 0.0, 0.05, 0.1, home)
    low = scoop.joint_positions[np.flatnonzero(scoop.phase == PHASE_DRAG)[-1]]  # stopped in the soil
    traj = plan_to_measure(low, planner)
    q = traj.joint_positions
    assert np.all(np.sign(q[:, 2]) == np.sign(low[2])) and np.all(
        np.sign(np.sin(q[:, 4])) == np.sign(np.sin(low[4]))
    )
    z = (planner.config.cell.T_tray_base @ traj.T_base_tip)[:, 2, 3]
    # Stopped in the soil: first straight up (x, y and orientation kept) above the walls.
    up = np.flatnonzero(z >= 0.25 - 1e-6)[0]
    np.testing.assert_allclose(
        traj.T_base_tip[: up + 1, :2, 3], np.broadcast_to(traj.T_base_tip[0, :2, 3], (up + 1, 2)), atol=1e-4
    )
    np.testing.assert_allclose(traj.T_base_tip[up, :3, :3], traj.T_base_tip[0, :3, :3], atol=1e-4)
    np.testing.assert_allclose(traj.joint_positions[0], low, atol=1e-9)
    with pytest.raises(PlannerError, match="rises to"):
        plan_to_measure(low, planner, max_height=0.2)  # the measuring pose is 0.4 m up
    # An arm stopped higher than max_height may still come down.
    T_high = planner.kinematics.fk(home)
    T_high[2, 3] += 0.3  # base_link z is the tray's z
    high, _ = planner.kinematics.ik_nearest(T_high, home)
    assert plan_to_measure(high, planner, max_height=0.3).duration > 0
    slow = plan_to_measure(PARKED, planner, speed_scale=0.2)
    assert slow.duration > traj.duration


def test_bad_inputs():
    with pytest.raises(PlannerError, match="6 finite"):
        plan_to_measure(np.zeros(5))
    with pytest.raises(PlannerError, match=r"\(0, 1\]"):
        plan_to_measure(PARKED, speed_scale=0.0)


def test_the_move_to_the_observing_pose_ends_at_its_joints_from_the_measuring_pose_or_the_soil():
    from scoop_description import CELL
    from scoop_planner.measure_move import plan_to_observe

    planner = ScoopTrajectoryPlanner()
    q_observe = np.array(CELL.q_observe)
    home = planner.measure_pose_joints(q_observe)
    traj = plan_to_observe(home, q_observe, planner)
    np.testing.assert_allclose(traj.joint_positions[0], home, atol=1e-9)
    np.testing.assert_allclose(traj.joint_positions[-1], q_observe, atol=1e-9)
    assert np.all(np.abs(traj.joint_velocities) <= 0.35 * planner.config.joint_limits.max_velocity + 1e-6)
    # after a scoop stopped in the soil: lifted straight up first, then the same free move
    scoop = planner.plan(0.1, 0.05, 0.0, 0.05, 0.1, home)
    low = scoop.joint_positions[np.flatnonzero(scoop.phase == PHASE_DRAG)[-1]]
    out = plan_to_observe(low, q_observe, planner)
    np.testing.assert_allclose(out.joint_positions[-1], q_observe, atol=1e-9)
    z = (planner.config.cell.T_tray_base @ out.T_base_tip)[:, 2, 3]
    up = np.flatnonzero(z >= 0.25 - 1e-6)[0]
    np.testing.assert_allclose(
        out.T_base_tip[: up + 1, :2, 3], np.broadcast_to(out.T_base_tip[0, :2, 3], (up + 1, 2)), atol=1e-4
    )
    with pytest.raises(PlannerError, match="observing joints"):
        plan_to_observe(home, np.full(6, np.nan), planner)


def test_an_arm_left_in_an_odd_posture_reaches_the_measuring_pose_through_the_observing_joints():
    """A mission node that died mid-move leaves the arm where no straight joint move to the
    measuring pose is free (CI: "arm vs wall -y"); the move then goes through cell.q_observe,
    each leg checked like a direct move, and still ends at the measuring pose."""
    planner = ScoopTrajectoryPlanner()
    q_observe = np.array(CELL.q_observe)
    odd = np.array([-3.472, -1.364, -3.146, -1.048, 0.885, -0.276])
    with pytest.raises(PlannerError, match="no free joint move to the measuring pose"):
        plan_to_measure(odd, planner)
    traj = plan_to_measure(odd, planner, via=(q_observe,))
    q = traj.joint_positions
    np.testing.assert_allclose(q[0], odd, atol=1e-9)
    assert np.min(np.max(np.abs(q - q_observe), axis=1)) < 1e-3  # it passes the observing joints
    c = planner.config
    np.testing.assert_allclose(traj.T_base_tip[-1], c.cell.T_base_tray @ c.cell.T_tray_measure, atol=1e-6)
    assert np.all(traj.phase == PHASE_TO_MEASURE) and np.all(np.diff(traj.time_from_start) > 0)
    # a via that is itself unreachable adds its reasons to the error
    with pytest.raises(PlannerError, match="via "):
        plan_to_measure(odd, planner, via=(odd + np.array([0.0, 0.0, 6.0, 0.0, 0.0, 0.0]),))
    with pytest.raises(PlannerError, match="via joints"):  # malformed via joints: a clear error
        plan_to_measure(odd, planner, via=(np.array([0.0, np.nan, 0.0, 0.0, 0.0, 0.0]),))


def test_an_arm_stopped_where_the_approach_starts_reaches_the_measuring_pose():
    """Scoop approaches start at the walls' clearance height; an arm stopped there sits a few
    micrometres below it, and a lift that short could not be timed (its joint derivatives are
    IK noise: "the path's joint derivatives leave no acceleration within the limits")."""
    planner = ScoopTrajectoryPlanner()
    c = planner.config
    q_observe = np.array(CELL.q_observe)
    z_clear = c.cell.tray_size[2] + c.clearance
    for action in ((0.15, 0.03, 7 * np.pi / 4, 0.08), (0.06, -0.07, 5 * np.pi / 4, 0.05)):
        scoop = planner.plan(*action, 0.1, q_observe)
        z = (c.cell.T_tray_base @ scoop.T_base_tip)[:, 2, 3]
        i = int(np.argmin(np.where(z < z_clear, z_clear - z, np.inf)))  # just below the lift height
        assert 0.0 < z_clear - z[i] < 1e-4
        traj = plan_to_measure(scoop.joint_positions[i], planner)
        np.testing.assert_allclose(traj.T_base_tip[-1], c.cell.T_base_tray @ c.cell.T_tray_measure, atol=1e-6)
