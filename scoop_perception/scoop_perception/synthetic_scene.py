"""RGB-D images of synthetic scenes with known geometry (tests, demos, the fake camera).

Surfaces are height fields sampled densely into points, with vertical "skirts" where the
height steps, and z-buffered into a pinhole camera; pixels that see no point see the
tray floor plane. Sampling finer than the pixel footprint (about 1 mm at 0.5 m for the
cell camera) leaves no holes.

Pure numpy; imports no rclpy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scoop_description.transforms import invert_transform
from scoop_perception import cell
from scoop_perception.errors import InvalidInputError
from scoop_perception.tray_geometry import GridSpec, check_intrinsics, check_transform


@dataclass(frozen=True)
class PointCloud:
    """(M, 3) float64 points in the tray frame and (M, 3) uint8 colours."""

    points: np.ndarray
    colours: np.ndarray

    def __add__(self, other: PointCloud) -> PointCloud:
        return PointCloud(np.vstack([self.points, other.points]), np.vstack([self.colours, other.colours]))


def heightfield_points(
    heights: np.ndarray,
    grid: GridSpec,
    T_tray_frame: np.ndarray,
    colours: np.ndarray,
    mask: np.ndarray | None = None,
    skirt_bottom: float | None = None,
) -> PointCloud:
    """Points of a height field z = heights[i, j] over a grid of frame F, in the tray frame.

    Args:
        heights: (ny, nx) m, z in frame F at the grid's cell centres.
        grid: the grid (its resolution is the sampling step; keep it below the pixel footprint).
        T_tray_frame: (4, 4) frame F in the tray frame.
        colours: (ny, nx, 3) uint8 or (3,) one colour.
        mask: (ny, nx) bool, where the surface exists (default everywhere).
        skirt_bottom: z in F down to which edges of the mask are closed by vertical faces
            (default: the lowest height).
    """
    heights = np.asarray(heights, dtype=np.float64)
    if heights.shape != grid.shape:
        raise InvalidInputError(f"heights {heights.shape} must match the grid {grid.shape}")
    mask = np.ones(heights.shape, bool) if mask is None else np.asarray(mask, bool)
    colours = np.broadcast_to(np.asarray(colours, dtype=np.uint8), (*heights.shape, 3))
    bottom = float(heights[mask].min()) if skirt_bottom is None else float(skirt_bottom)
    x, y = grid.cell_centres()
    # The lowest 4-neighbour (outside the mask: the skirt bottom) gives each sample's skirt.
    padded = np.pad(np.where(mask, heights, bottom), 1, constant_values=bottom)
    lowest = np.minimum.reduce(
        [padded[:-2, 1:-1], padded[2:, 1:-1], padded[1:-1, :-2], padded[1:-1, 2:], heights]
    )
    step = grid.resolution
    drop = np.where(mask, heights - lowest, 0.0)
    n_skirt = np.ceil(drop / step).astype(np.int64)
    rows, cols = np.nonzero(mask)
    top = np.column_stack([x[rows, cols], y[rows, cols], heights[rows, cols]])
    top_colours = colours[rows, cols]
    repeat = n_skirt[rows, cols]
    skirt_index = np.repeat(np.arange(len(rows)), repeat)
    within = np.arange(repeat.sum()) - np.repeat(np.cumsum(repeat) - repeat, repeat)
    skirt = top[skirt_index].copy()
    skirt[:, 2] -= (within + 1) * step
    skirt[:, 2] = np.maximum(skirt[:, 2], lowest[rows, cols][skirt_index])
    points_frame = np.vstack([top, skirt])
    T = check_transform(T_tray_frame, "T_tray_frame")
    points = points_frame @ T[:3, :3].T + T[:3, 3]
    shade = np.clip(top_colours[skirt_index].astype(np.int32) * 3 // 4, 0, 255).astype(np.uint8)
    return PointCloud(points, np.vstack([top_colours, shade]))


def render(
    cloud: PointCloud,
    K: np.ndarray | None = None,
    T_tray_camera: np.ndarray | None = None,
    width: int = cell.CAMERA_WIDTH,
    height: int = cell.CAMERA_HEIGHT,
    floor_z: float = 0.0,
    floor_rgb: tuple[int, int, int] = (110, 100, 90),
) -> tuple[np.ndarray, np.ndarray]:
    """Z-buffered RGB-D image of a point cloud over the tray floor plane z = floor_z.

    Returns:
        rgb (H, W, 3) uint8, depth (H, W) float32 m along the optical axis.
    """
    K = check_intrinsics(cell.K_cell() if K is None else K)
    T_tray_camera = check_transform(cell.T_tray_camera_cell() if T_tray_camera is None else T_tray_camera)
    # Background: the floor plane by exact ray intersection.
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], axis=-1)
    direction_z = rays @ T_tray_camera[2, :3]
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = (floor_z - T_tray_camera[2, 3]) / direction_z
    depth = np.where(depth > 0, depth, 0.0).astype(np.float32)
    rgb = np.empty((height, width, 3), np.uint8)
    rgb[:] = floor_rgb
    if len(cloud.points) == 0:
        return rgb, depth
    T_camera_tray = invert_transform(T_tray_camera)
    p = cloud.points @ T_camera_tray[:3, :3].T + T_camera_tray[:3, 3]
    in_front = p[:, 2] > 1e-6
    p, colours = p[in_front], cloud.colours[in_front]
    uu = np.rint(K[0, 0] * p[:, 0] / p[:, 2] + K[0, 1] * p[:, 1] / p[:, 2] + K[0, 2]).astype(np.int64)
    vv = np.rint(K[1, 1] * p[:, 1] / p[:, 2] + K[1, 2]).astype(np.int64)
    inside = (uu >= 0) & (uu < width) & (vv >= 0) & (vv < height)
    pixel = vv[inside] * width + uu[inside]
    z, colours = p[inside, 2], colours[inside]
    order = np.lexsort((z, pixel))  # by pixel, nearest first
    first = order[np.unique(pixel[order], return_index=True)[1]]
    nearer = z[first] < depth.reshape(-1)[pixel[first]]
    chosen = first[nearer]
    depth.reshape(-1)[pixel[chosen]] = z[chosen]
    rgb.reshape(-1, 3)[pixel[chosen]] = colours[chosen]
    return rgb, depth


@dataclass(frozen=True)
class SyntheticScoop:
    """A box scoop at the measuring pose holding a known heap, for volume tests.

    The interior spans the given opening rectangle of the scoop_tip frame (floor z = 0),
    walls of ``wall_thickness`` rise to ``wall_height``; the contents are a flat layer of
    ``layer`` m plus a smooth mound of peak ``mound`` m (zero at the walls).
    """

    x_min: float = -0.10
    x_max: float = 0.0
    y_min: float = -cell.SCOOP_WIDTH / 2
    y_max: float = cell.SCOOP_WIDTH / 2
    wall_height: float = 0.04
    wall_thickness: float = 0.003
    layer: float = 0.0
    mound: float = 0.0
    step: float = 0.0004

    def _grid(self) -> GridSpec:
        t = self.wall_thickness
        return GridSpec(self.x_min - t, self.x_max + t, self.y_min - t, self.y_max + t, self.step)

    def content_height(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Contents' top above the floor at interior points (m)."""
        sx = (x - self.x_min) / (self.x_max - self.x_min)
        sy = (y - self.y_min) / (self.y_max - self.y_min)
        inside = (sx >= 0) & (sx <= 1) & (sy >= 0) & (sy <= 1)
        bump = np.sin(np.pi * np.clip(sx, 0, 1)) ** 2 * np.sin(np.pi * np.clip(sy, 0, 1)) ** 2
        return np.where(inside, self.layer + self.mound * bump, 0.0)

    @property
    def volume(self) -> float:
        """Exact contents volume, m^3: layer * area + mound * area / 4 (mean of sin^2 sin^2)."""
        area = (self.x_max - self.x_min) * (self.y_max - self.y_min)
        return self.layer * area + self.mound * area / 4.0

    def cloud(self, T_tray_measure: np.ndarray | None = None, colour=(200, 170, 120)) -> PointCloud:
        """The scoop and its contents as points in the tray frame."""
        T = cell.T_tray_measure_cell() if T_tray_measure is None else T_tray_measure
        grid = self._grid()
        x, y = grid.cell_centres()
        interior = (x >= self.x_min) & (x <= self.x_max) & (y >= self.y_min) & (y <= self.y_max)
        heights = np.where(interior, self.content_height(x, y), self.wall_height)
        colours = np.where(interior[..., None], np.asarray(colour, np.uint8), np.uint8(60))
        colours = np.where((interior & (heights <= 1e-9))[..., None], np.uint8(90), colours)
        return heightfield_points(heights, grid, T, colours.astype(np.uint8), skirt_bottom=-0.01)
