"""The UR5e's forward kinematics from its DH table (ur5e.yaml): the one DH chain of the workspace.

The planner's kinematics (IK, Jacobian), the simulator's MJCF and the cell's /tf all build on
these functions. Link i is ``Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i)`` (standard DH, m and rad).
Frames follow ur_description: ``base_link`` is UR's DH base frame ``base`` turned by pi about
z, and the chain ends at the flange frame ``tool0`` (DH frame 6). Pure numpy; no ROS graph.
"""

from __future__ import annotations

import math

import numpy as np

from scoop_description.loader import UR5E, UR5eDescription
from scoop_description.transforms import TransformError, rot_z, transform

__all__ = ["T_BASELINK_BASE", "dh_frames", "dh_transform", "fk_base_flange"]

T_BASELINK_BASE = transform(rot_z(math.pi), np.zeros(3))
"""UR's DH base frame ``base`` in ``base_link`` (4, 4): a turn by pi about z."""


def dh_transform(a: float, d: float, alpha: float, theta: float = 0.0) -> np.ndarray:
    """Standard DH link transform (4, 4) ``Rz(theta) Tz(d) Tx(a) Rx(alpha)`` (m, rad)."""
    ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def dh_frames(q: np.ndarray, robot: UR5eDescription = UR5E) -> np.ndarray:
    """DH frames 0 (``base``) to 6 (``tool0``) in base_link (7, 4, 4) for joints ``q`` (6,) rad.

    Raises:
        TransformError: ``q`` is not 6 finite angles.
    """
    q = np.asarray(q, dtype=float)
    if q.shape != (6,) or not np.all(np.isfinite(q)):
        raise TransformError(f"joint vector must be 6 finite angles (rad), got shape {q.shape}: {q}")
    out = np.empty((7, 4, 4))
    T = T_BASELINK_BASE.copy()
    out[0] = T
    for i in range(6):
        T = T @ dh_transform(robot.dh_a[i], robot.dh_d[i], robot.dh_alpha[i], float(q[i]))
        out[i + 1] = T
    return out


def fk_base_flange(q: np.ndarray) -> np.ndarray:
    """``T_baselink_tool0`` (4, 4): the flange in base_link for joints ``q`` (6,) rad."""
    return dh_frames(q)[6]
