"""The targets the simulated arm accepts: everything it can reach above the tray floor."""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import minimize

from scoop_description import CELL
from scoop_description.kinematics import fk_base_flange
from scoop_description.transforms import matrix_from_pose
from scoop_sim.workspace import (
    MAX_TIP_REACH,
    REACH_MARGIN,
    SHOULDER_HEIGHT,
    shoulder_in_tray,
    target_rejection,
)

T_FLANGE_TIP = matrix_from_pose(CELL.T_flange_tip)
SHOULDER_BASE = np.array([0.0, 0.0, SHOULDER_HEIGHT])


def _tip_reach(q: np.ndarray) -> float:
    return float(np.linalg.norm((fk_base_flange(q) @ T_FLANGE_TIP)[:3, 3] - SHOULDER_BASE))


def test_max_reach_is_the_arms_kinematic_maximum():
    rng = np.random.default_rng(0)
    sampled = max(_tip_reach(q) for q in rng.uniform(-math.pi, math.pi, (3000, 6)))
    assert sampled <= MAX_TIP_REACH
    best = max(
        -minimize(lambda q: -_tip_reach(q), q0, method="Nelder-Mead", options={"maxiter": 2000}).fun
        for q0 in rng.uniform(-math.pi, math.pi, (6, 6))
    )
    assert MAX_TIP_REACH - 0.003 <= best <= MAX_TIP_REACH + 1e-4


def _target(p) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = p
    return T


def test_reachable_targets_high_above_the_tray_are_accepted():
    T_tray_base = matrix_from_pose(CELL.T_tray_base)
    shoulder = shoulder_in_tray(T_tray_base)
    # the planner's swing out of the parked pose passes tray z 1.34-1.51 m
    for q in (np.array([0.0, -math.pi / 2, 0.0, -math.pi / 2, 0.0, 0.0]),):  # arm and tool straight up
        T = T_tray_base @ fk_base_flange(q) @ T_FLANGE_TIP
        assert T[2, 3] > 1.35
        assert target_rejection(T, shoulder) is None
    assert target_rejection(_target(shoulder + np.array([0.0, 0.0, 1.05])), shoulder) is None  # tray z 1.51 m


def test_unreachable_nan_and_under_the_floor_targets_are_rejected():
    shoulder = shoulder_in_tray(matrix_from_pose(CELL.T_tray_base))
    far = shoulder + np.array([0.0, MAX_TIP_REACH + REACH_MARGIN + 0.01, 0.0])
    assert "out of reach" in target_rejection(_target(far), shoulder)
    assert "below the tray floor" in target_rejection(_target([0.0, 0.0, -0.05]), shoulder)
    assert "finite" in target_rejection(_target([math.nan, 0.0, 0.2]), shoulder)
    assert "finite" in target_rejection(_target([1e308 * 10, 0.0, 0.2]), shoulder)
