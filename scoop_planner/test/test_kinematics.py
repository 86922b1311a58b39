"""UR5e kinematics: IK reproduces poses through FK, the Jacobian matches finite differences, limits hold."""

from __future__ import annotations

import math

import numpy as np
import pytest

from scoop_description import UR5E
from scoop_description.transforms import matrix_from_pose, rotation_log
from scoop_planner.errors import PlannerError
from scoop_planner.ur5e_kinematics import UR5eKinematics

TOOL = matrix_from_pose([0.0, 0.0, 0.16, 0.0, -math.pi / 2, 0.0])  # cell.T_flange_tip


def _wrapdiff(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return (a - b + math.pi) % (2 * math.pi) - math.pi


def test_zero_configuration_matches_the_dh_parameters() -> None:
    # At q = 0 the DH chain stretches along the DH base's -x: flange at (a2 + a3, -(d4 + d6), d1 - d5);
    # base_link is the DH base turned by pi about z.
    k = UR5eKinematics()
    T = k.fk(np.zeros(6))
    (d1, _, _, d4, d5, d6), (_, a2, a3, *_) = UR5E.dh_d, UR5E.dh_a
    np.testing.assert_allclose(T[:3, 3], [-(a2 + a3), d4 + d6, d1 - d5], atol=1e-12)
    T_tool = UR5eKinematics(T_flange_tool=TOOL).fk(np.zeros(6))
    np.testing.assert_allclose(T_tool[:3, 3], T[:3, 3] + 0.16 * T[:3, 2], atol=1e-12)
    np.testing.assert_allclose(T_tool[:3, 0], T[:3, 2], atol=1e-12)  # blade along the flange normal


@pytest.mark.parametrize("tool", [np.eye(4), TOOL], ids=["flange", "scoop_tip"])
def test_every_ik_solution_reproduces_the_pose(tool: np.ndarray) -> None:
    k = UR5eKinematics(T_flange_tool=tool)
    rng = np.random.default_rng(1)
    n_sol = []
    for _ in range(300):
        q = rng.uniform(-math.pi, math.pi, 6)
        T = k.fk(q)
        sols = k.ik_all(T)
        n_sol.append(len(sols))
        assert 1 <= len(sols) <= 8
        for s in sols:
            Ts = k.fk(s)
            assert np.max(np.abs(Ts[:3, 3] - T[:3, 3])) < 1e-6
            assert np.max(np.abs(Ts[:3, :3] - T[:3, :3])) < 1e-6
        # The configuration that produced the pose is among the solutions.
        assert np.min(np.max(np.abs(_wrapdiff(sols, q)), axis=1)) < 1e-6
    assert np.mean(np.array(n_sol) == 8) > 0.5  # generic poses have all 8 solutions


def test_wrist_singularity_keeps_the_reference_q6() -> None:
    k = UR5eKinematics(T_flange_tool=TOOL)
    q = np.array([0.4, -1.2, 1.3, -0.5, 0.0, 0.7])  # q5 = 0: q4 and q6 axes aligned
    T = k.fk(q)
    best, n = k.ik_nearest(T, q)
    assert n >= 1 and best is not None
    np.testing.assert_allclose(k.fk(best), T, atol=1e-6)
    assert np.max(np.abs(best - q)) < 1e-6


def test_unreachable_pose_has_no_solution() -> None:
    k = UR5eKinematics(T_flange_tool=TOOL)
    far = matrix_from_pose([1.5, 0.0, 0.2, 0.0, 0.0, 0.0])
    assert k.ik_all(far).shape == (0, 6)
    best, n = k.ik_nearest(far, np.zeros(6))
    assert best is None and n == 0


def test_nearest_solution_respects_limits_and_2pi_equivalents() -> None:
    k = UR5eKinematics(T_flange_tool=TOOL)
    q = np.array([0.2, -1.9, 1.8, -1.4, -1.5, 0.3])
    T = k.fk(q)
    # A reference 2 pi away on joint 1 and 6: the nearest equivalent is chosen, not the wrapped angle.
    ref = q + np.array([-2 * math.pi, 0.0, 0.0, 0.0, 0.0, -2 * math.pi]) + 0.01
    best, _ = k.ik_nearest(T, ref)
    assert best is not None
    np.testing.assert_allclose(best, q + np.array([-2 * math.pi, 0, 0, 0, 0, -2 * math.pi]), atol=1e-6)
    # Limits that exclude the elbow-down branch force the other one (or nothing).
    tight = UR5eKinematics(
        T_flange_tool=TOOL, lower=np.array([-7, -7, 0.5, -7, -7, -7]), upper=np.full(6, 7.0)
    )
    best, n = tight.ik_nearest(T, q)
    assert n == 8 and best is not None and best[2] >= 0.5
    none = UR5eKinematics(
        T_flange_tool=TOOL, lower=np.array([-7, -7, -0.1, -7, -7, -7]), upper=np.array([7, 7, 0.1, 7, 7, 7])
    )
    best, n = none.ik_nearest(T, q)
    assert best is None and n > 0  # solutions exist, all outside the limits


def test_jacobian_matches_finite_differences() -> None:
    k = UR5eKinematics(T_flange_tool=TOOL)
    rng = np.random.default_rng(2)
    h = 1e-6
    for _ in range(20):
        q = rng.uniform(-math.pi, math.pi, 6)
        J = k.jacobian(q)
        T0 = k.fk(q)
        Jfd = np.empty((6, 6))
        for i in range(6):
            dq = np.zeros(6)
            dq[i] = h
            Tp, Tm = k.fk(q + dq), k.fk(q - dq)
            Jfd[:3, i] = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
            # Angular velocity in the base frame: log(R(q+h) R(q-h)^T) / 2h.
            Jfd[3:, i] = rotation_log(Tp[:3, :3] @ Tm[:3, :3].T) / (2 * h)
        np.testing.assert_allclose(J, Jfd, atol=1e-7)
        assert T0.shape == (4, 4)


@pytest.mark.parametrize("bad", [np.zeros(5), np.array([0, 0, 0, 0, 0, np.nan])])
def test_bad_joint_vectors_raise(bad: np.ndarray) -> None:
    with pytest.raises(PlannerError, match="6 finite"):
        UR5eKinematics().fk(bad)


def test_batched_fk_matches_single_fk() -> None:
    k = UR5eKinematics(T_flange_tool=TOOL)
    q = np.random.default_rng(3).uniform(-math.pi, math.pi, (50, 6))
    np.testing.assert_allclose(k.fk_many(q), np.stack([k.fk(row) for row in q]), atol=1e-12)
