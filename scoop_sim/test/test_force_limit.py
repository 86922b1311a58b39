"""Offline scoops stop at the arm's force limit as the graph's do, and the tray-wide compaction
decides which scoops reach it.

- a deep stiff scoop in Slate (interlocking flakes) passes the arm driver's default limit (cell.yaml): ScoopSim aborts
  it there and pulls the tool straight up, out of the soil, as the arm driver does; without a
  limit the same scoop runs through (far above the limit);
- a scoop stopped at the edge of a cardboard sheet comes out when the arm lifts it: the
  sheet's apparent cohesion (its bending stiffness) resists cutting into it, not a blade that
  leaves it;
- the limit is checked when the simulator is made;
- the packing of two places 50 cm apart moves together from terrain to terrain (one tray-wide
  compaction), so the first scoops of a terrain tell how hard the rest of it is.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from scoop_description import CELL
from scoop_planner.scoop_motion import execute_action
from scoop_sim.errors import InvalidSpecError
from scoop_sim.sim import ScoopSim
from scoop_sim.soil_params import SOIL_PARAMS
from scoop_sim.terrain import Terrain, TerrainSpec

# Slate's flakes interlock against the blade (Rock's stones do not: fewer than two span the
# opening, and such a scoop stays under the limit, at 74 N)
SLATE = {"composition": "single", "materials": ["Slate"], "features": [], "base_height": 0.10}
DEEP_HARD = (0.0, 0.0, 0.0, 0.09, "hard")


@pytest.mark.slow
def test_a_scoop_past_the_force_limit_is_aborted_and_retracted(sim):
    assert sim.max_force == CELL.default_max_force
    sim.reset(0, SLATE)
    surface = float(sim.surface_height(0.0, 0.0))
    limited = execute_action(sim, *DEEP_HARD)
    print(f"limited: peak {limited.peak_force:.1f} N, depth {limited.reached_depth * 100:.1f} cm")
    assert limited.force_limited
    # the step that passed the limit is the last in the soil: the peak is the limit, not far above
    assert CELL.default_max_force < limited.peak_force < 1.3 * CELL.default_max_force
    # retracted straight up: the last executed tool pose is above the surface, near the abort's x
    last = limited.T_tray_tool[-1]
    assert last[2, 3] > surface
    sim.max_force = None
    try:
        sim.reset(0, SLATE)
        free = execute_action(sim, *DEEP_HARD)
    finally:
        sim.max_force = CELL.default_max_force
    print(f"no limit: peak {free.peak_force:.1f} N, depth {free.reached_depth * 100:.1f} cm")
    assert not free.force_limited
    assert free.peak_force > 1.3 * CELL.default_max_force
    assert free.reached_depth > limited.reached_depth


def test_a_scoop_stopped_at_a_cardboard_sheet_comes_out_when_lifted():
    """The default mission terrain (scoop_mission's gravel-cardboard, seed 2): its first scoop
    (8 cm, hard) stops at the sheet's edge on the force limit. The retraction must lift it out:
    under the soil before 2026-12-25 the sheet's cohesion held the lifted blade 4 mm below the
    surface (1.1 cm up), and in the graph the move to the measuring pose then stalled."""
    rises = {}
    for held in (False, True):  # True: the soil of the databases until 2026-12-25
        sim = ScoopSim(width=64, height=48, soil_params=replace(SOIL_PARAMS, sheet_holds_retreat=held))
        sim.reset(2, {"composition": "partition", "materials": ["Gravel", "Cardboard Sheet"]})
        r = execute_action(sim, -0.12, -0.11, np.radians(315.0), 0.08, "hard")
        assert r.force_limited
        z = r.T_tray_tool[:, 2, 3]
        lowest = int(np.argmin(z))
        tip = r.T_tray_tool[-1, :3, 3]
        rises[held] = (z[lowest:].max() - z[lowest], z[-1] - float(sim.surface_height(tip[0], tip[1])))
    print(f"rise after the abort, tip above the surface (m): {rises}")
    assert rises[False][1] > 0.01 and rises[False][0] > 0.025  # lifted out of the soil
    assert rises[True][1] < 0.0 and rises[True][0] < 0.015  # the old soil held it


def test_the_force_limit_is_checked():
    for bad in (0.0, -5.0, float("nan")):
        with pytest.raises(InvalidSpecError, match="max_force"):
            ScoopSim(width=64, height=48, max_force=bad)


def test_compaction_is_shared_across_the_tray():
    spec = TerrainSpec.from_dict({"composition": "single", "materials": ["Sand"], "features": []})
    terrain = Terrain(CELL.tray_size[:2], 0.005)
    a, b = [], []
    for seed in range(40):
        terrain.generate(spec, seed)
        ix0, ix1, iy = terrain.nx // 2 - 50, terrain.nx // 2 + 50, terrain.ny // 2
        a.append(np.log(terrain.packing[iy, ix0]))
        b.append(np.log(terrain.packing[iy, ix1]))
    r = float(np.corrcoef(a, b)[0, 1])
    print(f"log packing 50 cm apart, 40 terrains: correlation {r:.2f}, std {np.std(a):.2f}")
    assert r > 0.6
    assert 0.2 < float(np.std(a)) < 0.5
