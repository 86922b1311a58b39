"""Probe: what a mission's terrain gives each scoop setting, and a mission's actions replayed offline.

    python scoop_experiments/results/mission_terrain_probe.py [RESULT_JSON]

Scan (no argument needed): ``make mission``'s default terrain (gravel-cardboard, seed 2), starts
on a 6 x 5 grid over the tray at yaw 0, each of the six depth / stiffness settings of 3, 5 and 8
cm scooped from the fresh terrain (reset before every scoop) with ScoopSim's fast path and the
cell's force limit. Prints each start's volumes (cm^3, * = force-limited) and, per setting, how
many reach B and how many the force limit stopped.
Replay (RESULT_JSON, a mission's ``result.json`` under runs/): its actions in order on its terrain,
offline, next to what the graph measured.
"""

from __future__ import annotations

import itertools
import json
import math
import sys

import numpy as np

from scoop_experiments.terrains import DEFAULT_MISSION_TERRAIN, mission_terrain
from scoop_planner.scoop_motion import execute_action
from scoop_sim.sim import ScoopSim

SETTINGS = ((0.03, "soft"), (0.03, "hard"), (0.05, "soft"), (0.05, "hard"), (0.08, "soft"), (0.08, "hard"))
B_DEFAULT = 42.3e-6  # m^3, make mission's B on this terrain (README, "Running a mission")


def scan(seed: int = 2, b: float = B_DEFAULT) -> None:
    spec = mission_terrain(DEFAULT_MISSION_TERRAIN, seed)
    sim = ScoopSim(width=64, height=48, seed=seed, spec=spec)
    rows = []
    for x, y in itertools.product(np.arange(-0.2, 0.21, 0.08), np.arange(-0.11, 0.111, 0.055)):
        cells = []
        for depth, stiffness in SETTINGS:
            sim.reset(seed, spec)
            r = execute_action(sim, float(x), float(y), 0.0, depth, stiffness)
            cells.append((depth, stiffness, r.volume, r.force_limited))
        rows.append(cells)
        z = float(sim.surface_height(x, y))
        print(
            f"x {x:+.2f} y {y:+.3f} surface {z:.3f} m: "
            + " ".join(f"{round(d * 100)}{s[0]} {v * 1e6:5.1f}{'*' if fl else ' '}" for d, s, v, fl in cells)
        )
    print(f"B = {b * 1e6:.1f} cm^3; per setting over {len(rows)} starts:")
    for i, (depth, stiffness) in enumerate(SETTINGS):
        col = [r[i] for r in rows]
        print(
            f"  {depth * 100:.0f} cm {stiffness}: reach B {sum(c[2] >= b for c in col)}, "
            f"force-limited {sum(bool(c[3]) for c in col)}"
        )


def replay(path: str) -> None:
    result = json.load(open(path))
    t = result["terrain"]
    sim = ScoopSim(
        width=64,
        height=48,
        seed=int(t["seed"]),
        spec={"composition": t["composition"], "materials": t["materials"]},
    )
    for o in result["outcomes"]:
        r = execute_action(sim, o["x"], o["y"], o["yaw"], o["depth"], o["stiffness"])
        print(
            f"{o['attempt']:2d} x {o['x']:+.3f} y {o['y']:+.3f} yaw {math.degrees(o['yaw']):4.0f} d {o['depth']:.3f} "
            f"{'hard' if o['stiffness'] else 'soft'} predicted {o['predicted_mean'] * 1e6:6.1f} +- "
            f"{o['predicted_std'] * 1e6:5.1f} | graph {o['volume'] * 1e6:5.1f} cm^3 (code {o['error_code']}) | "
            f"offline {r.volume * 1e6:5.1f} cm^3{' force-limited' if r.force_limited else ''}"
        )


if __name__ == "__main__":
    if len(sys.argv) > 1:
        replay(sys.argv[1])
    else:
        scan()
