"""Vol-Max: the volume of terrain inside each scoop's swept volume (the paper's Vol-Max baseline).

Following the excavation strategy the paper compares with, a scoop is scored by how much
material its swept volume intersects in the current height map, without any learning.

Swept volume of one action (x, y, yaw, depth): the blade of width ``w`` starts at the
surface height z0 under (x, y), goes down at the attack angle until it is ``depth`` below
z0, then drags ``drag_length`` along yaw. Along the path coordinate s the blade tip's
lower envelope is ``z_tip(s) = z0 - min(depth, s * tan(pi - attack_angle))`` for
``0 <= s <= run(depth) + drag_length``. The bowl takes in what lies between the tip and the
top of the scoop body, ``body_height`` above it (the bowl's depth at the blade): the scoop's
share of the terrain over a footprint point is ``min(max(0, h - z_tip), body_height)``.
Material above the body is not taken in but bulldozed ahead of the scoop, where it spills;
``overflow_weight`` subtracts that share: the score is
``integral over the footprint of [min(cut, H) - w max(0, cut - H)]``, ``cut = h(x, y) - z_tip(s)``.
The closing rotation and the 2 cm lift add no new footprint and are left out. Vol-Max scoops
with the stiff controller only (``stiffness``), the one that follows the commanded path this
model assumes; without it, soft and hard twins tie and the lower index (soft) would win.

Measured in scoop_sim (plan seed 0, trial terrains ``1000 * terrain``; runs/vm in the report of
the change that added this): the unbounded column (H = inf, w = 0, either stiffness) ranks
first the deep cuts up steep faces, e.g. 1046 cm^3 swept for a scoop that held 45 cm^3 where
level deep scoops held 137 cm^3 on average, and after the first scoop the walls of its own
trench (swept 1500-1900 cm^3, held 0): it fell below a random policy. On the 15 plan-seed-0
terrains (trial terrain ``1000 * terrain``, the committed B, budget 20, one trial each) the old
score succeeded 33.3 % (15.33 attempts on average), random 60.0 % (9.87), this one 80.0 % (8.00);
with a second trial (``1000 * terrain + 1``) this one 83.3 % (7.83), random 60.0 % (10.27),
bootstrap 95 % intervals [66.6, 96.7] % and [36.7, 83.3] %. It loses where a fine material fills
the bowl best from a deep cut up a face (Mixture Sand+Bedding, Bedding+Shredded Cardboard).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from scoop_planner.action_grid import ATTACK_ANGLE, DRAG_LENGTH, SCOOP_WIDTH, STIFFNESS_HARD, ActionGrid
from scoop_planner.errors import PlannerError

# m, the bowl's depth at the blade: its flat bottom 3 cm below the edge plus 1.5 cm side walls
# (the cell's scoop; scoop_sim robot.py SCOOP_LIP + SCOOP_WALL).
SCOOP_BOWL_DEPTH = 0.045


@dataclass(frozen=True)
class HeightMap:
    """Terrain surface heights on a regular grid of the tray frame.

    Attributes:
        heights: (H, W) float64, m, surface z in the tray frame; NaN where unknown.
            Row i is at y = y0 + i * resolution, column j at x = x0 + j * resolution.
        x0, y0: m, tray coordinates of the centre of cell (0, 0).
        resolution: m, cell size.
    """

    heights: np.ndarray
    x0: float
    y0: float
    resolution: float

    def __post_init__(self) -> None:
        h = np.asarray(self.heights)
        if h.ndim != 2 or h.shape[0] < 2 or h.shape[1] < 2:
            raise PlannerError(f"height map of shape {h.shape}: expected (H, W) with H, W >= 2")
        if not (math.isfinite(self.resolution) and self.resolution > 0):
            raise PlannerError(f"height map resolution {self.resolution}: must be a positive length in m")

    def sample(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Bilinear surface height (m) at tray points x, y (any equal shapes); NaN outside or unknown."""
        h = np.asarray(self.heights, dtype=np.float64)
        fx = (np.asarray(x, dtype=np.float64) - self.x0) / self.resolution
        fy = (np.asarray(y, dtype=np.float64) - self.y0) / self.resolution
        rows, cols = h.shape
        outside = (fx < 0) | (fy < 0) | (fx > cols - 1) | (fy > rows - 1)
        fx = np.clip(fx, 0, cols - 1)
        fy = np.clip(fy, 0, rows - 1)
        j0 = np.minimum(np.floor(fx).astype(np.int64), cols - 2)
        i0 = np.minimum(np.floor(fy).astype(np.int64), rows - 2)
        tx, ty = fx - j0, fy - i0
        value = (
            h[i0, j0] * (1 - tx) * (1 - ty)
            + h[i0, j0 + 1] * tx * (1 - ty)
            + h[i0 + 1, j0] * (1 - tx) * ty
            + h[i0 + 1, j0 + 1] * tx * ty
        )
        return np.where(outside, np.nan, value)


