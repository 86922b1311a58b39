"""Defaults of the work cell: scoop_description's cell.yaml, as perception's cores use it.

The nodes take these from ROS parameters (cell.yaml is applied to every node); the pure
cores use them as defaults so that library users (dataset loader, tests) see the same
cell without a parameter file.
"""

from __future__ import annotations

import numpy as np

from scoop_description import CELL
from scoop_description.transforms import matrix_from_pose

TRAY_SIZE = CELL.tray_size
"""Inner length (x), width (y) and wall height (z) of the tray, m."""

CAMERA_WIDTH = CELL.camera_width
CAMERA_HEIGHT = CELL.camera_height
CAMERA_FX = CELL.camera_fx
CAMERA_FY = CELL.camera_fy
CAMERA_CX = CELL.camera_cx
CAMERA_CY = CELL.camera_cy

T_TRAY_CAMERA_POSE = CELL.T_tray_camera
"""Camera optical frame in the tray frame, [x, y, z, roll, pitch, yaw]."""

T_TRAY_MEASURE_POSE = CELL.T_tray_measure
"""The measuring pose of `scoop_tip` in the tray frame, [x, y, z, roll, pitch, yaw]."""

SCOOP_WIDTH = CELL.scoop_width
"""Blade width, m."""


def K_cell() -> np.ndarray:
    """3x3 intrinsics of the cell's camera."""
    return np.array([[CAMERA_FX, 0.0, CAMERA_CX], [0.0, CAMERA_FY, CAMERA_CY], [0.0, 0.0, 1.0]])


def T_tray_camera_cell() -> np.ndarray:
    """4x4 pose of the cell camera's optical frame in the tray frame."""
    return matrix_from_pose(T_TRAY_CAMERA_POSE)


def T_tray_measure_cell() -> np.ndarray:
    """4x4 measuring pose of `scoop_tip` in the tray frame."""
    return matrix_from_pose(T_TRAY_MEASURE_POSE)
