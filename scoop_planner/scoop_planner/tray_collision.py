"""Collision check of the UR5e and its scoop against the tray (walls and floor, as boxes).

Pure numpy, no ROS. Everything is expressed in the ``tray`` frame (origin at the centre of
the tray floor, z up).

Model
-----
- The tray: four walls of ``wall_thickness`` just outside the inner ``tray_size`` footprint,
  from the floor (z = 0) to the wall height, and a floor slab below z = 0. Axis-aligned boxes.
- The scoop: a box fixed to ``scoop_tip`` (default x in [-0.12, 0] behind the cutting edge,
  y within the blade width, z in [0, 0.04] on the opening side), checked as a grid of points
  on its surface no more than ``point_spacing`` apart, plus the handle from the flange to the
  back of the box.
- The arm: spheres of ``link_radius`` along the straight segments joining the origins of the
  DH frames 1..6 (shoulder to flange), no more than ``point_spacing`` apart. The DH origins
  lie on the joint axes, not on the link shells, so this is an approximation of the arm's
  volume; the margin covers the difference near the tray.
A point collides when its distance to a box is below its radius plus ``margin``. The terrain
is not an obstacle: the scoop is meant to enter it.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np

from scoop_description import CELL

__all__ = ["TrayCollisionModel"]


def _segment_points(a: np.ndarray, b: np.ndarray, spacing: float) -> np.ndarray:
    n = max(1, int(np.ceil(np.linalg.norm(b - a) / spacing)))
    t = np.linspace(0.0, 1.0, n + 1)[:, None]
    return (1.0 - t) * a + t * b


def _box_surface_points(lo: np.ndarray, hi: np.ndarray, spacing: float) -> np.ndarray:
    axes = [np.linspace(lo[i], hi[i], max(2, int(np.ceil((hi[i] - lo[i]) / spacing)) + 1)) for i in range(3)]
    g = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    on_face = np.any(np.isclose(g, lo) | np.isclose(g, hi), axis=1)
    return g[on_face]


@dataclass(frozen=True)
class TrayCollisionModel:
    """Tray boxes and the robot's collision points.

    Attributes:
        tray_size: (3,) inner length, width, wall height of the tray, m.
        wall_thickness, floor_thickness: m.
        scoop_box_min, scoop_box_max: (3,) corners of the scoop box in the scoop_tip frame, m.
        flange_in_tip: (3,) the flange origin in the scoop_tip frame (start of the handle), m.
        link_radius: radius of the arm's spheres, m.
        point_spacing: largest gap between collision points, m.
        margin: clearance required from every box, m.
    """

    tray_size: np.ndarray = field(default_factory=lambda: np.array(CELL.tray_size))
    wall_thickness: float = 0.02
    floor_thickness: float = 0.02
    scoop_box_min: np.ndarray = field(default_factory=lambda: np.array([-0.12, -0.04, 0.0]))
    scoop_box_max: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.04, 0.04]))
    # the flange lies T_flange_tip.z behind the cutting edge, along -x of scoop_tip
    flange_in_tip: np.ndarray = field(default_factory=lambda: np.array([-CELL.T_flange_tip[2], 0.0, 0.0]))
    link_radius: float = 0.06
    point_spacing: float = 0.01
    margin: float = 0.005

    def __post_init__(self) -> None:
        lx, ly, h = (float(v) for v in self.tray_size)
        hx, hy, t = lx / 2.0, ly / 2.0, self.wall_thickness
        boxes = np.array(
            [
                [[hx, -hy - t, 0.0], [hx + t, hy + t, h]],  # wall +x
                [[-hx - t, -hy - t, 0.0], [-hx, hy + t, h]],  # wall -x
                [[-hx - t, hy, 0.0], [hx + t, hy + t, h]],  # wall +y
                [[-hx - t, -hy - t, 0.0], [hx + t, -hy, h]],  # wall -y
                [[-hx - t, -hy - t, -self.floor_thickness], [hx + t, hy + t, 0.0]],  # floor
            ]
        )
        object.__setattr__(self, "boxes", boxes)
        object.__setattr__(self, "box_names", ("wall +x", "wall -x", "wall +y", "wall -y", "floor"))
        lo, hi = np.asarray(self.scoop_box_min, float), np.asarray(self.scoop_box_max, float)
        scoop = _box_surface_points(lo, hi, self.point_spacing)
        handle = _segment_points(np.asarray(self.flange_in_tip, float), np.array([lo[0], 0.0, 0.0]), 0.01)
        points = np.vstack([scoop, handle])
        object.__setattr__(self, "scoop_points_tip", points)
        # a sphere around the scoop's points: clear of every box by more than the margin, no
        # point of them can collide (the exact check below is skipped then)
        centre = 0.5 * (points.min(axis=0) + points.max(axis=0))
        object.__setattr__(self, "_scoop_centre_tip", centre)
        object.__setattr__(self, "_scoop_radius", float(np.max(np.linalg.norm(points - centre, axis=1))))

    def box_distances(self, points: np.ndarray) -> np.ndarray:
        """Distances (M, B) from points (M, 3) in the tray frame to each box (0 inside)."""
        lo, hi = self.boxes[:, 0], self.boxes[:, 1]
        p = points[:, None, :]
        gap = np.maximum(np.maximum(lo - p, 0.0), p - hi)
        return np.linalg.norm(gap, axis=-1)

    def arm_points(self, T_tray_frames: np.ndarray) -> np.ndarray:
        """Sphere centres (M, 3) along the arm for DH frames (7, 4, 4) in the tray frame."""
        origins = T_tray_frames[1:, :3, 3]
        return np.vstack([_segment_points(a, b, self.point_spacing) for a, b in itertools.pairwise(origins)])

    def first_collision(self, T_tray_tip: np.ndarray, T_tray_frames: np.ndarray | None = None) -> str | None:
        """What collides for one configuration, or None.

        Args:
            T_tray_tip: (4, 4) scoop_tip in the tray frame.
            T_tray_frames: (7, 4, 4) DH frames 0..6 in the tray frame, or None to check only the scoop.

        Returns:
            A phrase such as ``"scoop vs wall +x"`` or ``"arm vs floor"``, None when free.
        """
        # Bounding spheres first, in one call: the scoop's points, then each link of the arm.
        # A sphere farther than its reach from every box (by 1 um, against rounding) holds no
        # colliding point (a point's distance to a box is at least the centre's less the radius),
        # so the exact check of its points is skipped; the rest are checked in arm_points' order.
        R, t = T_tray_tip[:3, :3], T_tray_tip[:3, 3]
        reach = self.link_radius + self.margin
        centres, radii, reaches = [R @ self._scoop_centre_tip + t], [self._scoop_radius], [self.margin]
        links = []
        if T_tray_frames is not None:
            links = list(itertools.pairwise(T_tray_frames[1:, :3, 3]))
            for a, b in links:
                centres.append(0.5 * (a + b))
                radii.append(0.5 * float(np.linalg.norm(b - a)))
                reaches.append(reach)
        clear = (
            np.min(self.box_distances(np.asarray(centres)), axis=1) - np.asarray(radii)
            > np.asarray(reaches) + 1e-6
        )
        if not clear[0]:
            hit = self.box_distances(self.scoop_points_tip @ R.T + t) < self.margin
            if hit.any():
                return f"scoop vs {self.box_names[int(np.argwhere(hit)[0, 1])]}"
        for (a, b), free in zip(links, clear[1:], strict=True):
            if free:
                continue
            hit = self.box_distances(_segment_points(a, b, self.point_spacing)) < reach
            if hit.any():
                return f"arm vs {self.box_names[int(np.argwhere(hit)[0, 1])]}"
        return None