@dataclass(frozen=True)
class SweptVolumeModel:
    """Geometry and integration steps of the swept-volume intersection."""

    attack_angle: float = ATTACK_ANGLE  # rad
    drag_length: float = DRAG_LENGTH  # m
    width: float = SCOOP_WIDTH  # m
    step_along: float = 0.005  # m, integration step along the path
    step_across: float = 0.01  # m, integration step across the blade
    body_height: float = SCOOP_BOWL_DEPTH  # m, top of the scoop body above the blade tip's path
    stiffness: int | None = STIFFNESS_HARD  # the only stiffness scored (others NaN); None: every one
    overflow_weight: float = 0.5  # score -= weight * volume above the body (pushed, not taken)

    def slope(self) -> float:
        """tan of the penetration line's angle below the horizontal."""
        descent = math.pi - self.attack_angle
        if not 0.0 < descent < math.pi / 2:
            raise PlannerError(
                f"attack angle {math.degrees(self.attack_angle):.1f} deg: valid range is (90, 180) deg"
            )
        return math.tan(descent)


def swept_intersection(
    grid: ActionGrid, height_map: HeightMap, model: SweptVolumeModel | None = None
) -> np.ndarray:
    """Volume (m^3) of terrain inside each action's swept volume: (N,) float64.

    NaN for actions whose start has no known surface height (outside the terrain);
    unknown cells inside a footprint contribute nothing.
    """
    model = model or SweptVolumeModel()
    slope = model.slope()
    depths = np.unique(grid.depth)
    longest = float(depths.max()) / slope + model.drag_length
    n_along = max(1, math.ceil(longest / model.step_along))
    n_across = max(1, math.ceil(model.width / model.step_across))
    ds = longest / n_along
    dl = model.width / n_across
    s = (np.arange(n_along) + 0.5) * ds  # (S,)
    lateral = (np.arange(n_across) + 0.5) * dl - model.width / 2  # (L,)

    c = np.cos(grid.start_yaw)[:, None, None]
    sn = np.sin(grid.start_yaw)[:, None, None]
    px = grid.start_x[:, None, None] + s[None, :, None] * c - lateral[None, None, :] * sn  # (P, S, L)
    py = grid.start_y[:, None, None] + s[None, :, None] * sn + lateral[None, None, :] * c
    surface = height_map.sample(px, py)  # (P, S, L)
    z0 = height_map.sample(grid.start_x, grid.start_y)  # (P,)
    above_start = np.nan_to_num(surface - z0[:, None, None], nan=-np.inf)  # height over z0

    per_start_depth = np.empty((grid.n_starts, depths.size))
    for k, depth in enumerate(depths):
        drop = np.minimum(depth, s * slope)  # (S,), tip below z0
        inside = s <= depth / slope + model.drag_length  # (S,)
        # material above the tip, up to the top of the scoop body, and what lies above that
        cut = np.clip(above_start + drop[None, :, None], 0.0, None)
        column = np.minimum(cut, model.body_height)
        if model.overflow_weight:
            column = column - model.overflow_weight * (cut - column)
        per_start_depth[:, k] = (column * inside[None, :, None]).sum(axis=(1, 2)) * ds * dl
    per_start_depth[~np.isfinite(z0)] = np.nan
    depth_index = np.searchsorted(depths, grid.depth)
    out = per_start_depth[grid.patch_index, depth_index]
    if model.stiffness is not None:
        out = np.where(grid.stiffness == model.stiffness, out, np.nan)
    return out


def height_map_from_cells(heights: np.ndarray, x_min: float, y_min: float, resolution: float) -> HeightMap:
    """A HeightMap from a grid given by its lower corner (cell (i, j) centred at min + (k + 0.5) * res).

    This is the convention of scoop_perception's ``tray_geometry.height_map`` (its ``grid.x_min``,
    ``grid.y_min``, ``grid.resolution``).
    """
    return HeightMap(
        np.asarray(heights, dtype=np.float64), x_min + resolution / 2, y_min + resolution / 2, resolution
    )
