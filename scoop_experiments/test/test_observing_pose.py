"""The observation a mission decides on shows the whole tray: at cell.yaml's observing pose the
arm hides nothing of it from the camera, at the measuring pose it hides part (so the mission
moves out of view before each observation, as the databases are rendered)."""

from __future__ import annotations

import numpy as np
import pytest

from scoop_description import CELL
from scoop_perception.tray_geometry import height_map
from scoop_sim.sim import Q_MEASURE, ScoopSim


@pytest.fixture(scope="module")
def sim():
    s = ScoopSim(width=320, height=240)
    s.reset(4, {"composition": "single", "materials": ["Sand"]})
    return s


def hidden_share(sim: ScoopSim) -> float:
    """Share of the tray's 1-cm cells whose height seen by the camera is > 2 cm off the terrain's."""
    _rgb, depth = sim.render()
    hm = height_map(np.asarray(depth, np.float32), np.asarray(sim.intrinsics), np.asarray(sim.T_tray_camera))
    ny, nx = hm.heights.shape
    xs = hm.grid.x_min + (np.arange(nx) + 0.5) * hm.grid.resolution
    ys = hm.grid.y_min + (np.arange(ny) + 0.5) * hm.grid.resolution
    X, Y = np.meshgrid(xs, ys)
    inside = (np.abs(X) < 0.42) & (np.abs(Y) < 0.27) & np.isfinite(hm.heights)
    truth = sim.surface_height(X[inside], Y[inside])
    return float(np.mean(np.abs(hm.heights[inside] - truth) > 0.02))


def test_the_arm_hides_nothing_of_the_tray_at_the_observing_pose_and_part_of_it_at_the_measuring_pose(sim):
    sim._teleport(np.array(CELL.q_observe))
    at_observe = hidden_share(sim)
    sim._teleport(Q_MEASURE)
    at_measure = hidden_share(sim)
    print(
        f"tray cells hidden by the arm: {at_observe:.1%} at the observing pose, {at_measure:.1%} at the measuring pose"
    )
    assert at_observe < 0.002 and at_measure > 0.05
