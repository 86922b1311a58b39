"""The deployment action grid of the paper, in the tray frame.

Grid (RSS 2023, Sec. VI-C): 15 x positions 3 cm apart, 12 y positions 2 cm apart, 8 yaws
45 deg apart, 4 penetration depths in [0.03, 0.08] m and 2 stiffnesses: 11,520 actions.
Only the 1,440 distinct scoop starts (x, y, yaw) need an image patch; every action refers
to its start through ``patch_index`` (the ``patch_index`` of ScoreActions).

Action order: start-major, then depth, then stiffness, i.e.
``action = (start * n_depths + depth_index) * n_stiffnesses + stiffness_index`` with
``start = (ix * n_y + iy) * n_yaws + iyaw``. All quantities are SI (m, rad).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from scoop_description import CELL
from scoop_planner.errors import PlannerError
from scoop_planner.scoop_path import ATTACK_ANGLE, DRAG_LENGTH  # the paper's fixed scoop motion

STIFFNESS_SOFT = 0
STIFFNESS_HARD = 1
STIFFNESS_NAMES = {STIFFNESS_SOFT: "soft", STIFFNESS_HARD: "hard"}
DEPTH_RANGE = (0.03, 0.08)  # m, the paper's penetration depths
SCOOP_WIDTH = CELL.scoop_width  # m, blade width (cell.yaml scoop.width)


def penetration_run(depth: float, attack_angle: float = ATTACK_ANGLE) -> float:
    """Horizontal distance (m) the blade tip travels while penetrating to ``depth`` (m).

    The attack angle is measured from the drag direction to the blade, so the tip goes down
    along a line at ``pi - attack_angle`` below the horizontal (45 deg for 135 deg).
    """
    descent = math.pi - attack_angle
    if not 0.0 < descent < math.pi / 2:
        raise PlannerError(f"attack angle {math.degrees(attack_angle):.1f} deg: valid range is (90, 180) deg")
    return depth / math.tan(descent)


@dataclass(frozen=True)
class GridSpec:
    """Parameters of a regular action grid (defaults: the paper's deployment grid)."""

    x_count: int = 15
    x_step: float = 0.03  # m
    y_count: int = 12
    y_step: float = 0.02  # m
    center: tuple[float, float] = (0.0, 0.0)  # m, grid centre in the tray frame
    yaw_count: int = 8  # yaws k * 2 pi / yaw_count, k = 0 .. yaw_count - 1
    depths: tuple[float, ...] = (0.03, 0.03 + 0.05 / 3, 0.03 + 0.10 / 3, 0.08)  # m
    stiffnesses: tuple[int, ...] = (STIFFNESS_SOFT, STIFFNESS_HARD)

    def validate(self) -> None:
        """Raise PlannerError naming the first invalid field and its valid range."""
        for name in ("x_count", "y_count", "yaw_count"):
            if int(getattr(self, name)) < 1:
                raise PlannerError(f"grid {name} = {getattr(self, name)}: must be a positive integer")
        for name in ("x_step", "y_step"):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value > 0.0):
                raise PlannerError(f"grid {name} = {value}: must be a positive finite length in m")
        if len(self.center) != 2 or not all(math.isfinite(c) for c in self.center):
            raise PlannerError(f"grid center {self.center}: must be two finite coordinates (x, y) in m")
        if not self.depths:
            raise PlannerError("grid depths is empty: give at least one depth in [0.03, 0.08] m")
        lo, hi = DEPTH_RANGE
        for d in self.depths:
            if not (math.isfinite(d) and lo - 1e-12 <= d <= hi + 1e-12):
                raise PlannerError(f"grid depth {d} m: valid depths lie in [{lo}, {hi}] m")
        if not self.stiffnesses or len(set(self.stiffnesses)) != len(self.stiffnesses):
            raise PlannerError(
                f"grid stiffnesses {self.stiffnesses}: give distinct values from {{0 soft, 1 hard}}"
            )
        for s in self.stiffnesses:
            if s not in STIFFNESS_NAMES:
                raise PlannerError(f"grid stiffness {s}: valid values are 0 (soft) and 1 (hard)")


@dataclass(frozen=True)
class TrayBounds:
    """The region scoops may sweep: the tray interior, shrunk by a margin from the walls."""

    length: float = 0.9  # m, along tray x
    width: float = 0.6  # m, along tray y
    margin: float = 0.02  # m, clearance kept from the inner walls

    def half_extents(self) -> tuple[float, float]:
        """Half length and half width (m) of the allowed region."""
        hx, hy = self.length / 2 - self.margin, self.width / 2 - self.margin
        if hx <= 0 or hy <= 0:
            raise PlannerError(
                f"tray margin {self.margin} m leaves no room in a {self.length} x {self.width} m tray"
            )
        return hx, hy


