"""The tray collision check: what collides, and that its bounding-sphere shortcut hides nothing."""

from __future__ import annotations

import numpy as np

from scoop_description.transforms import matrix_from_pose
from scoop_planner.trajectory import ScoopTrajectoryPlanner
from scoop_planner.tray_collision import TrayCollisionModel


def brute_force(model: TrayCollisionModel, T_tray_tip: np.ndarray, frames: np.ndarray | None) -> str | None:
    """Every collision point against every box: the definition the check must match."""
    pts = model.scoop_points_tip @ T_tray_tip[:3, :3].T + T_tray_tip[:3, 3]
    hit = model.box_distances(pts) < model.margin
    if hit.any():
        return f"scoop vs {model.box_names[int(np.argwhere(hit)[0, 1])]}"
    if frames is not None:
        hit = model.box_distances(model.arm_points(frames)) < model.link_radius + model.margin
        if hit.any():
            return f"arm vs {model.box_names[int(np.argwhere(hit)[0, 1])]}"
    return None


def test_the_check_equals_every_point_against_every_box_on_random_and_grazing_configurations():
    planner = ScoopTrajectoryPlanner()
    model, cell = planner.collision, planner.config.cell
    rng = np.random.default_rng(7)
    results = []
    for _ in range(3000):
        q = rng.uniform(-np.pi, np.pi, 6)
        frames = cell.T_tray_base @ planner.kinematics.joint_frames(q)
        tip = frames[6] @ cell.T_flange_tip
        results.append(brute_force(model, tip, frames))
        assert model.first_collision(tip, frames) == results[-1]
    # the scoop alone, grazing each box: heights and wall distances within 1 mm of the margin
    for z in np.linspace(-0.002, 0.012, 57):
        for x in (0.0, 0.45 - 0.004, -0.45 + 0.004):
            tip = matrix_from_pose([x, 0.0, z, 0.0, 0.0, rng.uniform(-np.pi, np.pi)])
            results.append(brute_force(model, tip, None))
            assert model.first_collision(tip) == results[-1], (x, z)
    assert {r.split(" vs ")[0] for r in results if r} == {"scoop", "arm"}
    assert any(r is None for r in results)


def test_a_scoop_on_the_floor_and_an_arm_through_a_wall_are_named():
    model = TrayCollisionModel()
    assert model.first_collision(matrix_from_pose([0.0, 0.0, -0.01, 0.0, 0.0, 0.0])) == "scoop vs floor"
    assert model.first_collision(matrix_from_pose([0.0, 0.0, 0.1, 0.0, 0.0, 0.0])) is None
    frames = np.tile(np.eye(4), (7, 1, 1))
    frames[:, :3, 3] = np.linspace([0.46, 0.0, 0.5], [0.46, 0.0, 0.05], 7)  # down along wall +x
    assert model.first_collision(matrix_from_pose([0.0, 0.0, 0.1, 0.0, 0.0, 0.0]), frames) == "arm vs wall +x"
