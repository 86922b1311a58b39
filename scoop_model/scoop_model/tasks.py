"""Per-terrain tasks: what training and evaluation consume."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scoop_model.errors import ModelError

STIFFNESS_SOFT = 0
STIFFNESS_HARD = 1


@dataclass
class Task:
    """All scoops recorded on one terrain.

    patches: (N, C, H, W) float32, RGB in [0, 1] + depth relative to the start surface (m);
    depth: (N,) scoop depth (m); stiffness: (N,) uint8 0 soft / 1 hard;
    volume: (N,) scooped volume (m^3); materials: the terrain's materials.
    Optional per-scoop facts (our collection writes them; the published dataset lacks them):
    tray_xy: (N, 2) scoop start in the tray frame (m); tray_yaw: (N,) drag direction in the
    tray frame (rad; the file's yaw where it is given in the tray frame, as ours is);
    scoop_material: (N,) the material the scoop met (what the bowl held most of, else the
    exposed material at the start), None where unknown.
    """

    terrain_id: int
    composition: str
    materials: tuple[str, ...]
    patches: np.ndarray
    depth: np.ndarray
    stiffness: np.ndarray
    volume: np.ndarray
    tray_xy: np.ndarray | None = None
    tray_yaw: np.ndarray | None = None
    scoop_material: tuple[str | None, ...] | None = None

    def __post_init__(self) -> None:
        n = len(self.volume)
        if self.tray_xy is not None and np.shape(self.tray_xy) != (n, 2):
            raise ModelError(f"task {self.terrain_id}: tray_xy {np.shape(self.tray_xy)} must be ({n}, 2)")
        if self.tray_yaw is not None and np.shape(self.tray_yaw) != (n,):
            raise ModelError(f"task {self.terrain_id}: tray_yaw {np.shape(self.tray_yaw)} must be ({n},)")
        if self.scoop_material is not None and len(self.scoop_material) != n:
            raise ModelError(
                f"task {self.terrain_id}: scoop_material has {len(self.scoop_material)} entries, not {n}"
            )
        if (
            self.patches.ndim != 4
            or self.patches.shape[0] != n
            or len(self.depth) != n
            or len(self.stiffness) != n
        ):
            raise ModelError(
                f"task {self.terrain_id}: patches {self.patches.shape}, depth {len(self.depth)}, "
                f"stiffness {len(self.stiffness)} and volume {n} must describe the same N samples"
            )

    def __len__(self) -> int:
        return len(self.volume)

    def subset(self, index: np.ndarray) -> Task:
        """The samples at ``index`` (an int array), as a new task."""
        return Task(
            self.terrain_id,
            self.composition,
            self.materials,
            self.patches[index],
            self.depth[index],
            self.stiffness[index],
            self.volume[index],
            tray_xy=None if self.tray_xy is None else self.tray_xy[index],
            tray_yaw=None if self.tray_yaw is None else self.tray_yaw[index],
            scoop_material=None
            if self.scoop_material is None
            else tuple(self.scoop_material[i] for i in index),
        )

    @property
    def name(self) -> str:
        return f"{self.terrain_id}:{self.composition}[{'+'.join(self.materials)}]"


def concat(tasks: list[Task]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Stack tasks: patches (N, C, H, W), depth (N,), stiffness (N,), volume (N,)."""
    if not tasks:
        raise ModelError("no tasks to train on: the dataset or split is empty")
    return (
        np.concatenate([t.patches for t in tasks]),
        np.concatenate([t.depth for t in tasks]),
        np.concatenate([t.stiffness for t in tasks]),
        np.concatenate([t.volume for t in tasks]),
    )
