"""The work cell's geometry (tray, UR5e base, scoop tool, measuring pose) as numpy transforms.

The defaults are scoop_description's cell.yaml (the one source of these numbers, which the
nodes read as parameters); :meth:`CellGeometry.from_pose_vectors` builds the same
object from those parameter values. Pure numpy, no ROS.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from scoop_description import CELL
from scoop_description.transforms import matrix_from_pose
from scoop_planner.errors import PlannerError

__all__ = ["DEFAULT_POSES", "CellGeometry", "CellGeometryError"]

# cell.yaml: [x, y, z, roll, pitch, yaw] (m, rad, fixed-axis XYZ).
DEFAULT_POSES = {
    "T_tray_base": list(CELL.T_tray_base),
    "T_flange_tip": list(CELL.T_flange_tip),
    "T_tray_measure": list(CELL.T_tray_measure),
}
DEFAULT_TRAY_SIZE = CELL.tray_size
DEFAULT_SCOOP_WIDTH = CELL.scoop_width


class CellGeometryError(PlannerError):
    """Cell parameters of the wrong length or non-finite (the message names the parameter)."""


def _pose(name: str, value: list[float] | np.ndarray) -> np.ndarray:
    v = np.asarray(value, dtype=float)
    if v.shape != (6,) or not np.all(np.isfinite(v)):
        raise CellGeometryError(
            f"cell.{name} must be 6 finite numbers [x, y, z, roll, pitch, yaw], got {value}"
        )
    return matrix_from_pose(v)


@dataclass(frozen=True)
class CellGeometry:
    """Frames and sizes of the cell.

    Attributes:
        T_tray_base: (4, 4) UR5e base_link in the tray frame.
        T_flange_tip: (4, 4) tool frame scoop_tip on the flange (tool0).
        T_tray_measure: (4, 4) the measuring pose of scoop_tip in the tray frame.
        tray_size: (3,) inner length (x), width (y) and wall height (z) of the tray, m.
        scoop_width: blade width, m.
    """

    T_tray_base: np.ndarray = field(default_factory=lambda: matrix_from_pose(DEFAULT_POSES["T_tray_base"]))
    T_flange_tip: np.ndarray = field(default_factory=lambda: matrix_from_pose(DEFAULT_POSES["T_flange_tip"]))
    T_tray_measure: np.ndarray = field(
        default_factory=lambda: matrix_from_pose(DEFAULT_POSES["T_tray_measure"])
    )
    tray_size: np.ndarray = field(default_factory=lambda: np.array(DEFAULT_TRAY_SIZE))
    scoop_width: float = DEFAULT_SCOOP_WIDTH

    @classmethod
    def from_pose_vectors(
        cls,
        T_tray_base: list[float],
        T_flange_tip: list[float],
        T_tray_measure: list[float],
        tray_size: list[float],
        scoop_width: float,
    ) -> CellGeometry:
        """Build from cell.yaml's parameter values (pose vectors [x, y, z, roll, pitch, yaw])."""
        size = np.asarray(tray_size, dtype=float)
        if size.shape != (3,) or not np.all(np.isfinite(size)) or np.any(size <= 0.0):
            raise CellGeometryError(f"tray.size must be 3 positive lengths [x, y, z] (m), got {tray_size}")
        if not (math.isfinite(scoop_width) and scoop_width > 0.0):
            raise CellGeometryError(f"scoop.width must be a positive length (m), got {scoop_width}")
        return cls(
            T_tray_base=_pose("T_tray_base", T_tray_base),
            T_flange_tip=_pose("T_flange_tip", T_flange_tip),
            T_tray_measure=_pose("T_tray_measure", T_tray_measure),
            tray_size=size,
            scoop_width=float(scoop_width),
        )

    @property
    def T_base_tray(self) -> np.ndarray:
        """(4, 4) the tray frame in base_link."""
        return np.linalg.inv(self.T_tray_base)
