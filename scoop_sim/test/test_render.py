"""The overhead RGB-D camera and the measuring view."""

from __future__ import annotations

import numpy as np
import pytest

from scoop_description import CELL
from scoop_planner.scoop_motion import execute_action


def _project(sim, p_tray):
    T_cam_tray = np.linalg.inv(sim.T_tray_camera)
    pc = T_cam_tray[:3, :3] @ p_tray + T_cam_tray[:3, 3]
    uvw = sim.intrinsics @ pc
    return uvw[:2] / uvw[2], pc[2]


def test_depth_is_the_terrain_seen_through_the_cell_camera(sim):
    sim.reset(2, {"composition": "partition", "materials": ["Sand", "Corn"]})
    rgb, depth = sim.render()
    assert rgb.shape == (sim.height, sim.width, 3) and rgb.dtype == np.uint8
    assert depth.shape == (sim.height, sim.width) and depth.dtype == np.float32
    for x, y in ((0.0, 0.0), (0.2, 0.1), (-0.25, -0.15)):
        z = float(sim.surface_height(x, y))
        (u, v), expected = _project(sim, np.array([x, y, z]))
        assert expected == pytest.approx(0.9 - z)
        assert depth[round(v), round(u)] == pytest.approx(expected, abs=0.004)
    # image v runs along -tray y
    (_, v_far), _ = _project(sim, np.array([0.0, 0.2, 0.0]))
    assert v_far < sim.height / 2


def test_intrinsics_scale_with_resolution(sim):
    K = sim.intrinsics
    assert K[0, 0] == pytest.approx(CELL.camera_fx * sim.width / 640)
    assert K[0, 2] == pytest.approx((sim.width - 1) / 2)


def test_scoop_changes_the_next_image_and_measurement_view_shows_the_load(sim):
    sim.reset(0, {"composition": "single", "materials": ["Sand"], "features": [], "base_height": 0.08})
    _, before = sim.render()
    _, empty = sim.render_measurement()
    res = execute_action(sim, 0.0, 0.0, 0.0, 0.05, "hard")
    assert res.volume > 20e-6
    _, after = sim.render()
    changed = np.abs(after - before) > 0.005
    assert changed.sum() > 10  # the dug trench
    _, full = sim.render_measurement()
    T = sim.measure_pose()
    (u, v), _ = _project(sim, T[:3, :3] @ np.array([-0.07, 0.0, 0.0]) + T[:3, 3])
    u, v = round(u), round(v)
    # the load's free surface is closer to the camera than the empty bowl's bottom
    assert empty[v, u] - full[v, u] > 0.01


def _heights_in_tip_frame(sim, depth, xs, ys):
    """Median tool-frame z (m) of the depth points over small cells centred at tool (x, y); points
    more than 5 cm below the edge (the terrain seen past the scoop) are left out."""
    K = sim.intrinsics
    v, u = np.nonzero(depth > 0)
    d = depth[v, u].astype(float)
    pc = np.column_stack([(u - K[0, 2]) / K[0, 0] * d, (v - K[1, 2]) / K[1, 1] * d, d])
    T = np.linalg.inv(sim.measure_pose()) @ sim.T_tray_camera
    p = pc @ T[:3, :3].T + T[:3, 3]
    p = p[p[:, 2] > -0.05]
    out = np.full((len(ys), len(xs)), np.nan)
    for i, y in enumerate(ys):
        for j, x in enumerate(xs):
            sel = (np.abs(p[:, 0] - x) < 0.003) & (np.abs(p[:, 1] - y) < 0.003)
            if sel.any():
                out[i, j] = np.median(p[sel, 2])
    return out


@pytest.mark.parametrize("volume", [0.0, 30e-6, 85.5e-6, 200e-6, 260e-6])
def test_measurement_view_shows_the_bowl_and_the_contents_free_surface(volume):
    """Empty: the bottom is flat behind the ramp and rises to the cutting edge; full: the free
    surface is flat at the fill level of the held volume, inside the bowl (x <= 0); nothing
    (e.g. the wrist) hides the bowl from the camera."""
    from scoop_sim import bowl
    from scoop_sim.sim import ScoopSim

    sim = ScoopSim(width=640, height=480, seed=0)
    try:
        sim.soil.state.content[0] = volume
        _, depth = sim.render_measurement()
    finally:
        sim.close()
    xs = np.linspace(-bowl.L + 0.006, 0.02, 23)
    ys = np.linspace(-bowl.W / 2 + 0.012, bowl.W / 2 - 0.012, 5)
    z = _heights_in_tip_frame(sim, depth, xs, ys)
    inside = xs < -0.004
    assert np.isfinite(z[:, inside]).mean() > 0.9  # the back wall hides a corner from the oblique view
    expected = np.maximum(bowl.bottom_z(xs), bowl.fill_level(volume) if volume > 0 else -1.0)
    err = np.abs(z[:, inside] - expected[inside])
    assert np.nanmax(err) < 0.0025, np.round(z * 1000, 1)
    # past the cutting edge the camera sees the terrain far below, not contents
    assert np.all(np.isnan(z[:, xs > 0.005]))
