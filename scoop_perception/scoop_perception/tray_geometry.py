"""Pixel <-> camera <-> tray mapping and the tray's height map, for a pinhole camera.

Conventions
-----------
- Pixels (u, v): u along image columns (right), v along rows (down); integer values are
  pixel centres, so ``cx = (width - 1) / 2`` is the image centre.
- Depth: metres along the camera's optical axis (z of the optical frame), as RealSense
  aligned depth gives it; a camera point is ``depth * K^-1 [u, v, 1]``.
- ``K`` is the 3x3 intrinsic matrix; ``T_tray_camera`` the 4x4 pose of the camera
  optical frame (x right, y down, z forward) in the tray frame (z up), so
  ``p_tray = T_tray_camera @ p_camera``. The functions accept any reference frame in
  place of ``tray`` (volume measurement uses the scoop's frame).
- Image yaw: the angle of a direction in the image, from +u towards +v (rad).

Public API (stable; other packages call it)
-------------------------------------------
- ``tray_to_pixel(xyz_tray, K, T_tray_camera) -> (uv (N,2), depth (N,))``
- ``pixel_to_tray(uv, depth, K, T_tray_camera) -> xyz_tray (N,3)``
- ``yaw_tray_to_image(yaw, T_tray_camera, K=None, xyz_tray=None) -> yaw_image (N,)``
- ``GridSpec``, ``HeightMap``, ``height_map(depth, K, T_tray_camera, grid) -> HeightMap``
- ``surface_height(height_map, x, y) -> z (N,)``
- ``inside_tray(xy, tray_size=cell.TRAY_SIZE, margin=0.0) -> bool (N,)``

Pure numpy/OpenCV; imports no rclpy.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from scoop_description.transforms import invert_transform
from scoop_perception import cell
from scoop_perception.errors import InvalidDepthError, InvalidImageError, InvalidInputError


def check_intrinsics(K: np.ndarray) -> np.ndarray:
    """Return K as a float64 (3,3) array; raise InvalidImageError if it is not a pinhole K."""
    K = np.asarray(K, dtype=np.float64)
    if K.shape != (3, 3) or not np.all(np.isfinite(K)):
        raise InvalidImageError(f"intrinsics K must be a finite 3x3 matrix; got shape {K.shape}")
    if K[0, 0] <= 0 or K[1, 1] <= 0 or not np.allclose(K[2], (0.0, 0.0, 1.0)) or K[1, 0] != 0:
        raise InvalidImageError(
            f"intrinsics K must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0; got {K.tolist()}"
        )
    return K


def check_transform(T: np.ndarray, name: str = "T_tray_camera") -> np.ndarray:
    """Return T as a float64 (4,4) rigid transform; raise InvalidInputError otherwise."""
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise InvalidInputError(f"{name} must be a finite 4x4 matrix; got shape {T.shape}")
    R = T[:3, :3]
    if (
        not np.allclose(R @ R.T, np.eye(3), atol=1e-6)
        or np.linalg.det(R) < 0
        or not np.allclose(T[3], (0, 0, 0, 1))
    ):
        raise InvalidInputError(f"{name} must be a rigid transform (orthonormal rotation, last row 0 0 0 1)")
    return T


def _points(xyz: np.ndarray, name: str) -> np.ndarray:
    xyz = np.asarray(xyz, dtype=np.float64)
    if xyz.ndim == 1:
        xyz = xyz[None, :]
    if xyz.ndim != 2 or xyz.shape[1] != 3:
        raise InvalidInputError(f"{name} must have shape (N, 3); got {xyz.shape}")
    return xyz


def tray_to_pixel(
    xyz_tray: np.ndarray, K: np.ndarray, T_tray_camera: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Project tray points into the image.

    Args:
        xyz_tray: (N, 3) or (3,) points in the tray frame, m.
        K: (3, 3) intrinsics.
        T_tray_camera: (4, 4) camera optical frame in the tray frame.

    Returns:
        uv: (N, 2) pixel coordinates (float64); depth: (N,) m along the optical axis
        (<= 0 for points behind the camera, whose uv are NaN).
    """
    K = check_intrinsics(K)
    T_camera_tray = invert_transform(check_transform(T_tray_camera))
    xyz = _points(xyz_tray, "xyz_tray")
    p_camera = xyz @ T_camera_tray[:3, :3].T + T_camera_tray[:3, 3]
    depth = p_camera[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        ray = p_camera / np.where(depth > 0, depth, np.nan)[:, None]
    uv = ray @ K[:2].T
    return uv, depth


def pixel_to_tray(uv: np.ndarray, depth: np.ndarray, K: np.ndarray, T_tray_camera: np.ndarray) -> np.ndarray:
    """Back-project pixels with their depth into the tray frame.

    Args:
        uv: (N, 2) or (2,) pixel coordinates.
        depth: (N,) or scalar, m along the optical axis.
        K: (3, 3) intrinsics.
        T_tray_camera: (4, 4) camera optical frame in the tray frame.

    Returns:
        (N, 3) points in the tray frame, m.
    """
    K = check_intrinsics(K)
    T = check_transform(T_tray_camera)
    uv = np.asarray(uv, dtype=np.float64)
    if uv.ndim == 1:
        uv = uv[None, :]
    if uv.ndim != 2 or uv.shape[1] != 2:
        raise InvalidInputError(f"uv must have shape (N, 2); got {uv.shape}")
    depth = np.broadcast_to(np.asarray(depth, dtype=np.float64).reshape(-1), (uv.shape[0],))
    homogeneous = np.column_stack([uv, np.ones(len(uv))])
    rays = np.linalg.solve(K, homogeneous.T).T
    p_camera = rays * depth[:, None]
    return p_camera @ T[:3, :3].T + T[:3, 3]


def yaw_tray_to_image(
    yaw: np.ndarray,
    T_tray_camera: np.ndarray,
    K: np.ndarray | None = None,
    xyz_tray: np.ndarray | None = None,
) -> np.ndarray:
    """Image yaw (from +u towards +v) of the tray direction (cos yaw, sin yaw, 0).

    Without ``K`` and ``xyz_tray`` the direction is mapped by the camera rotation alone
    (exact for an image plane parallel to the tray with fx = fy, as in the cell, where
    image yaw = -tray yaw). With both, the direction is projected exactly at each point:
    the image direction of a small step from ``xyz_tray[i]`` along yaw[i].

    Args:
        yaw: (N,) or scalar, rad in the tray frame.
        T_tray_camera: (4, 4).
        K: (3, 3) intrinsics, optional.
        xyz_tray: (N, 3) start points, optional (needs K).

    Returns:
        (N,) image yaw in (-pi, pi].
    """
    T = check_transform(T_tray_camera)
    yaw = np.asarray(yaw, dtype=np.float64).reshape(-1)
    direction_tray = np.column_stack([np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)])
    if K is None or xyz_tray is None:
        direction_camera = direction_tray @ T[:3, :3]  # R^T d for each row
        if K is not None:
            K = check_intrinsics(K)
            direction_camera = direction_camera[:, :2] @ K[:2, :2].T  # scaled by fx, fy (and skew)
        return np.arctan2(direction_camera[:, 1], direction_camera[:, 0])
    xyz = _points(xyz_tray, "xyz_tray")
    if len(xyz) != len(yaw):
        raise InvalidInputError(f"yaw ({len(yaw)}) and xyz_tray ({len(xyz)}) must have the same length")
    step = 1e-3
    uv0, _ = tray_to_pixel(xyz, K, T)
    uv1, _ = tray_to_pixel(xyz + step * direction_tray, K, T)
    d = uv1 - uv0
    return np.arctan2(d[:, 1], d[:, 0])


