"""The scoop motion handed to a pose-tracking executor is the deployed planner's: scoop_path geometry, planner speeds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from scoop_planner import scoop_motion as tr
from scoop_planner.scoop_path import CLOSING_PIVOT, scoop_waypoints


@pytest.mark.parametrize(("yaw", "depth"), [(0.0, 0.05), (3 * math.pi / 4, 0.03), (-math.pi / 2, 0.08)])
def test_trajectory_passes_the_planners_key_poses_and_closes_about_the_flange(yaw, depth):
    x, y, z0 = 0.1, -0.05, 0.07
    traj = tr.scoop_trajectory(x, y, yaw, depth, z0)
    K = scoop_waypoints(x, y, yaw, depth, z0).T_tray_tip
    R = traj.T_tray_tool[:, :3, :3]
    positions = traj.T_tray_tool[:, :3, 3]
    for T in K:  # every key pose is a waypoint
        k = int(np.argmin(np.linalg.norm(positions - T[:3, 3], axis=1)))
        assert positions[k] == pytest.approx(T[:3, 3], abs=1e-9)
        assert R[k] == pytest.approx(T[:3, :3], abs=1e-9)
    close = traj.phases == tr.PHASE_CLOSE
    pivot = positions[close] - CLOSING_PIVOT * R[close][:, :, 0]
    assert np.ptp(pivot, axis=0).max() < 1e-6  # the flange stays put while the scoop curls
    # the cutting edge moves at the planner's speed in the soil (rest to rest per segment)
    dt = np.diff(traj.times)
    v = np.linalg.norm(np.diff(positions, axis=0), axis=1) / dt
    soil = np.isin(traj.phases[1:], (tr.PHASE_PENETRATE, tr.PHASE_DRAG, tr.PHASE_LIFT))
    assert v[soil].max() == pytest.approx(tr.SCOOP_SPEED, rel=0.02)
    assert v[traj.phases[1:] == tr.PHASE_CLOSE].max() <= tr.CLOSING_EDGE_SPEED * 1.02
    drag = traj.times[traj.phases == tr.PHASE_DRAG]
    assert drag.max() - drag.min() == pytest.approx(tr.DRAG_LENGTH / tr.SCOOP_SPEED + tr.RAMP_TIME, abs=0.03)


@pytest.mark.parametrize(
    ("action", "match"),
    [
        ((float("nan"), 0.0, 0.0, 0.05), "non-finite"),
        ((0.41, 0.0, 0.0, 0.05), "outside the tray area"),
        ((0.0, -0.26, 0.0, 0.05), "outside the tray area"),
        ((0.0, 0.0, 0.0, 0.0), "depth"),
        ((0.0, 0.0, 0.0, 0.11), "depth"),
    ],
)
def test_actions_outside_the_tray_or_the_depth_range_are_refused_before_the_executor(action, match):
    class Executor:
        def surface_height(self, x, y):
            raise AssertionError("asked for the surface of a refused action")

        def execute(self, *args):
            raise AssertionError("executed a refused action")

    with pytest.raises(tr.InvalidScoopActionError, match=match):
        tr.execute_action(Executor(), *action, "hard")


def test_the_executor_gets_the_planned_motion_from_its_own_surface_height():
    calls = []

    class Executor:
        def surface_height(self, x, y):
            return 0.07

        def execute(self, times, T_tray_tool, phases, stiffness, full_cycle):
            calls.append((times, T_tray_tool, phases, stiffness, full_cycle))
            return "done"

    assert tr.execute_action(Executor(), 0.1, -0.05, 0.0, 0.05, "soft") == "done"
    ((times, T, phases, stiffness, full_cycle),) = calls
    expected = tr.scoop_trajectory(0.1, -0.05, 0.0, 0.05, 0.07)
    np.testing.assert_array_equal(times, expected.times)
    np.testing.assert_array_equal(T, expected.T_tray_tool)
    np.testing.assert_array_equal(phases, expected.phases)
    assert (stiffness, full_cycle) == ("soft", False)
