"""The simulator's scoop is the deployed planner's: scoop_planner.scoop_path geometry, planner speeds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from scoop_planner.scoop_path import CLOSING_PIVOT, scoop_waypoints
from scoop_sim import trajectory as tr


@pytest.mark.parametrize(("yaw", "depth"), [(0.0, 0.05), (3 * math.pi / 4, 0.03), (-math.pi / 2, 0.08)])
def test_trajectory_passes_the_planners_key_poses_and_closes_about_the_flange(yaw, depth):
    x, y, z0 = 0.1, -0.05, 0.07
    traj = tr.scoop_trajectory(x, y, yaw, depth, z0)
    K = scoop_waypoints(x, y, yaw, depth, z0).T_tray_tip
    R = traj.rotations.as_matrix()
    for T in K:  # every key pose is a waypoint
        k = int(np.argmin(np.linalg.norm(traj.positions - T[:3, 3], axis=1)))
        assert traj.positions[k] == pytest.approx(T[:3, 3], abs=1e-9)
        assert R[k] == pytest.approx(T[:3, :3], abs=1e-9)
    close = traj.phases == tr.PHASE_CLOSE
    pivot = traj.positions[close] - CLOSING_PIVOT * R[close][:, :, 0]
    assert np.ptp(pivot, axis=0).max() < 1e-6  # the flange stays put while the scoop curls
    # the cutting edge moves at the planner's speed in the soil (rest to rest per segment)
    dt = np.diff(traj.times)
    v = np.linalg.norm(np.diff(traj.positions, axis=0), axis=1) / dt
    soil = np.isin(traj.phases[1:], (tr.PHASE_PENETRATE, tr.PHASE_DRAG, tr.PHASE_LIFT))
    assert v[soil].max() == pytest.approx(tr.SCOOP_SPEED, rel=0.02)
    assert v[traj.phases[1:] == tr.PHASE_CLOSE].max() <= tr.CLOSING_EDGE_SPEED * 1.02
    drag = traj.times[traj.phases == tr.PHASE_DRAG]
    assert drag.max() - drag.min() == pytest.approx(tr.DRAG_LENGTH / tr.SCOOP_SPEED + tr.RAMP_TIME, abs=0.03)