def inside_tray(
    xy: np.ndarray, tray_size: tuple[float, float, float] = cell.TRAY_SIZE, margin: float = 0.0
) -> np.ndarray:
    """(N,) bool: which (N, 2) tray points lie inside the tray floor shrunk by ``margin`` m."""
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    half_x, half_y = tray_size[0] / 2 - margin, tray_size[1] / 2 - margin
    return (np.abs(xy[:, 0]) <= half_x) & (np.abs(xy[:, 1]) <= half_y)


@dataclass(frozen=True)
class GridSpec:
    """A regular x-y grid of square cells in a reference frame (the tray by default).

    Cell (row i, column j) has its centre at x = x_min + (j + 0.5) * resolution,
    y = y_min + (i + 0.5) * resolution; arrays over the grid have shape (ny, nx).
    """

    x_min: float = -cell.TRAY_SIZE[0] / 2
    x_max: float = cell.TRAY_SIZE[0] / 2
    y_min: float = -cell.TRAY_SIZE[1] / 2
    y_max: float = cell.TRAY_SIZE[1] / 2
    resolution: float = 0.005

    def __post_init__(self) -> None:
        values = (self.x_min, self.x_max, self.y_min, self.y_max, self.resolution)
        if not all(np.isfinite(values)) or self.resolution <= 0:
            raise InvalidInputError(f"grid needs finite bounds and resolution > 0; got {self}")
        if self.x_max - self.x_min < self.resolution or self.y_max - self.y_min < self.resolution:
            raise InvalidInputError(f"grid needs x_max - x_min and y_max - y_min >= resolution; got {self}")

    @property
    def shape(self) -> tuple[int, int]:
        """(ny, nx)."""
        nx = round((self.x_max - self.x_min) / self.resolution)
        ny = round((self.y_max - self.y_min) / self.resolution)
        return ny, nx

    def cell_centres(self) -> tuple[np.ndarray, np.ndarray]:
        """(ny, nx) x and y of every cell centre."""
        ny, nx = self.shape
        x = self.x_min + (np.arange(nx) + 0.5) * self.resolution
        y = self.y_min + (np.arange(ny) + 0.5) * self.resolution
        return np.meshgrid(x, y)


