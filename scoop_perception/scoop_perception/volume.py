"""Scooped volume from depth at the measuring pose (the paper's method).

With the scoop held at the measuring pose (``T_tray_measure``, the `scoop_tip` frame:
origin at the centre of the cutting edge, x along the blade away from the flange, z the
normal of the opening), every depth pixel is back-projected into the scoop frame and
averaged into a height map over the scoop's opening (an x-y rectangle of that frame).
The volume is the integral of this height map minus the empty scoop's height map at the
same pose, recorded beforehand by calibration.

Public API
----------
- ``ScoopOpening(x_min=-0.10, x_max=0.0, y_min=-0.04, y_max=0.04, resolution=0.002,
  z_min=-0.05, z_max=0.15)``: the opening in the scoop_tip frame, m.
- ``scoop_height_map(depth, K, T_tray_camera, T_tray_measure, opening) -> HeightMap``
- ``EmptyScoopReference.from_frames(depths, K, T_tray_camera, T_tray_measure, opening)``
- ``measure_volume(depth, K, T_tray_camera, reference) -> VolumeMeasurement``

Pure numpy; imports no rclpy.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from scoop_description.transforms import invert_transform
from scoop_perception import cell
from scoop_perception.errors import InvalidDepthError, InvalidInputError
from scoop_perception.tray_geometry import (
    GridSpec,
    HeightMap,
    check_depth,
    check_intrinsics,
    check_transform,
    fill_nearest,
    valid_depth_mask,
)


@dataclass(frozen=True)
class ScoopOpening:
    """The interior of the scoop's opening as a rectangle of the `scoop_tip` frame, m.

    ``z_min``/``z_max`` bound the heights kept (points far below are the terrain seen past
    the rim, far above would be the arm). ``min_observed_fraction`` is the least fraction
    of the opening's cells that valid depth must reach. Points within ``wall_band`` of the
    rectangle's edge are ignored: they are the walls' inner faces, which would otherwise
    lift the edge cells by a different amount with and without contents.
    """

    x_min: float = -0.10
    x_max: float = 0.0
    y_min: float = -cell.SCOOP_WIDTH / 2
    y_max: float = cell.SCOOP_WIDTH / 2
    resolution: float = 0.002
    z_min: float = -0.05
    z_max: float = 0.15
    min_observed_fraction: float = 0.5
    wall_band: float = 0.0015

    def __post_init__(self) -> None:
        if not self.z_min < self.z_max:
            raise InvalidInputError(f"z_min must be below z_max; got {self.z_min}, {self.z_max}")
        if not 0.0 <= self.wall_band < self.resolution:
            raise InvalidInputError(
                f"wall_band must lie in [0, resolution={self.resolution}); got {self.wall_band}"
            )
        if not 0.0 < self.min_observed_fraction <= 1.0:
            raise InvalidInputError(
                f"min_observed_fraction must lie in (0, 1]; got {self.min_observed_fraction}"
            )
        self.grid()

    def grid(self) -> GridSpec:
        """The opening's grid (validates the bounds)."""
        return GridSpec(self.x_min, self.x_max, self.y_min, self.y_max, self.resolution)

    @property
    def cell_area(self) -> float:
        """m^2 of one grid cell."""
        return self.resolution**2


