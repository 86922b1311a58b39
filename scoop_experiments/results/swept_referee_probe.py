"""Table II attempts of a model-free referee that ranks the recorded test scoops by Vol-Max's
swept volume, computed from each scoop's own patch (its depth channel: heights above the start
along the path), beside deepest-first. What a mean that knows the swept volume could reach.
The swept-volume model is Vol-Max's own (scoop_planner.vol_max.SweptVolumeModel); the patch
geometry is scoop_perception's PatchSpec at its reference camera.

    python scoop_experiments/results/swept_referee_probe.py runs/db/test
"""

from __future__ import annotations

import sys

import numpy as np

from scoop_model.dataset import load_tasks
from scoop_model.diagnose import TaskGP, deepest_first_score, trial
from scoop_model.evaluate import deployment_excluded
from scoop_perception.patches import REFERENCE_DISTANCE_M, REFERENCE_FX_PX, PatchSpec
from scoop_planner.vol_max import SweptVolumeModel

SPEC = PatchSpec()
VOL_MAX = SweptVolumeModel()
PX_M = REFERENCE_DISTANCE_M / REFERENCE_FX_PX  # m per source px on the tray floor


def _taken(cut: np.ndarray) -> np.ndarray:
    """Vol-Max's integrand (m) for cuts ``cut`` (m) below the surface: the share inside the body
    minus the overflow weight times what lies above it."""
    body = VOL_MAX.body_height
    return np.minimum(np.maximum(cut, 0.0), body) - VOL_MAX.overflow_weight * np.maximum(cut - body, 0.0)


def swept_score(patch_height: np.ndarray, depth: float) -> float:
    """Vol-Max's score (m^3) of a scoop of ``depth`` (m) from its (n, n) patch heights above the
    start (m); past the patch's far edge the path is taken as level at its last column."""
    n = patch_height.shape[0]
    along = (-SPEC.back_px + (np.arange(n) + 0.5) * SPEC.extent_px / n) * PX_M
    across = ((np.arange(n) + 0.5) * SPEC.width_px / n - SPEC.width_px / 2) * PX_M
    cell = (SPEC.extent_px / n * PX_M) * (SPEC.width_px / n * PX_M)
    run = depth / VOL_MAX.slope() + VOL_MAX.drag_length
    blade = np.abs(across) <= VOL_MAX.width / 2
    on_path = (along >= 0.0) & (along <= run)
    cut = patch_height + np.minimum(depth, np.maximum(along, 0.0) * VOL_MAX.slope())[None, :]
    inside = float(np.sum(_taken(cut[np.ix_(blade, on_path)])) * cell)
    beyond = max(0.0, run - along[-1])
    return inside + beyond * VOL_MAX.width * float(np.mean(_taken(patch_height[blade, -1] + depth)))


def main(path: str) -> None:
    rows = []
    for t in load_tasks(path, SPEC):
        if deployment_excluded(t):
            continue
        n = len(t)
        swept = np.array([swept_score(t.patches[i, 3], float(t.depth[i])) for i in range(n)])
        hard_first = swept + 1e-9 * np.asarray(t.stiffness, dtype=np.float64)  # Vol-Max scores hard only
        attempts = {
            name: trial(TaskGP(t, score, np.zeros((n, n)), 1.0, 1.0, adaptive=False), t)[0]
            for name, score in (("deepest-first", deepest_first_score(t)), ("swept-first", hard_first))
        }
        rho = float(np.corrcoef(np.argsort(np.argsort(swept)), np.argsort(np.argsort(t.volume)))[0, 1])
        rows.append((attempts["deepest-first"], attempts["swept-first"], rho))
        print(
            f"{t.terrain_id} {t.composition:9s} {'+'.join(t.materials):40s} "
            f"deepest-first {attempts['deepest-first']:3d}  swept-first {attempts['swept-first']:3d}  "
            f"rank corr(swept, volume) {rho:+.2f}",
            flush=True,
        )
    deepest, swept_first, rho = (np.array(c) for c in zip(*rows, strict=True))
    print(
        f"average over {len(rows)} terrains: deepest-first {deepest.mean():.2f}, swept-first "
        f"{swept_first.mean():.2f} attempts (worse on {int(np.sum(swept_first > deepest))}, better on "
        f"{int(np.sum(swept_first < deepest))}); median rank corr {np.median(rho):+.2f}"
    )


if __name__ == "__main__":
    main(sys.argv[1])
