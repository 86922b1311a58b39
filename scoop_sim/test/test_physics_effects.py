"""The physical effects the paper is about, each averaged over a few seeds (hidden packing,
grain arrangement and the terrain's small-scale noise change with the seed)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from scoop_planner.scoop_motion import execute_action
from scoop_sim import bowl
from scoop_sim.materials import MATERIAL_NAMES, MATERIALS
from scoop_sim.sim import ScoopSim
from scoop_sim.soil_params import SOIL_PARAMS

pytestmark = pytest.mark.slow
SEEDS = (0, 1, 2)
FLAT = {"features": [], "base_height": 0.08}
RAMP = {  # rises along +x by 0.12 m over 0.24 m (~27 deg)
    "features": [{"kind": "slope", "x": 0.0, "y": 0.0, "height": 0.12, "width": 0.24, "angle": 0.0}],
    "base_height": 0.06,
}
MAX_HELD = bowl.LEVEL_CAPACITY + SOIL_PARAMS.heap_factor * bowl.W * bowl.L * min(
    bowl.W, bowl.L
) / 2 * math.tan(math.radians(50))


def scoops(sim, spec, yaw, depth, stiffness, x=0.0, y=0.0):
    """Results of the same action on the terrain of `spec` for each seed; the scoop is centred
    on (x, y) (it starts 3 cm before it along the yaw)."""
    out = []
    for s in SEEDS:
        sim.reset(s, spec)
        out.append(
            execute_action(sim, x - 0.03 * math.cos(yaw), y - 0.03 * math.sin(yaw), yaw, depth, stiffness)
        )
    return out


def mean_volume(results) -> float:
    return float(np.mean([r.volume for r in results]))


def test_sand_toward_a_slope_collects_more_than_away_from_it(sim):
    spec = {"composition": "single", "materials": ["Sand"], **RAMP}
    toward = mean_volume(scoops(sim, spec, 0.0, 0.05, "hard"))
    away = mean_volume(scoops(sim, spec, math.pi, 0.05, "hard"))
    assert toward > 1.5 * away


def test_gravel_toward_a_slope_jams_and_collects_less_than_along_it(sim):
    spec = {"composition": "single", "materials": ["Gravel"], **RAMP}
    toward = scoops(sim, spec, 0.0, 0.05, "hard")
    along = scoops(sim, spec, math.pi / 2, 0.05, "hard")
    assert mean_volume(toward) < 0.8 * mean_volume(along)
    assert np.mean([r.peak_force for r in toward]) > 1.5 * np.mean([r.peak_force for r in along])


@pytest.mark.parametrize("material", ["Gravel", "Slate"])
def test_soft_scoop_penetrates_less_and_collects_less_in_resistant_material(sim, material):
    spec = {"composition": "single", "materials": [material], **FLAT}
    soft = scoops(sim, spec, 0.0, 0.06, "soft")
    hard = scoops(sim, spec, 0.0, 0.06, "hard")
    assert np.mean([r.reached_depth for r in soft]) < np.mean([r.reached_depth for r in hard]) - 0.003
    assert mean_volume(soft) < mean_volume(hard)


def test_cardboard_sheet_yields_about_zero(sim):
    spec = {"composition": "single", "materials": ["Cardboard Sheet"], **FLAT}
    for yaw, stiffness in ((0.0, "hard"), (math.pi / 4, "soft")):
        for r in scoops(sim, spec, yaw, 0.08, stiffness):
            assert r.volume < 1e-6 and r.reached_depth < 0.01


def test_layers_give_other_outcomes_than_a_single_terrain_with_the_same_top(sim):
    single = {"composition": "single", "materials": ["Packing Peanuts"], **FLAT}
    layers = {"composition": "layers", "materials": ["Packing Peanuts", "Slate", "Sand"], "partition_angle": 0.0,
              "partition_offset": 0.2, "layer_thickness": 0.02, **FLAT}  # fmt: skip
    a = scoops(sim, single, 0.0, 0.06, "hard")
    b = scoops(sim, layers, 0.0, 0.06, "hard")
    sim.reset(SEEDS[0], layers)
    rgb_layers = sim.render()[0]
    sim.reset(SEEDS[0], single)
    rgb_single = sim.render()[0]
    assert np.abs(rgb_layers.astype(int) - rgb_single.astype(int))[:, : rgb_single.shape[1] // 2].mean() < 3.0
    # every layered scoop reaches the slate under the 2 cm top layer; most bring slate back (a
    # jammed blade leaves few whole slate grains in the bowl)
    assert all(r.reached_depth > 0.02 for r in b)
    assert sum("Slate" in r.materials for r in b) >= 2 and all(r.materials == ("Packing Peanuts",) for r in a)
    assert np.mean([r.peak_force for r in b]) > 10 * np.mean([r.peak_force for r in a])
    assert abs(mean_volume(a) - mean_volume(b)) > 10e-6


def test_deeper_scoops_collect_more_sand_up_to_the_capacity(sim):
    spec = {"composition": "single", "materials": ["Sand"], "features": [], "base_height": 0.13}  # deep bed
    vols = {d: [r.volume for r in scoops(sim, spec, 0.0, d, "hard")] for d in (0.03, 0.05, 0.08)}
    means = [float(np.mean(v)) for v in vols.values()]
    assert means[0] < 0.7 * means[1]
    assert means[2] >= 0.95 * means[1]
    for v in vols.values():
        assert max(v) <= MAX_HELD


def test_volumes_stay_within_the_scoops_capacity_on_random_terrains(sim):
    rng = np.random.default_rng(7)
    for s in range(3):
        sim.reset(s)
        for _ in range(2):
            r = execute_action(sim, rng.uniform(-0.2, 0.2), rng.uniform(-0.1, 0.1), rng.integers(8) * math.pi / 4,
                            rng.uniform(0.03, 0.08), int(rng.integers(2)))  # fmt: skip
            assert 0.0 <= r.volume <= MAX_HELD
            assert r.volume_at_lift <= bowl.VOLUME + MAX_HELD
            assert sum(r.material_volumes) == pytest.approx(r.volume)


def test_sand_pushed_onto_a_cardboard_sheet_stays_sand_and_the_sheet_stays_flat(sim):
    # scoops along the border of a Sand | Cardboard Sheet partition leave sand beside the cut,
    # some of it on the sheet; it must lie there as sand (it was the sheet, 1e5 Pa strong and
    # never sliding, that held a full scoop lifted out beside it with more than 80 N)
    spec = {"composition": "partition", "materials": ["Sand", "Cardboard Sheet"], "partition_angle": 0.0,
            "partition_offset": 0.0, **FLAT}  # fmt: skip
    sheet = MATERIAL_NAMES.index("Cardboard Sheet")
    for s in SEEDS:
        sim.reset(s, spec)
        t = sim.terrain
        level0 = float(t.height[t.upper_a == sheet].max())
        results = [execute_action(sim, -0.045, y, math.pi / 2, 0.05, "hard") for y in (-0.15, -0.1)]
        bare = t.upper_a == sheet
        covered = (t.lower == sheet) & ~bare
        level = np.concatenate([t.height[bare], t.interface[covered]])
        assert np.abs(level - level0).max() < 1e-9  # the sheet is neither raised nor dug
        assert (t.height[covered] > t.interface[covered] + 1e-4).sum() > 5  # sand lies on it
        assert np.all(t.upper_a[covered] == MATERIAL_NAMES.index("Sand"))
        assert all(r.volume > 20e-6 and "Cardboard Sheet" not in r.materials for r in results)
        # a full sand scoop stays clear of the arm driver's 80 N force limit (the sheet held it
        # with 83-93 N); the hidden packing field puts seed 2's sand scoop at 62 N
        assert results[0].peak_force < 75.0


def test_rock_stones_as_wide_as_the_scoop_are_caught_whole_now_and_then(sim):
    # 5-8 cm stones: a scoop catches whole stones (never a part) or pushes them aside; both
    # happen (22 of these 36 catch: a stone enters when its centre lies in the opening)
    rng = np.random.default_rng(3)
    vols = []
    for s in SEEDS:
        sim.reset(s, {"composition": "single", "materials": ["Rock"], **FLAT})
        for _ in range(12):
            r = execute_action(sim, rng.uniform(-0.2, 0.2), rng.uniform(-0.1, 0.1), rng.integers(8) * math.pi / 4,
                            rng.uniform(0.04, 0.08), int(rng.integers(2)))  # fmt: skip
            vols.append(r.volume)
    caught = [v for v in vols if v > 0.0]
    smallest_stone = math.pi / 6 * (0.8 * MATERIALS["Rock"].grain_size) ** 3 / 0.6  # bulk of one stone
    assert 2 <= len(caught) <= len(vols) * 3 // 4
    assert min(caught) >= min(smallest_stone, bowl.LEVEL_CAPACITY) - 1e-9


def test_interlocking_holds_a_blade_back_in_gravel_but_not_among_stones_as_wide_as_the_opening(sim):
    # fewer than two stones span the 8 cm opening, so no force chain forms across it: with
    # stone_interlock False the blade meets the stones one by one and a hard scoop digs deeper
    # into Rock than under a soil that also interlocks stones; gravel is interlocked either way
    interlocked, unlocked = (
        ScoopSim(width=160, height=120, seed=0, soil_params=replace(SOIL_PARAMS, stone_interlock=flag))
        for flag in (True, False)
    )
    try:
        for material, deeper in (("Rock", True), ("Gravel", False)):
            spec = {"composition": "single", "materials": [material], **FLAT}
            held = [r.reached_depth for r in scoops(interlocked, spec, 0.0, 0.07, "hard")]
            met = [r.reached_depth for r in scoops(unlocked, spec, 0.0, 0.07, "hard")]
            if deeper:
                assert np.mean(met) > np.mean(held) + 0.005
            else:
                assert met == held
    finally:
        interlocked.close()
        unlocked.close()
