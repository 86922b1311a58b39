"""What the three perception nodes share: the cell parameters (cell.yaml names), waiting on
futures, and pose parameters as transforms.

The only rclpy module of the package besides the nodes themselves.
"""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np
from rclpy.node import Node

from scoop_description.transforms import matrix_from_pose
from scoop_node import Param
from scoop_perception import cell


def _positive(values: list[float]) -> str:
    return "" if min(values) > 0 else "must be 3 positive numbers [length, width, height] (m)"


CELL_PARAMETERS = (  # cell.yaml's names and defaults, as every perception node declares them
    Param(
        "cell.T_tray_camera",
        "float[]",
        cell.T_TRAY_CAMERA_POSE,
        "camera optical frame in the tray frame [x, y, z, roll, pitch, yaw] (m, rad; hand-eye calibration)",
        length=6,
    ),
    Param(
        "cell.T_tray_measure",
        "float[]",
        cell.T_TRAY_MEASURE_POSE,
        "measuring pose of scoop_tip in the tray frame [x, y, z, roll, pitch, yaw] (m, rad)",
        length=6,
    ),
    Param(
        "tray.size",
        "float[]",
        cell.TRAY_SIZE,
        "inner tray length, width, wall height (m)",
        length=3,
        check=_positive,
        constraint="positive",
    ),
    Param("scoop.width", "float", cell.SCOOP_WIDTH, "scoop blade width (m)", range=(0.01, 0.5)),
)


def pose_parameter(node: Node, name: str) -> np.ndarray:
    """(4, 4) transform of a [x, y, z, roll, pitch, yaw] parameter."""
    return matrix_from_pose(node.get_parameter(name).value)


def wait_future(future, timeout_s: float, stop: threading.Event | None = None) -> Any | None:
    """The future's result, or None if it did not complete within timeout_s or ``stop`` was set
    first (the node is shutting down; the future is then cancelled). Call only from a thread
    the executor is not blocked on."""
    done = threading.Event()
    future.add_done_callback(lambda _future: done.set())
    end = time.monotonic() + timeout_s
    while not done.wait(min(0.05, max(0.0, end - time.monotonic()))):
        if time.monotonic() >= end or (stop is not None and stop.is_set()):
            future.cancel()
            return None
    return future.result()
