"""What the three perception nodes share: the spin loop, parameter declaration with
descriptors and ranges, waiting on futures, and the cell parameters (cell.yaml names).

The only rclpy module of the package besides the nodes themselves.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

import numpy as np
import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node

from scoop_description.transforms import TransformError, matrix_from_pose
from scoop_perception import cell
from scoop_perception.errors import PerceptionError


def declare(
    node: Node,
    name: str,
    default: Any,
    description: str,
    minimum: float | None = None,
    maximum: float | None = None,
    read_only: bool = False,
) -> Any:
    """Declare a parameter with a description and, for numbers, an inclusive range that
    rclpy enforces on every set; returns its current value."""
    descriptor = ParameterDescriptor(description=description, read_only=read_only)
    if minimum is not None and maximum is not None:
        if isinstance(default, bool):
            pass
        elif isinstance(default, int):
            descriptor.integer_range = [IntegerRange(from_value=int(minimum), to_value=int(maximum), step=1)]
        elif isinstance(default, float):
            descriptor.floating_point_range = [
                FloatingPointRange(from_value=float(minimum), to_value=float(maximum), step=0.0)
            ]
    return node.declare_parameter(name, default, descriptor).value


def declare_cell(node: Node) -> None:
    """Declare the cell.yaml parameters the perception nodes use (same names, same defaults),
    and reject poses that are not 6 finite numbers."""
    declare(
        node,
        "cell.T_tray_camera",
        list(map(float, cell.T_TRAY_CAMERA_POSE)),
        "camera optical frame in the tray frame [x, y, z, roll, pitch, yaw] (m, rad; hand-eye calibration)",
    )
    declare(
        node,
        "cell.T_tray_measure",
        list(map(float, cell.T_TRAY_MEASURE_POSE)),
        "measuring pose of scoop_tip in the tray frame [x, y, z, roll, pitch, yaw] (m, rad)",
    )
    declare(node, "tray.size", list(map(float, cell.TRAY_SIZE)), "inner tray length, width, wall height (m)")
    declare(node, "scoop.width", cell.SCOOP_WIDTH, "scoop blade width (m)", 0.01, 0.5)

    def check(parameters) -> SetParametersResult:
        for parameter in parameters:
            if parameter.name in ("cell.T_tray_camera", "cell.T_tray_measure"):
                try:
                    matrix_from_pose(parameter.value)
                except (PerceptionError, TransformError) as error:
                    return SetParametersResult(successful=False, reason=f"{parameter.name}: {error}")
            if parameter.name == "tray.size":
                values = list(parameter.value)
                if len(values) != 3 or not all(np.isfinite(values)) or min(values) <= 0:
                    return SetParametersResult(
                        successful=False,
                        reason="tray.size must be 3 positive numbers [length, width, height] (m)",
                    )
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(check)


def pose_parameter(node: Node, name: str) -> np.ndarray:
    """(4, 4) transform of a [x, y, z, roll, pitch, yaw] parameter."""
    return matrix_from_pose(node.get_parameter(name).value)


def wait_future(future, timeout_s: float) -> Any | None:
    """The future's result, or None if it did not complete within timeout_s (the future is
    then cancelled). Call only from a thread the executor is not blocked on."""
    done = threading.Event()
    future.add_done_callback(lambda _future: done.set())
    if not done.wait(timeout_s):
        future.cancel()
        return None
    return future.result()


def spin(make_node: Callable[[], Node], threads: int = 4) -> None:
    """The Jazzy node main: init, spin (multi-threaded, so a service can wait for topics
    and other services), and shut down cleanly on Ctrl-C or external shutdown."""
    rclpy.init()
    node = make_node()
    executor = MultiThreadedExecutor(num_threads=threads)
    executor.add_node(node)
    try:
        # spin_once in a loop: rclpy 7.1.6's MultiThreadedExecutor.spin() can miss SIGINT.
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.2)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
