"""The one rigid-transforms module of the workspace: homogeneous matrices, pose vectors,
quaternions, interpolation. Every package converts poses here (perception, simulator, planner,
arm driver and their tests); the message conversions of each package wrap these functions.

Conventions (REP 103): SI units; a pose vector is ``[x, y, z, roll, pitch, yaw]`` with
fixed-axis XYZ angles (R = Rz(yaw) Ry(pitch) Rx(roll)), as cell.yaml writes poses; a pose7 is
``[x, y, z, qx, qy, qz, qw]``; quaternions are ``[qx, qy, qz, qw]`` (the ROS order), returned
with ``qw >= 0``. A matrix named ``T_a_b`` maps coordinates in frame ``b`` to frame ``a``.
Pure numpy and scipy; no ROS imports.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from scoop_description.loader import DescriptionError

__all__ = [
    "TransformError",
    "interpolate_transform",
    "invert_transform",
    "matrix_from_pose",
    "matrix_from_pose7",
    "pose7_from_matrix",
    "pose_from_matrix",
    "quaternion_from_rotation",
    "rot_x",
    "rot_y",
    "rot_z",
    "rotation_angle",
    "rotation_exp",
    "rotation_from_quaternion",
    "rotation_log",
    "transform",
]


class TransformError(DescriptionError, ValueError):
    """A pose, quaternion or matrix that is not one: wrong size, not finite, zero quaternion."""


def rot_x(angle: float) -> np.ndarray:
    """Rotation matrix (3, 3) about x by ``angle`` rad."""
    return Rotation.from_euler("x", angle).as_matrix()


def rot_y(angle: float) -> np.ndarray:
    """Rotation matrix (3, 3) about y by ``angle`` rad."""
    return Rotation.from_euler("y", angle).as_matrix()


def rot_z(angle: float) -> np.ndarray:
    """Rotation matrix (3, 3) about z by ``angle`` rad."""
    return Rotation.from_euler("z", angle).as_matrix()


def transform(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Homogeneous matrix (4, 4) from a rotation (3, 3) and a translation (3,) in m."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def matrix_from_pose(pose: Sequence[float] | np.ndarray) -> np.ndarray:
    """Homogeneous matrix (4, 4) from ``[x, y, z, roll, pitch, yaw]`` (m, rad, fixed-axis XYZ).

    Raises:
        TransformError: not 6 finite numbers.
    """
    v = np.asarray(pose, dtype=float).reshape(-1)
    if v.shape != (6,) or not np.all(np.isfinite(v)):
        raise TransformError(f"a pose is 6 finite numbers [x, y, z, roll, pitch, yaw]; got {v.tolist()}")
    return transform(Rotation.from_euler("xyz", v[3:]).as_matrix(), v[:3])


def pose_from_matrix(T: np.ndarray) -> np.ndarray:
    """``[x, y, z, roll, pitch, yaw]`` (6,) (m, rad, fixed-axis XYZ) of a homogeneous matrix (4, 4)."""
    T = np.asarray(T, dtype=float)
    return np.concatenate([T[:3, 3], Rotation.from_matrix(T[:3, :3]).as_euler("xyz")])


def rotation_from_quaternion(q: Sequence[float] | np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) from quaternions (..., 4) ``[qx, qy, qz, qw]`` (normalised here).

    Raises:
        TransformError: not 4 numbers in the last axis, not finite, or of zero norm.
    """
    q = np.asarray(q, dtype=float)
    if q.ndim == 0 or q.shape[-1] != 4:
        raise TransformError(f"a quaternion is 4 numbers (x, y, z, w); got shape {q.shape}")
    norm = np.linalg.norm(q.reshape(-1, 4), axis=1)
    if not np.all(np.isfinite(norm)) or np.any(norm < 1e-9):
        raise TransformError(f"a quaternion must be finite and of non-zero norm; got {q.tolist()}")
    return Rotation.from_quat(q.reshape(-1, 4)).as_matrix().reshape((*q.shape[:-1], 3, 3))


def quaternion_from_rotation(R: np.ndarray) -> np.ndarray:
    """Quaternions (..., 4) ``[qx, qy, qz, qw]`` with ``qw >= 0`` from rotation matrices (..., 3, 3).

    Raises:
        TransformError: the last two axes are not 3 x 3.
    """
    R = np.asarray(R, dtype=float)
    if R.ndim < 2 or R.shape[-2:] != (3, 3):
        raise TransformError(f"a rotation matrix is 3x3; got shape {R.shape}")
    quats = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_quat(canonical=True)
    return quats.reshape((*R.shape[:-2], 4))


def pose7_from_matrix(T: np.ndarray) -> np.ndarray:
    """``[x, y, z, qx, qy, qz, qw]`` rows (..., 7) from homogeneous matrices (..., 4, 4)."""
    T = np.asarray(T, dtype=float)
    return np.concatenate([T[..., :3, 3], quaternion_from_rotation(T[..., :3, :3])], axis=-1)


def matrix_from_pose7(pose7: np.ndarray) -> np.ndarray:
    """Homogeneous matrices (..., 4, 4) from ``[x, y, z, qx, qy, qz, qw]`` rows (..., 7)."""
    v = np.asarray(pose7, dtype=float)
    T = np.zeros((*v.shape[:-1], 4, 4))
    T[..., :3, :3] = rotation_from_quaternion(v[..., 3:7])
    T[..., :3, 3] = v[..., :3]
    T[..., 3, 3] = 1.0
    return T


def invert_transform(T: np.ndarray) -> np.ndarray:
    """Inverse (4, 4) of a rigid transform (4, 4): T_b_a from T_a_b."""
    T = np.asarray(T, dtype=np.float64)
    inverse = np.eye(4)
    inverse[:3, :3] = T[:3, :3].T
    inverse[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return inverse


def rotation_log(R: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) (axis times angle, angle in [0, pi] rad) of a rotation matrix (3, 3)."""
    return Rotation.from_matrix(np.asarray(R, dtype=float)).as_rotvec()


def rotation_exp(v: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) of a rotation vector (3,) (axis times angle, rad)."""
    return Rotation.from_rotvec(np.asarray(v, dtype=float)).as_matrix()


def rotation_angle(R_a: np.ndarray, R_b: np.ndarray) -> float:
    """Angle (rad, in [0, pi]) of the relative rotation between two rotation matrices (3, 3)."""
    cos_a = (np.trace(np.asarray(R_a).T @ np.asarray(R_b)) - 1.0) / 2.0
    return float(np.arccos(np.clip(cos_a, -1.0, 1.0)))


def interpolate_transform(T_a: np.ndarray, T_b: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Poses (N, 4, 4) between ``T_a`` and ``T_b`` (4, 4) at fractions ``t`` (N,) in [0, 1].

    Translation is linear, rotation follows the geodesic (constant angular velocity about a
    fixed axis), so a pure rotation about a fixed axis through the frame origin is reproduced.
    """
    t = np.atleast_1d(np.asarray(t, dtype=float))
    R_a, R_b = T_a[:3, :3], T_b[:3, :3]
    w = rotation_log(R_a.T @ R_b)
    out = np.zeros((t.size, 4, 4))
    out[:, :3, :3] = R_a @ Rotation.from_rotvec(t[:, None] * w).as_matrix()
    out[:, :3, 3] = (1.0 - t)[:, None] * T_a[:3, 3] + t[:, None] * T_b[:3, 3]
    out[:, 3, 3] = 1.0
    return out