@dataclass(frozen=True)
class HeightMap:
    """Surface height over a grid.

    Attributes:
        heights: (ny, nx) float64, m, z of the surface in the grid's frame; cells that no
            pixel saw are filled from the nearest seen cell.
        observed: (ny, nx) bool, cells that at least one valid depth pixel fell into.
        counts: (ny, nx) int, number of depth pixels per cell.
        grid: the grid.
    """

    heights: np.ndarray
    observed: np.ndarray
    counts: np.ndarray
    grid: GridSpec


def check_depth(depth: np.ndarray) -> np.ndarray:
    """Return depth as float32 (H, W); raise InvalidImageError for other shapes."""
    depth = np.asarray(depth)
    if depth.ndim != 2 or depth.size == 0:
        raise InvalidImageError(f"depth must be a 2-D (H, W) image of metres; got shape {depth.shape}")
    if depth.dtype.kind not in "fiu":
        raise InvalidImageError(f"depth must be numeric (float32 metres); got dtype {depth.dtype}")
    return depth.astype(np.float32, copy=False)


def valid_depth_mask(depth: np.ndarray) -> np.ndarray:
    """(H, W) bool: finite and > 0 (0 and NaN mean 'no data')."""
    return np.isfinite(depth) & (depth > 0)


def height_map(
    depth: np.ndarray,
    K: np.ndarray,
    T_tray_camera: np.ndarray,
    grid: GridSpec | None = None,
    pixel_mask: np.ndarray | None = None,
) -> HeightMap:
    """Height map of the surface seen in a depth image, by averaging back-projected pixels.

    Every valid pixel (depth finite and > 0, and inside ``pixel_mask`` if given) is
    back-projected into the grid's frame and its z averaged into the cell it falls in.

    Args:
        depth: (H, W) float, m along the optical axis; 0/NaN = no data.
        K: (3, 3) intrinsics.
        T_tray_camera: (4, 4) camera in the grid's frame.
        grid: the grid (default: the whole tray at 5 mm).
        pixel_mask: optional (H, W) bool, pixels to use.

    Raises:
        InvalidDepthError: no valid pixel falls into the grid.
    """
    grid = grid or GridSpec()
    depth = check_depth(depth)
    K = check_intrinsics(K)
    T = check_transform(T_tray_camera)
    valid = valid_depth_mask(depth)
    if pixel_mask is not None:
        if pixel_mask.shape != depth.shape:
            raise InvalidInputError(f"pixel_mask shape {pixel_mask.shape} differs from depth {depth.shape}")
        valid &= pixel_mask
    v, u = np.nonzero(valid)
    d = depth[v, u].astype(np.float64)
    ray_x = (u - K[0, 2] - K[0, 1] * (v - K[1, 2]) / K[1, 1]) / K[0, 0]
    ray_y = (v - K[1, 2]) / K[1, 1]
    p_camera = np.column_stack([ray_x * d, ray_y * d, d])
    p = p_camera @ T[:3, :3].T + T[:3, 3]
    ny, nx = grid.shape
    col = np.floor((p[:, 0] - grid.x_min) / grid.resolution).astype(np.int64)
    row = np.floor((p[:, 1] - grid.y_min) / grid.resolution).astype(np.int64)
    keep = (col >= 0) & (col < nx) & (row >= 0) & (row < ny)
    if not np.any(keep):
        raise InvalidDepthError(
            f"no valid depth pixel falls inside the grid x [{grid.x_min}, {grid.x_max}] "
            f"y [{grid.y_min}, {grid.y_max}] m"
        )
    flat = row[keep] * nx + col[keep]
    counts = np.bincount(flat, minlength=ny * nx)
    sums = np.bincount(flat, weights=p[keep, 2], minlength=ny * nx)
    observed = counts > 0
    heights = np.zeros(ny * nx)
    heights[observed] = sums[observed] / counts[observed]
    heights = heights.reshape(ny, nx)
    observed = observed.reshape(ny, nx)
    if not observed.all():
        heights = fill_nearest(heights, observed)
    return HeightMap(heights=heights, observed=observed, counts=counts.reshape(ny, nx), grid=grid)


