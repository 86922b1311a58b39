"""What the planner believes, as arrays an operator's tools can draw (no messages, no rclpy).

- :func:`posterior_maps`: the posterior over the grid's (x, y) cells: in each cell the best
  action's acquisition (UCB for codega-ucb) and that action's mean and std, as (Y, X) maps;
- :func:`colour_map`: a scalar map as rgb8 pixels (a perceptually ordered dark-blue -> green
  -> yellow ramp), NaN cells dark grey, each cell ``cell_px`` pixels square;
- :func:`top_candidates`: the best-ranked actions with distinct scoop paths;
- :func:`scoop_arrow`: where a scoop's blade goes over the terrain (start -> end of the drag).

Map layout (row, column) = (y index from +y down to -y, x index from -x to +x): the tray seen
from above, x to the right and y up, one cell per grid (x, y) position. Units: m^3 (mean,
std, UCB of a volume), m (positions).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from scoop_planner.action_grid import ActionGrid, penetration_run
from scoop_planner.decision import Ranking
from scoop_planner.scoop_path import DRAG_LENGTH

# Anchors of the colour ramp (value in [0, 1] -> rgb), interpolated linearly between them.
_RAMP_AT = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
_RAMP_RGB = np.array([[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]], dtype=float)
NO_DATA_RGB = (40, 40, 40)  # cells without an eligible action


@dataclass(frozen=True)
class PosteriorMaps:
    """(Y, X) float32 maps over the grid's positions; NaN where no action is eligible.

    Attributes:
        acquisition: the best acquisition value among the cell's actions (UCB, m^3).
        mean, std: the posterior of that best action, m^3.
        x, y: (X,) and (Y,) cell centres in the tray frame, m (y in row order: descending).
    """

    acquisition: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    x: np.ndarray
    y: np.ndarray


def cell_indices(grid: ActionGrid) -> tuple[np.ndarray, np.ndarray]:
    """(N,) column (x index) and row (y index, +y first) of every action of the grid."""
    spec = grid.spec
    ix = np.rint((grid.x - spec.center[0]) / spec.x_step + (spec.x_count - 1) / 2).astype(int)
    iy = np.rint((grid.y - spec.center[1]) / spec.y_step + (spec.y_count - 1) / 2).astype(int)
    return np.clip(ix, 0, spec.x_count - 1), spec.y_count - 1 - np.clip(iy, 0, spec.y_count - 1)


def posterior_maps(grid: ActionGrid, ranking: Ranking) -> PosteriorMaps:
    """The ranking's posterior reduced to one value per (x, y) cell (see :class:`PosteriorMaps`)."""
    spec = grid.spec
    col, row = cell_indices(grid)
    acq = np.asarray(ranking.acquisition, dtype=np.float64)
    flat = row * spec.x_count + col
    cells = spec.x_count * spec.y_count
    best = np.full(cells, -1, dtype=np.int64)
    best_value = np.full(cells, -np.inf)
    finite = np.flatnonzero(np.isfinite(acq))
    # the action with the largest acquisition of each cell: sort by value, the last write wins
    order = finite[np.argsort(acq[finite], kind="stable")]
    best[flat[order]] = order
    best_value[flat[order]] = acq[order]
    has = best >= 0

    def layer(values: np.ndarray) -> np.ndarray:
        out = np.full(cells, np.nan, dtype=np.float32)
        out[has] = np.asarray(values, dtype=np.float64)[best[has]]
        return out.reshape(spec.y_count, spec.x_count)

    xs = spec.center[0] + (np.arange(spec.x_count) - (spec.x_count - 1) / 2) * spec.x_step
    ys = spec.center[1] + ((spec.y_count - 1) / 2 - np.arange(spec.y_count)) * spec.y_step
    return PosteriorMaps(layer(acq), layer(ranking.mean), layer(ranking.std), xs, ys)


def ramp(values: np.ndarray) -> np.ndarray:
    """Values in [0, 1] (any shape) -> uint8 rgb (shape + (3,)) on the colour ramp; NaN -> NO_DATA_RGB."""
    v = np.asarray(values, dtype=np.float64)
    out = np.empty((*v.shape, 3), dtype=np.uint8)
    ok = np.isfinite(v)
    clipped = np.clip(v[ok], 0.0, 1.0)
    for c in range(3):
        out[..., c][ok] = np.rint(np.interp(clipped, _RAMP_AT, _RAMP_RGB[:, c])).astype(np.uint8)
    out[~ok] = NO_DATA_RGB
    return out


def normalise(values: np.ndarray, lo: float | None = None, hi: float | None = None) -> np.ndarray:
    """``values`` scaled to [0, 1] between ``lo`` and ``hi`` (default: their finite min and max;
    a constant map is 0.5)."""
    v = np.asarray(values, dtype=np.float64)
    finite = v[np.isfinite(v)]
    if finite.size == 0:
        return np.full(v.shape, np.nan)
    lo = float(finite.min()) if lo is None else lo
    hi = float(finite.max()) if hi is None else hi
    if not hi > lo:
        return np.where(np.isfinite(v), 0.5, np.nan)
    return (v - lo) / (hi - lo)


def colour_map(values: np.ndarray, cell_px: int = 1) -> np.ndarray:
    """A (Y, X) map as (Y * cell_px, X * cell_px, 3) uint8 rgb, scaled between its own min and max."""
    if cell_px < 1:
        raise ValueError(f"cell_px must be >= 1, got {cell_px}")
    rgb = ramp(normalise(values))
    return np.repeat(np.repeat(rgb, cell_px, axis=0), cell_px, axis=1)


def top_candidates(grid: ActionGrid, ranking: Ranking, k: int) -> list[int]:
    """Grid indices of the ``k`` best-ranked actions whose scoop paths (x, y, yaw, depth) differ."""
    out: list[int] = []
    seen: set[tuple[float, float, float, float]] = set()
    for index in ranking.order:
        if len(out) >= k:
            break
        x, y, yaw, depth, _stiffness = grid.action(int(index))
        key = (x, y, yaw, depth)
        if key not in seen:
            seen.add(key)
            out.append(int(index))
    return out


def scoop_arrow(
    x: float, y: float, yaw: float, depth: float, surface_z: float
) -> tuple[np.ndarray, np.ndarray]:
    """Start and end (3,) in the tray frame (m) of a scoop's sweep over the surface: from the start
    along the yaw for the penetration run (the depth, at the paper's 135 deg attack) plus the drag."""
    length = penetration_run(depth) + DRAG_LENGTH
    start = np.array([x, y, surface_z if math.isfinite(surface_z) else 0.0])
    end = start + length * np.array([math.cos(yaw), math.sin(yaw), 0.0])
    return start, end
