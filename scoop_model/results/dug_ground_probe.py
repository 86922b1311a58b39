"""Probe: how often a database's scoops start on ground an earlier scoop dug, and what they give.

    python scoop_model/results/dug_ground_probe.py runs/db/offline runs/db/test

For each database and the deep hard scoops (depth >= 7 cm, stiff: what the closed loop's
policies choose), prints how many start within 3 cm of an earlier scoop's start on the same
terrain and their median volume against the terrain's median deep hard scoop, and the same
binned by the start's height above the tray floor (0.9 m minus the start's depth in the image
rendered before the scoop: the overhead camera). Reads only the tray_x / tray_y columns our
collection writes, with the depth images.
"""

from __future__ import annotations

import itertools
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from scoop_model.dataset import decode_depth

NEAR_M = 0.03
DEEP_M = 0.07
CAMERA_HEIGHT_M = 0.9  # cell.yaml T_tray_camera z (overhead, looking down)
HEIGHT_BINS = (0.0, 0.04, 0.06, 0.08, 0.10, 0.20)
COLUMNS = [
    "terrain_id", "sample_index", "tray_x", "tray_y", "scoop_depth", "stiffness", "scooped_volume",
    "depth_image", "depth_min", "depth_max", "pixel_x", "pixel_y",
]  # fmt: skip


def start_height(row: dict, i: int) -> float:
    """m above the tray floor of scoop i's start, from the depth image before it."""
    dep = decode_depth(row["depth_image"][i]["bytes"], row["depth_min"][i], row["depth_max"][i])
    u, v = round(float(row["pixel_x"][i])), round(float(row["pixel_y"][i]))
    win = dep[max(0, v - 2) : v + 3, max(0, u - 2) : u + 3]
    win = win[win > 0]
    return CAMERA_HEIGHT_M - float(np.median(win)) if win.size else float("nan")


def probe(db: Path) -> None:
    near, far, heights, rel = [], [], [], []
    for path in sorted(db.glob("terrain_*.parquet")):
        t = pq.read_table(path, columns=COLUMNS).to_pydict()
        order = np.argsort(t["sample_index"], kind="stable")
        xy = np.column_stack([t["tray_x"], t["tray_y"]])[order]
        depth = np.asarray(t["scoop_depth"])[order]
        hard = np.asarray(t["stiffness"])[order] == 1
        vol = np.asarray(t["scooped_volume"])[order]
        deep = (depth >= DEEP_M) & hard
        med = float(np.median(vol[deep])) if deep.any() else 0.0
        if med <= 0.0:
            continue
        for k in np.flatnonzero(deep):
            ratio = vol[k] / med
            if k and np.min(np.hypot(*(xy[:k] - xy[k]).T)) < NEAR_M:
                near.append(ratio)
            else:
                far.append(ratio)
            heights.append(start_height(t, int(order[k])))
            rel.append(ratio)
    n = len(near) + len(far)
    print(
        f"{db}: {n} deep hard scoops; {len(near)} ({100 * len(near) / max(n, 1):.0f} %) start within "
        f"{100 * NEAR_M:.0f} cm of an earlier start, median volume / terrain median {np.median(near):.2f} "
        f"(the others {np.median(far):.2f})"
    )
    h, r = np.asarray(heights), np.asarray(rel)
    for lo, hi in itertools.pairwise(HEIGHT_BINS):
        m = (h >= lo) & (h < hi)
        if m.any():
            print(
                f"  start {lo:.2f}-{hi:.2f} m above the floor: {m.sum():4d} scoops, median volume / terrain median {np.median(r[m]):.2f}"
            )


if __name__ == "__main__":
    for arg in sys.argv[1:] or ["runs/db/offline", "runs/db/test"]:
        probe(Path(arg))
