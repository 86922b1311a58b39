"""Whether the arm hides part of the tray from the overhead camera (the mission's early capture).

Before each observation the mission moves the arm from the measuring pose (where it hides about
a sixth of the tray) to the observing pose. It need not wait for the whole move: it captures as
soon as the arm has left the camera's view of the tray for good, and extracts patches, scores and
plans during the rest of the move. This module says when that is. Pure numpy, no ROS.

Model
-----
- **The view**: the pyramid from the camera's optical centre through the tray's rectangle at the
  height of its walls, widened by ``pad`` (the walls and a margin). Every ray from the camera to
  the terrain inside the tray runs in it.
- **The arm**: spheres of ``arm_radius`` along the straight segments joining the DH frame origins
  0..6 (the simulated arm is capsules along those segments, radius 0.05 m, with a joint cylinder
  of radius 0.05 m and half-length 0.06 m at each joint: 0.08 m holds them all), and the scoop as
  the tray collision model's points (radius ``margin``). The real UR5e's links are offset from the
  DH segments by up to ~0.14 m (the shoulder and elbow offsets): give it ``arm_radius`` 0.22.
- A sphere is **clear** when one side plane of the pyramid leaves it wholly outside by more than
  ``margin``. This is conservative: a sphere just outside an edge of the pyramid can count as
  inside, never the other way round.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np

from scoop_description import CELL
from scoop_description.transforms import matrix_from_pose
from scoop_planner.cell_geometry import CellGeometry
from scoop_planner.errors import PlannerError
from scoop_planner.tray_collision import TrayCollisionModel
from scoop_planner.ur5e_kinematics import UR5eKinematics

__all__ = ["DEFAULT_ARM_RADIUS", "CameraView"]

DEFAULT_ARM_RADIUS = 0.08  # m: the simulated arm's capsules and joint cylinders


@dataclass(frozen=True)
class CameraView:
    """The camera's view of the tray and the arm's spheres.

    Attributes:
        arm_radius: radius of the spheres along the arm's DH segments, m.
        margin: clearance required between the view and every sphere, m.
        pad: how far the view's rectangle reaches beyond the tray's inner walls, m.
        spacing: largest gap between sphere centres along a segment, m.
        T_tray_camera: (4, 4) the camera's optical frame in the tray frame.
        cell: the cell (T_tray_base, T_flange_tip).
    """

    arm_radius: float = DEFAULT_ARM_RADIUS
    margin: float = 0.02
    pad: float = 0.03
    spacing: float = 0.02
    T_tray_camera: np.ndarray = field(default_factory=lambda: matrix_from_pose(CELL.T_tray_camera))
    cell: CellGeometry = field(default_factory=CellGeometry)

    def __post_init__(self) -> None:
        for name in ("arm_radius", "margin", "pad", "spacing"):
            value = float(getattr(self, name))
            if not (np.isfinite(value) and value >= 0.0) or (name == "spacing" and value == 0.0):
                raise PlannerError(
                    f"CameraView.{name} must be a finite distance >= 0 m (spacing > 0), got {value}"
                )
        apex = np.asarray(self.T_tray_camera, dtype=float)[:3, 3]
        lx, ly, h = (float(v) for v in self.cell.tray_size)
        if apex[2] <= h:
            raise PlannerError(f"the camera ({apex[2]:.3f} m) must be above the tray walls ({h:.3f} m)")
        hx, hy = lx / 2.0 + self.pad, ly / 2.0 + self.pad
        corners = np.array([[hx, hy, h], [-hx, hy, h], [-hx, -hy, h], [hx, -hy, h]])
        centre = np.array([0.0, 0.0, h])
        normals = []
        for a, b in itertools.pairwise([*corners, corners[0]]):
            n = np.cross(a - apex, b - apex)
            n /= np.linalg.norm(n)
            normals.append(n if n @ (centre - apex) < 0.0 else -n)  # outward: the centre inside
        object.__setattr__(self, "_apex", apex)
        object.__setattr__(self, "_normals", np.array(normals))  # (4, 3)
        collision = TrayCollisionModel(point_spacing=self.spacing)
        object.__setattr__(self, "_scoop_points_tip", collision.scoop_points_tip)
        object.__setattr__(self, "_kinematics", UR5eKinematics())

    def _spheres(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Sphere centres (M, 3) in the tray frame and radii (M,) of the arm at joints ``q`` (6,)."""
        frames = self.cell.T_tray_base @ self._kinematics.joint_frames(q)  # (7, 4, 4) DH frames 0..6
        origins = frames[:, :3, 3]
        arm = []
        for a, b in itertools.pairwise(origins):
            n = max(1, int(np.ceil(np.linalg.norm(b - a) / self.spacing)))
            t = np.linspace(0.0, 1.0, n + 1)[:, None]
            arm.append((1.0 - t) * a + t * b)
        arm_points = np.vstack(arm)
        T_tray_tip = frames[6] @ self.cell.T_flange_tip
        scoop = self._scoop_points_tip @ T_tray_tip[:3, :3].T + T_tray_tip[:3, 3]
        radii = np.concatenate(
            [np.full(len(arm_points), self.arm_radius), np.full(len(scoop), self.spacing / 2.0)]
        )
        return np.vstack([arm_points, scoop]), radii

    def hides(self, q: np.ndarray) -> bool:
        """Whether the arm at joints ``q`` (6,) rad may hide part of the tray from the camera."""
        centres, radii = self._spheres(np.asarray(q, dtype=float))
        outside = np.max((centres - self._apex) @ self._normals.T, axis=1)  # (M,) signed, m
        return bool(np.any(outside <= radii + self.margin))

    def clear_from(self, joint_path: np.ndarray) -> int:
        """The first sample of ``joint_path`` (T, 6) rad from which no later sample hides the tray;
        T when the last one does."""
        path = np.asarray(joint_path, dtype=float).reshape(-1, 6)
        first = len(path)
        for i in range(len(path) - 1, -1, -1):
            if self.hides(path[i]):
                break
            first = i
        return first
