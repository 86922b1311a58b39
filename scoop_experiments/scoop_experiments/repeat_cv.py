"""How much of a material's outcome is repeat noise: one action repeated on terrains that differ
only in what the camera cannot see.

For every scoopable material: a flat Single terrain (no topography features, fill 8 cm), the
same actions at the tray centre, repeated over ``--seeds`` terrain seeds. Two columns:

- ``terrain``: the terrain seed varies (grain layout, hidden fields and the small surface noise);
- ``hidden``: the terrain seed is fixed and only the hidden fields (packing, jamming, heaping,
  inflow, layer depth) are redrawn: the part of an outcome no image can tell.

Each figure is the coefficient of variation (std / mean) of the held volume, averaged over the
actions; ``mean`` is the mean volume in cm^3. Two checks run the first action on the same
terrain (same seed) again: on a fresh copy (``repeat``), and after a scoop 35 cm away
(``elsewhere``); each reports whether the volume is bit-identical to the first run's.

    python -m scoop_experiments.repeat_cv                 # 10 seeds, all materials
    python -m scoop_experiments.repeat_cv --seeds 5 --materials Rock Sand --json out.json
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np
from tqdm import tqdm

from scoop_planner.scoop_motion import execute_action
from scoop_sim.materials import MATERIAL_NAMES, MATERIALS
from scoop_sim.sim import ScoopSim

FAR = (-0.3, -0.2, 0.0, 0.06, "hard")  # m from the tray centre: 36 cm from the actions
ACTIONS = ((0.0, 0.0, 0.0, 0.05, "hard"), (0.0, 0.0, 0.0, 0.08, "hard"), (0.0, 0.0, 0.0, 0.06, "soft"))


def _spec(name: str) -> dict:
    return {"composition": "single", "materials": [name], "features": [], "base_height": 0.08}


def _cv(v: np.ndarray) -> float:
    m = float(np.mean(v))
    return float(np.std(v) / m) if m > 1e-9 else float("nan")


def measure(sim: ScoopSim, name: str, seeds: int) -> dict:
    """CVs of one material over `seeds` terrain seeds and over `seeds` hidden-field seeds."""
    by_terrain = np.zeros((len(ACTIONS), seeds))
    by_hidden = np.full((len(ACTIONS), seeds), np.nan)
    hidden = hasattr(sim.terrain, "draw_hidden")
    for j, action in enumerate(ACTIONS):
        for s in range(seeds):
            sim.reset(s, _spec(name))
            by_terrain[j, s] = execute_action(sim, *action).volume
            if hidden:
                sim.reset(0, _spec(name))
                sim.terrain.draw_hidden(1000 + s)
                by_hidden[j, s] = execute_action(sim, *action).volume
    sim.reset(0, _spec(name))
    a = execute_action(sim, *ACTIONS[0]).volume
    sim.reset(0, _spec(name))
    b = execute_action(sim, *ACTIONS[0]).volume
    sim.reset(0, _spec(name))
    execute_action(sim, *FAR)
    c = execute_action(sim, *ACTIONS[0]).volume
    return {
        "material": name,
        "mean_cm3": float(by_terrain.mean() * 1e6),
        "cv_terrain": float(np.nanmean([_cv(r) for r in by_terrain])),
        "cv_hidden": float(np.nanmean([_cv(r) for r in by_hidden])) if hidden else None,
        "repeat_identical": bool(a == b),
        "elsewhere_identical": bool(a == c),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m scoop_experiments.repeat_cv", description=__doc__.split("\n\n")[0]
    )
    ap.add_argument("--seeds", type=int, default=10, help="seeds per material and column (>= 2)")
    ap.add_argument("--materials", nargs="*", default=None, help="materials (default: every scoopable one)")
    ap.add_argument("--json", default=None, help="also write the rows to this JSON file")
    args = ap.parse_args(argv)
    if args.seeds < 2:
        ap.error("--seeds must be at least 2")
    names = args.materials or [n for n in MATERIAL_NAMES if MATERIALS[n].scoopable]
    for n in names:
        if n not in MATERIALS:
            ap.error(f"unknown material {n!r}; valid: {', '.join(MATERIAL_NAMES)}")
    sim = ScoopSim(width=64, height=48)
    rows = [measure(sim, n, args.seeds) for n in tqdm(names, desc="materials", file=sys.stderr)]
    print(
        f"{'material':20s} {'mean cm^3':>10s} {'CV terrain':>11s} {'CV hidden':>10s} {'repeat':>7s} {'elsewhere':>10s}"
    )
    for r in rows:
        hid = "-" if r["cv_hidden"] is None else f"{r['cv_hidden']:.2f}"
        same = "same" if r["repeat_identical"] else "DIFF"
        far = "same" if r["elsewhere_identical"] else "DIFF"
        print(
            f"{r['material']:20s} {r['mean_cm3']:10.1f} {r['cv_terrain']:11.2f} {hid:>10s} {same:>7s} {far:>10s}"
        )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=2)
    sim.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
