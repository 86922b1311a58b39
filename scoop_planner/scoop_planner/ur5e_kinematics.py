"""UR5e kinematics: forward kinematics, geometric Jacobian, analytic inverse kinematics.

Pure numpy (no ROS).

Model
-----
Standard Denavit-Hartenberg parameters published by Universal Robots for the UR5e (m, rad),
read from scoop_description (``config/ur5e.yaml``: ``d``, ``a``, ``alpha``, joint names and
limits); link i is ``Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``.
The DH chain ends at the flange frame ``tool0``.

Frames: poses are given in the ROS ``base_link`` frame of ur_description, which is the DH
base frame (UR's ``base``) rotated by pi about z: ``T_baselink_base = Rz(pi)``. Joint order
and names are those of the UR ROS driver (:data:`JOINT_NAMES`).

Inverse kinematics (closed form, up to 8 solutions)
---------------------------------------------------
With the flange pose ``T_base_flange`` in the DH base frame, position ``p`` and axes
``x6, y6, z6``, and ``z1 = (sin q1, -cos q1, 0)`` the (horizontal) axis of joints 2-4:

1. the wrist centre ``p5 = p - d6 z6`` lies at ``d4`` along ``z1``, so
   ``r sin(q1 - atan2(p5y, p5x)) = d4`` gives two shoulder solutions;
2. ``z6 . z1 = cos q5`` and ``p . z1 = d4 + d6 cos q5`` give two wrist solutions ``+-q5``;
3. ``z1`` seen in the flange frame is ``(sin q5 cos q6, -sin q5 sin q6, cos q5)``, which gives
   ``q6`` (free when ``sin q5 = 0``, a wrist singularity: the reference ``q6`` is kept);
4. joints 2 and 3 form a planar two-link arm reaching the origin of frame 4 (elbow up and
   down), and ``q4`` completes the sum ``q2 + q3 + q4`` read from the rotation of frame 4.

Each solution is then lifted to the 2 pi-equivalent angles nearest a reference within the
joint limits (:func:`ik_nearest`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from scoop_description import UR5E
from scoop_description.kinematics import T_BASELINK_BASE, dh_frames, dh_transform
from scoop_planner.errors import PlannerError

__all__ = [
    "DH_A",
    "DH_ALPHA",
    "DH_D",
    "JOINT_NAMES",
    "KinematicsError",
    "UR5eKinematics",
]

DH_D = UR5E.dh_d
DH_A = UR5E.dh_a
DH_ALPHA = UR5E.dh_alpha
JOINT_NAMES = UR5E.joint_names
# ur_description's UR5e joint limits (rad).
DEFAULT_LOWER = UR5E.joint_lower
DEFAULT_UPPER = UR5E.joint_upper


class KinematicsError(PlannerError):
    """Joint vectors or poses of the wrong shape or with non-finite values."""


def _inv(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid transform (4, 4)."""
    out = np.eye(4)
    out[:3, :3] = T[:3, :3].T
    out[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return out


def _wrap(angle: np.ndarray | float) -> np.ndarray:
    """Angles wrapped to [-pi, pi)."""
    return (np.asarray(angle) + math.pi) % (2.0 * math.pi) - math.pi


def _check_joints(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    if q.shape != (6,) or not np.all(np.isfinite(q)):
        raise KinematicsError(f"joint vector must be 6 finite angles (rad), got shape {q.shape}: {q}")
    return q


def _check_pose(T: np.ndarray) -> np.ndarray:
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise KinematicsError(f"pose must be a finite 4 x 4 homogeneous matrix, got shape {T.shape}")
    return T


@dataclass(frozen=True)
class UR5eKinematics:
    """The UR5e with an optional tool on its flange.

    Attributes:
        T_flange_tool: (4, 4) tool frame on the flange (tool0); identity = the flange itself.
        lower, upper: (6,) joint limits, rad.
    """

    T_flange_tool: np.ndarray = field(default_factory=lambda: np.eye(4))
    lower: np.ndarray = field(default_factory=lambda: np.array(DEFAULT_LOWER))
    upper: np.ndarray = field(default_factory=lambda: np.array(DEFAULT_UPPER))

    # ``base_link`` of ur_description is the DH base turned by pi about z.
    T_baselink_base = T_BASELINK_BASE

    def __post_init__(self) -> None:
        object.__setattr__(self, "T_flange_tool", _check_pose(self.T_flange_tool))
        lower, upper = np.asarray(self.lower, dtype=float), np.asarray(self.upper, dtype=float)
        if lower.shape != (6,) or upper.shape != (6,) or np.any(lower >= upper):
            raise KinematicsError(f"joint limits must be 6 lower < upper pairs (rad), got {lower} / {upper}")
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", upper)
        object.__setattr__(self, "_T_tool_flange", _inv(self.T_flange_tool))

    # ----------------------------------------------------------------- forward kinematics
    def joint_frames(self, q: np.ndarray) -> np.ndarray:
        """Frames (7, 4, 4) in base_link: DH frame 0 (base) to 6 (flange) for joints ``q`` (6,)."""
        return dh_frames(_check_joints(q))

    def fk_flange(self, q: np.ndarray) -> np.ndarray:
        """``T_baselink_flange`` (4, 4) for joints ``q`` (6,)."""
        return self.joint_frames(q)[6]

    def fk(self, q: np.ndarray) -> np.ndarray:
        """``T_baselink_tool`` (4, 4) for joints ``q`` (6,)."""
        return self.fk_flange(q) @ self.T_flange_tool

    def fk_many(self, q: np.ndarray) -> np.ndarray:
        """``T_baselink_tool`` (N, 4, 4) for joint rows ``q`` (N, 6) (vectorised over N)."""
        q = np.asarray(q, dtype=float).reshape(-1, 6)
        T = np.broadcast_to(self.T_baselink_base, (q.shape[0], 4, 4)).copy()
        for i in range(6):
            ct, st = np.cos(q[:, i]), np.sin(q[:, i])
            ca, sa = math.cos(DH_ALPHA[i]), math.sin(DH_ALPHA[i])
            A = np.zeros((q.shape[0], 4, 4))
            A[:, 0, 0], A[:, 0, 1], A[:, 0, 2], A[:, 0, 3] = ct, -st * ca, st * sa, DH_A[i] * ct
            A[:, 1, 0], A[:, 1, 1], A[:, 1, 2], A[:, 1, 3] = st, ct * ca, -ct * sa, DH_A[i] * st
            A[:, 2, 1], A[:, 2, 2], A[:, 2, 3] = sa, ca, DH_D[i]
            A[:, 3, 3] = 1.0
            T = T @ A
        return T @ self.T_flange_tool

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Geometric Jacobian (6, 6) of the tool frame in base_link: rows (v_x, v_y, v_z, w_x, w_y, w_z).

        Column i is ``(z_i x (p_tool - p_i), z_i)`` with ``z_i``, ``p_i`` the axis and origin of
        joint i+1 (DH frame i).
        """
        F = self.joint_frames(q)
        p_tool = (F[6] @ self.T_flange_tool)[:3, 3]
        J = np.empty((6, 6))
        for i in range(6):
            z, p = F[i][:3, 2], F[i][:3, 3]
            J[:3, i] = np.cross(z, p_tool - p)
            J[3:, i] = z
        return J

    # ----------------------------------------------------------------- inverse kinematics
    def ik_all(self, T_baselink_tool: np.ndarray, q6_free: float = 0.0) -> np.ndarray:
        """Every closed-form solution (n, 6), n <= 8, angles in [-pi, pi), for a tool pose (4, 4).

        ``q6_free`` is used for q6 at a wrist singularity (sin q5 = 0). Solutions are not yet
        checked against the joint limits (see :meth:`ik_nearest`). An unreachable pose gives n = 0.
        """
        T_baselink_tool = _check_pose(T_baselink_tool)
        T = _inv(self.T_baselink_base) @ T_baselink_tool @ self._T_tool_flange
        d1, _, _, d4, d5, d6 = DH_D
        a2, a3 = DH_A[1], DH_A[2]
        p, x6, y6, z6 = T[:3, 3], T[:3, 0], T[:3, 1], T[:3, 2]
        p5 = p - d6 * z6
        r = math.hypot(p5[0], p5[1])
        if r < abs(d4) - 1e-12:
            return np.empty((0, 6))
        phi = math.atan2(p5[1], p5[0])
        asn = math.asin(min(1.0, d4 / r))
        sols: list[list[float]] = []
        for q1 in (phi + asn, phi + math.pi - asn):
            s1, c1 = math.sin(q1), math.cos(q1)
            c5 = (p[0] * s1 - p[1] * c1 - d4) / d6
            if abs(c5) > 1.0 + 1e-9:
                continue
            c5 = max(-1.0, min(1.0, c5))
            for q5 in (math.acos(c5), -math.acos(c5)):
                s5 = math.sin(q5)
                if abs(s5) < 1e-7:  # acos near 1 carries ~1e-8 noise; q6 is then free
                    q6 = q6_free
                else:
                    q6 = math.atan2(-(s1 * y6[0] - c1 * y6[1]) / s5, (s1 * x6[0] - c1 * x6[1]) / s5)
                T01 = dh_transform(0.0, d1, DH_ALPHA[0], q1)
                T45 = dh_transform(0.0, d5, DH_ALPHA[4], q5)
                T56 = dh_transform(0.0, d6, DH_ALPHA[5], q6)
                T14 = _inv(T01) @ T @ _inv(T45 @ T56)
                px, py = T14[0, 3], T14[1, 3]
                c3 = (px * px + py * py - a2 * a2 - a3 * a3) / (2.0 * a2 * a3)
                if abs(c3) > 1.0 + 1e-9:
                    continue
                c3 = max(-1.0, min(1.0, c3))
                for q3 in (math.acos(c3), -math.acos(c3)):
                    q2 = math.atan2(py, px) - math.atan2(a3 * math.sin(q3), a2 + a3 * math.cos(q3))
                    q234 = math.atan2(T14[1, 0], T14[0, 0])
                    sols.append([q1, q2, q3, q234 - q2 - q3, q5, q6])
        if not sols:
            return np.empty((0, 6))
        out = _wrap(np.array(sols))
        # Drop duplicates (q3 = 0 or pi, q1 branches meeting at r = d4).
        same = np.max(np.abs(_wrap(out[:, None, :] - out[None, :, :])), axis=2) <= 1e-9  # (n, n)
        keep: list[int] = []
        for i in range(len(out)):
            if not same[i, keep].any():
                keep.append(i)
        return out[keep]

    def lift_to_limits(self, q: np.ndarray, q_ref: np.ndarray) -> np.ndarray | None:
        """The 2 pi-equivalent of ``q`` (6,) nearest ``q_ref`` (6,) per joint inside the limits, or None."""
        lifted, ok = self._lift(np.asarray(q, dtype=float)[None], np.asarray(q_ref, dtype=float))
        return lifted[0] if ok[0] else None

    def _lift(self, sols: np.ndarray, q_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per-joint nearest 2 pi-equivalents (n, 6) of ``sols`` (n, 6) within limits, and which rows exist (n,)."""
        two_pi = 2.0 * math.pi
        base = sols + two_pi * np.round((q_ref - sols) / two_pi)
        cands = base[..., None] + two_pi * np.array([0.0, -1.0, 1.0, -2.0, 2.0])  # (n, 6, 5)
        inside = (cands >= self.lower[None, :, None] - 1e-12) & (cands <= self.upper[None, :, None] + 1e-12)
        dist = np.where(inside, np.abs(cands - q_ref[None, :, None]), np.inf)
        pick = np.argmin(dist, axis=2)
        lifted = np.take_along_axis(cands, pick[..., None], axis=2)[..., 0]
        ok = np.all(np.isfinite(np.take_along_axis(dist, pick[..., None], axis=2)[..., 0]), axis=1)
        return lifted, ok

    def ik_nearest(
        self, T_baselink_tool: np.ndarray, q_ref: np.ndarray, weights: np.ndarray | None = None
    ) -> tuple[np.ndarray | None, int]:
        """The IK solution within the joint limits nearest ``q_ref`` (6,) (weighted max-norm).

        Returns:
            (q (6,) or None, number of closed-form solutions found). None with a positive count
            means every solution leaves the joint limits; with 0 the pose is unreachable.
        """
        q_ref = _check_joints(q_ref)
        sols = self.ik_all(T_baselink_tool, q6_free=float(q_ref[5]))
        if len(sols) == 0:
            return None, 0
        lifted, ok = self._lift(sols, q_ref)
        if not ok.any():
            return None, len(sols)
        w = np.ones(6) if weights is None else np.asarray(weights, dtype=float)
        cost = np.where(ok, np.max(w * np.abs(lifted - q_ref), axis=1), np.inf)
        return lifted[int(np.argmin(cost))], len(sols)

    def within_limits(self, q: np.ndarray) -> bool:
        """True if every joint of ``q`` (..., 6) lies inside the limits."""
        q = np.asarray(q, dtype=float)
        return bool(np.all(q >= self.lower - 1e-12) and np.all(q <= self.upper + 1e-12))
