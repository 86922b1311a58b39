"""The planner's camera view agrees with what the simulated camera renders: wherever along the
move from the measuring to the observing pose CameraView says the arm hides nothing of the
tray, the rendered depth of the tray is that of the arm out of view, pixel for pixel (so an
observation captured there is the one captured at the observing pose)."""

from __future__ import annotations

import numpy as np
import pytest

from scoop_description import CELL
from scoop_planner.camera_view import CameraView
from scoop_planner.measure_move import plan_to_observe
from scoop_planner.trajectory import ScoopTrajectoryPlanner
from scoop_sim.sim import ScoopSim

Q_OBSERVE = np.array(CELL.q_observe)


@pytest.fixture(scope="module")
def sim():
    s = ScoopSim(width=320, height=240)
    s.reset(4, {"composition": "single", "materials": ["Sand"]})
    yield s
    s.close()


def tray_pixels(sim: ScoopSim, depth: np.ndarray) -> np.ndarray:
    """(H, W) bool: the pixels that see the inside of the tray (walls included)."""
    K, T = np.asarray(sim.intrinsics), np.asarray(sim.T_tray_camera)
    v, u = np.indices(depth.shape)
    z = depth
    p_cam = np.stack([(u - K[0, 2]) * z / K[0, 0], (v - K[1, 2]) * z / K[1, 1], z, np.ones_like(z)], -1)
    p = p_cam @ T.T
    lx, ly, _h = CELL.tray_size
    return (z > 0) & (np.abs(p[..., 0]) < lx / 2 + 0.02) & (np.abs(p[..., 1]) < ly / 2 + 0.02)


def test_where_the_view_is_clear_the_tray_renders_as_with_the_arm_away(sim):
    planner = ScoopTrajectoryPlanner()
    move = plan_to_observe(planner.measure_pose_joints(Q_OBSERVE), Q_OBSERVE, planner)
    view = CameraView()
    sim._teleport(Q_OBSERVE)
    _rgb, away = sim.render()
    inside = tray_pixels(sim, away)
    changed = []
    for q in move.joint_positions[::8]:
        sim._teleport(q)
        _rgb, depth = sim.render()
        differ = int(np.count_nonzero(np.abs(depth - away)[inside] > 1e-4))
        changed.append(differ)
        if not view.hides(q):
            assert differ == 0, (
                f"the view calls {np.round(q, 3).tolist()} clear, but {differ} tray pixels differ"
            )
    first = view.clear_from(move.joint_positions) // 8
    assert changed[0] > 0  # the arm does hide the tray at the measuring pose
    # not far too cautious: the arm really hides the tray until shortly before the view says clear
    print(f"tray pixels hidden per sample: {changed}; the view clears at sample {first}")
    assert max(i for i, n in enumerate(changed) if n > 0) >= first - 4
