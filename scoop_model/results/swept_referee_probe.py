"""Table II attempts of a model-free referee that ranks the recorded test scoops by Vol-Max's
swept volume, computed from each scoop's own patch (its depth channel: heights above the start
along the path), beside deepest-first. What a mean that knows the swept volume could reach.

    python scoop_model/results/swept_referee_probe.py runs/db/test
"""

from __future__ import annotations

import sys

import numpy as np

from scoop_model.dataset import load_tasks
from scoop_model.diagnose import TaskGP, deepest_first_score, trial
from scoop_model.evaluate import deployment_excluded
from scoop_perception.patches import PatchSpec

SPEC = PatchSpec()
PX_M = 0.125 / 64.0  # m per source px on the tray floor (PatchSpec: 64 px ~ 0.125 m)
BODY, OVERFLOW, WIDTH, DRAG = 0.045, 0.5, 0.08, 0.06  # vol_max.py's model


def swept_score(patch_height: np.ndarray, depth: float) -> float:
    """Vol-Max's score (m^3) of a scoop of ``depth`` from its (n, n) patch heights above the start."""
    n = patch_height.shape[0]
    along = (-SPEC.back_px + (np.arange(n) + 0.5) * SPEC.extent_px / n) * PX_M
    across = ((np.arange(n) + 0.5) * SPEC.width_px / n - SPEC.width_px / 2) * PX_M
    cell = (SPEC.extent_px / n * PX_M) * (SPEC.width_px / n * PX_M)
    inside = (
        (np.abs(across)[:, None] <= WIDTH / 2) & (along[None, :] >= 0.0) & (along[None, :] <= depth + DRAG)
    )
    cut = patch_height + np.minimum(depth, np.maximum(along, 0.0))[None, :]
    score = np.minimum(np.maximum(cut, 0.0), BODY) - OVERFLOW * np.maximum(cut - BODY, 0.0)
    total = float(np.sum(score[inside]) * cell)
    beyond = max(0.0, depth + DRAG - along[-1])  # the path past the patch: level at its last column
    last = patch_height[np.abs(across) <= WIDTH / 2, -1] + depth
    return total + beyond * WIDTH * float(
        np.mean(np.minimum(np.maximum(last, 0), BODY) - OVERFLOW * np.maximum(last - BODY, 0))
    )


def main(path: str) -> None:
    tasks = load_tasks(path, SPEC)
    rows = []
    for t in tasks:
        if deployment_excluded(t):
            continue
        n = len(t)
        swept = np.array([swept_score(t.patches[i, 3], float(t.depth[i])) for i in range(n)])
        score = swept + 1e-9 * np.asarray(
            t.stiffness, dtype=np.float64
        )  # hard first at a tie (Vol-Max: hard only)
        r = {}
        for name, s in (("deepest-first", deepest_first_score(t)), ("swept-first", score)):
            r[name] = trial(TaskGP(t, s, np.zeros((n, n)), 1.0, 1.0, adaptive=False), t)[0]
        rho = np.corrcoef(np.argsort(np.argsort(swept)), np.argsort(np.argsort(t.volume)))[0, 1]
        rows.append(
            (t.terrain_id, t.composition, "+".join(t.materials), r["deepest-first"], r["swept-first"], rho)
        )
        print(
            f"{t.terrain_id} {t.composition:9s} {'+'.join(t.materials):40s} deepest-first {r['deepest-first']:3d}  swept-first {r['swept-first']:3d}  rank corr(swept, volume) {rho:+.2f}",
            flush=True,
        )
    d = np.mean([r[3] for r in rows])
    s = np.mean([r[4] for r in rows])
    print(
        f"average over {len(rows)} terrains: deepest-first {d:.2f}, swept-first {s:.2f} attempts; median rank corr {np.median([r[5] for r in rows]):+.2f}"
    )


if __name__ == "__main__":
    main(sys.argv[1])