def scoop_height_map(
    depth: np.ndarray,
    K: np.ndarray,
    T_tray_camera: np.ndarray,
    T_tray_measure: np.ndarray,
    opening: ScoopOpening,
) -> HeightMap:
    """Height map (z of the scoop_tip frame) over the opening from one depth image.

    Args:
        depth: (H, W) float m along the optical axis; 0/NaN = no data.
        K: (3, 3); T_tray_camera, T_tray_measure: (4, 4).

    Raises:
        InvalidDepthError: valid depth reaches fewer than ``min_observed_fraction`` of the cells.
    """
    depth = check_depth(depth)
    K = check_intrinsics(K)
    T_measure_camera = invert_transform(check_transform(T_tray_measure, "T_tray_measure")) @ check_transform(
        T_tray_camera
    )
    grid = opening.grid()
    ny, nx = grid.shape
    v, u = np.nonzero(valid_depth_mask(depth))
    d = depth[v, u].astype(np.float64)
    p_camera = np.column_stack([(u - K[0, 2]) / K[0, 0] * d, (v - K[1, 2]) / K[1, 1] * d, d])
    p = p_camera @ T_measure_camera[:3, :3].T + T_measure_camera[:3, 3]
    col = np.floor((p[:, 0] - grid.x_min) / grid.resolution).astype(np.int64)
    row = np.floor((p[:, 1] - grid.y_min) / grid.resolution).astype(np.int64)
    band = opening.wall_band
    keep = (
        (p[:, 0] >= grid.x_min + band)
        & (p[:, 0] <= grid.x_max - band)
        & (p[:, 1] >= grid.y_min + band)
        & (p[:, 1] <= grid.y_max - band)
        & (col < nx)
        & (row < ny)
        & (p[:, 2] >= opening.z_min)
        & (p[:, 2] <= opening.z_max)
    )
    flat = row[keep] * nx + col[keep]
    counts = np.bincount(flat, minlength=ny * nx).reshape(ny, nx)
    sums = np.bincount(flat, weights=p[keep, 2], minlength=ny * nx).reshape(ny, nx)
    observed = counts > 0
    fraction = float(observed.mean())
    if fraction < opening.min_observed_fraction:
        raise InvalidDepthError(
            f"valid depth covers {fraction:.0%} of the scoop opening's cells; at least "
            f"{opening.min_observed_fraction:.0%} are needed (is the scoop at the measuring pose, in view?)"
        )
    heights = np.where(observed, sums / np.maximum(counts, 1), 0.0)
    if not observed.all():
        heights = fill_nearest(heights, observed)
    return HeightMap(heights=heights, observed=observed, counts=counts, grid=grid)


@dataclass(frozen=True)
class EmptyScoopReference:
    """The empty scoop's height map at the measuring pose.

    Attributes:
        heights: HeightMap over ``opening`` (mean of ``frames`` captures).
        opening: the opening it covers.
        T_tray_measure: (4, 4) the measuring pose it was recorded at.
        frames: number of depth images averaged.
    """

    heights: HeightMap
    opening: ScoopOpening
    T_tray_measure: np.ndarray
    frames: int

    @property
    def valid_pixels(self) -> int:
        """Depth pixels of the opening in the reference (summed over frames)."""
        return int(self.heights.counts.sum())

    @classmethod
    def from_frames(
        cls,
        depths: Sequence[np.ndarray],
        K: np.ndarray,
        T_tray_camera: np.ndarray,
        T_tray_measure: np.ndarray,
        opening: ScoopOpening | None = None,
    ) -> EmptyScoopReference:
        """Average the height maps of one or more depth images of the empty scoop."""
        opening = opening or ScoopOpening()
        if len(depths) == 0:
            raise InvalidInputError("calibration needs at least one depth image")
        maps = [scoop_height_map(d, K, T_tray_camera, T_tray_measure, opening) for d in depths]
        counts = np.sum([m.counts for m in maps], axis=0)
        heights = np.mean([m.heights for m in maps], axis=0)
        observed = np.any([m.observed for m in maps], axis=0)
        return cls(
            heights=HeightMap(heights=heights, observed=observed, counts=counts, grid=opening.grid()),
            opening=opening,
            T_tray_measure=check_transform(T_tray_measure, "T_tray_measure").copy(),
            frames=len(depths),
        )


@dataclass(frozen=True)
class VolumeMeasurement:
    """Result of :func:`measure_volume`.

    Attributes:
        volume: m^3, integral of (height - empty height) over the opening, clipped at 0.
        signed_volume: m^3, the same before clipping (negative only from noise).
        valid_pixels: depth pixels inside the opening that were integrated.
        difference: (ny, nx) m, height above the empty scoop per cell.
    """

    volume: float
    signed_volume: float
    valid_pixels: int
    difference: np.ndarray


def measure_volume(
    depth: np.ndarray,
    K: np.ndarray,
    T_tray_camera: np.ndarray,
    reference: EmptyScoopReference,
) -> VolumeMeasurement:
    """Volume held by the scoop at the reference's measuring pose, m^3.

    Args:
        depth: (H, W) float m along the optical axis of the scoop at the measuring pose.
        K: (3, 3); T_tray_camera: (4, 4).
        reference: the empty scoop at the same pose.

    Raises:
        InvalidDepthError: too little valid depth inside the opening.
    """
    full = scoop_height_map(depth, K, T_tray_camera, reference.T_tray_measure, reference.opening)
    difference = full.heights - reference.heights.heights
    signed = float(difference.sum() * reference.opening.cell_area)
    return VolumeMeasurement(
        volume=max(signed, 0.0),
        signed_volume=signed,
        valid_pixels=int(full.counts.sum()),
        difference=difference,
    )