def fill_nearest(values: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Copy of a (H, W) array whose invalid entries take the value of the nearest valid one.

    Raises:
        InvalidDepthError: no entry is valid.
    """
    if not np.any(valid):
        raise InvalidDepthError("no valid value to fill from")
    invalid = (~valid).astype(np.uint8)
    _, labels = cv2.distanceTransformWithLabels(invalid, cv2.DIST_L2, 5, labelType=cv2.DIST_LABEL_PIXEL)
    # labels number the valid (zero) pixels in row-major scan order, starting at 1.
    source_index = np.flatnonzero(valid.reshape(-1))
    filled = values.copy()
    holes = ~valid
    filled[holes] = values.reshape(-1)[source_index[labels[holes] - 1]]
    return filled


def surface_height(height_map: HeightMap, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinearly interpolated surface height at tray points.

    Args:
        height_map: from :func:`height_map`.
        x, y: (N,) or scalars, m in the grid's frame; points outside the grid take the
            nearest edge cell.

    Returns:
        (N,) z, m.
    """
    grid = height_map.grid
    x = np.asarray(x, dtype=np.float64).reshape(-1)
    y = np.asarray(y, dtype=np.float64).reshape(-1)
    if x.shape != y.shape:
        raise InvalidInputError(f"x ({x.shape}) and y ({y.shape}) must have the same shape")
    ny, nx = grid.shape
    fx = np.clip((x - grid.x_min) / grid.resolution - 0.5, 0.0, nx - 1.0)
    fy = np.clip((y - grid.y_min) / grid.resolution - 0.5, 0.0, ny - 1.0)
    x0 = np.minimum(np.floor(fx).astype(np.int64), max(nx - 2, 0))
    y0 = np.minimum(np.floor(fy).astype(np.int64), max(ny - 2, 0))
    x1 = np.minimum(x0 + 1, nx - 1)
    y1 = np.minimum(y0 + 1, ny - 1)
    ax, ay = fx - x0, fy - y0
    h = height_map.heights
    top = h[y0, x0] * (1 - ax) + h[y0, x1] * ax
    bottom = h[y1, x0] * (1 - ax) + h[y1, x1] * ax
    return top * (1 - ay) + bottom * ay