@dataclass(frozen=True)
class ActionGrid:
    """A set of scoop actions with the distinct starts they share.

    Attributes (N actions, P distinct starts):
        start_x, start_y, start_yaw: (P,) float64, m / rad, distinct scoop starts.
        patch_index: (N,) uint32, index of each action's start in ``start_*``.
        depth: (N,) float64, m.  stiffness: (N,) uint8, STIFFNESS_*.
    """

    start_x: np.ndarray
    start_y: np.ndarray
    start_yaw: np.ndarray
    patch_index: np.ndarray
    depth: np.ndarray
    stiffness: np.ndarray
    spec: GridSpec = field(default_factory=GridSpec)

    def __len__(self) -> int:
        return int(self.patch_index.shape[0])

    @property
    def n_starts(self) -> int:
        """Number P of distinct (x, y, yaw) starts."""
        return int(self.start_x.shape[0])

    @property
    def x(self) -> np.ndarray:
        """(N,) float64, m, start x of every action."""
        return self.start_x[self.patch_index]

    @property
    def y(self) -> np.ndarray:
        """(N,) float64, m, start y of every action."""
        return self.start_y[self.patch_index]

    @property
    def yaw(self) -> np.ndarray:
        """(N,) float64, rad, yaw of every action."""
        return self.start_yaw[self.patch_index]

    def action(self, index: int) -> tuple[float, float, float, float, int]:
        """Action ``index`` as (x, y, yaw, depth, stiffness)."""
        if not 0 <= index < len(self):
            raise PlannerError(f"action index {index}: valid indices are 0 .. {len(self) - 1}")
        p = int(self.patch_index[index])
        return (
            float(self.start_x[p]),
            float(self.start_y[p]),
            float(self.start_yaw[p]),
            float(self.depth[index]),
            int(self.stiffness[index]),
        )

    def select_starts(self, keep: np.ndarray) -> ActionGrid:
        """The grid restricted to the starts where ``keep`` (P,) bool is true; patch_index re-numbered."""
        keep = np.asarray(keep, dtype=bool)
        if keep.shape != (self.n_starts,):
            raise PlannerError(f"start mask of shape {keep.shape}: expected ({self.n_starts},)")
        new_number = np.cumsum(keep) - 1
        action_kept = keep[self.patch_index]
        return ActionGrid(
            start_x=self.start_x[keep],
            start_y=self.start_y[keep],
            start_yaw=self.start_yaw[keep],
            patch_index=new_number[self.patch_index[action_kept]].astype(np.uint32),
            depth=self.depth[action_kept],
            stiffness=self.stiffness[action_kept],
            spec=self.spec,
        )


def build_grid(spec: GridSpec | None = None) -> ActionGrid:
    """The full regular grid of ``spec`` (default: the paper's 11,520 actions), centred on ``spec.center``."""
    spec = spec or GridSpec()
    spec.validate()
    xs = spec.center[0] + (np.arange(spec.x_count) - (spec.x_count - 1) / 2) * spec.x_step
    ys = spec.center[1] + (np.arange(spec.y_count) - (spec.y_count - 1) / 2) * spec.y_step
    yaws = np.arange(spec.yaw_count) * (2 * math.pi / spec.yaw_count)
    gx, gy, gyaw = np.meshgrid(xs, ys, yaws, indexing="ij")
    n_starts = gx.size
    n_d, n_s = len(spec.depths), len(spec.stiffnesses)
    patch_index = np.repeat(np.arange(n_starts, dtype=np.uint32), n_d * n_s)
    depth = np.tile(np.repeat(np.asarray(spec.depths, dtype=np.float64), n_s), n_starts)
    stiffness = np.tile(np.asarray(spec.stiffnesses, dtype=np.uint8), n_starts * n_d)
    return ActionGrid(
        start_x=gx.ravel().astype(np.float64),
        start_y=gy.ravel().astype(np.float64),
        start_yaw=gyaw.ravel().astype(np.float64),
        patch_index=patch_index,
        depth=depth,
        stiffness=stiffness,
        spec=spec,
    )


def footprint_inside(
    x: np.ndarray,
    y: np.ndarray,
    yaw: np.ndarray,
    bounds: TrayBounds,
    length: float,
    half_width: float = SCOOP_WIDTH / 2,
) -> np.ndarray:
    """Whether each scoop footprint lies inside the allowed tray region.

    The footprint is the rectangle the blade sweeps: from the start (x, y), ``length`` m
    along yaw, ``half_width`` m to either side. Arrays are (P,); returns (P,) bool.
    """
    hx, hy = bounds.half_extents()
    c, s = np.cos(yaw), np.sin(yaw)
    inside = np.ones(np.shape(x), dtype=bool)
    for along in (0.0, length):
        for side in (-half_width, half_width):
            cx = x + along * c - side * s
            cy = y + along * s + side * c
            inside &= (np.abs(cx) <= hx + 1e-9) & (np.abs(cy) <= hy + 1e-9)
    return inside


def deployment_grid(
    spec: GridSpec | None = None,
    bounds: TrayBounds | None = None,
    drag_length: float = DRAG_LENGTH,
    attack_angle: float = ATTACK_ANGLE,
    half_width: float = SCOOP_WIDTH / 2,
) -> ActionGrid:
    """The grid of ``spec`` without the starts whose deepest scoop would leave the tray region.

    A start is kept when the footprint of its longest sweep (penetration run at the
    largest depth plus the drag) stays ``bounds.margin`` inside the tray walls.
    """
    grid = build_grid(spec)
    bounds = bounds or TrayBounds()
    length = penetration_run(max(grid.spec.depths), attack_angle) + drag_length
    keep = footprint_inside(grid.start_x, grid.start_y, grid.start_yaw, bounds, length, half_width)
    if not keep.any():
        raise PlannerError(
            f"no start of the grid keeps its {length:.3f} m sweep {bounds.margin} m inside the "
            f"{bounds.length} x {bounds.width} m tray: move grid.center or shrink the grid"
        )
    return grid.select_starts(keep)
