"""The work cell's geometry as the simulator uses it: scoop_description's cell.yaml.

Poses are (x, y, z, roll, pitch, yaw) in m and rad with fixed-axis XYZ angles, as in cell.yaml.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from scoop_description import CELL

__all__ = ["CELL", "Pose6", "matrix_to_pose", "pose_to_matrix"]

Pose6 = tuple[float, float, float, float, float, float]


def pose_to_matrix(pose: Pose6 | np.ndarray) -> np.ndarray:
    """(x, y, z, roll, pitch, yaw) with fixed-axis XYZ angles -> 4x4 homogeneous transform."""
    p = np.asarray(pose, dtype=float)
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", p[3:6]).as_matrix()
    T[:3, 3] = p[:3]
    return T


def matrix_to_pose(T: np.ndarray) -> np.ndarray:
    """4x4 homogeneous transform -> (6,) array (x, y, z, roll, pitch, yaw)."""
    return np.concatenate([T[:3, 3], Rotation.from_matrix(T[:3, :3]).as_euler("xyz")])
