"""The material table and the terrain generator."""

from __future__ import annotations

import math

import numpy as np
import pytest

from scoop_sim.errors import InvalidSpecError, UnknownCompositionError, UnknownMaterialError
from scoop_sim.materials import (
    MATERIAL_NAMES,
    MATERIALS,
    NOVEL_MATERIALS,
    TRAINING_MATERIALS,
    material,
    material_index,
)
from scoop_sim.terrain import COMPOSITIONS, MAX_ELEVATION, Terrain, TerrainSpec, random_spec


def test_the_papers_twelve_materials():
    assert set(TRAINING_MATERIALS) == {
        "Sand", "Pebbles", "Slate", "Gravel", "Paper Balls", "Corn", "Shredded Cardboard", "Mulch"
    }  # fmt: skip
    assert set(NOVEL_MATERIALS) == {"Rock", "Packing Peanuts", "Cardboard Sheet", "Bedding"}
    assert set(MATERIALS) == set(MATERIAL_NAMES) and len(MATERIAL_NAMES) == 12
    assert not material("Cardboard Sheet").scoopable
    # novel materials do not behave as they look: white peanuts are almost weightless
    assert material("Packing Peanuts").bulk_density < 0.05 * material("Sand").bulk_density


def test_unknown_material_lists_the_valid_ones():
    with pytest.raises(UnknownMaterialError, match="valid materials: Sand, Pebbles"):
        material("Lava")
    with pytest.raises(UnknownMaterialError):
        TerrainSpec("single", ("Lava",))


def test_spec_validation():
    with pytest.raises(UnknownCompositionError, match="single, mixture, partition, layers"):
        TerrainSpec("stripes", ("Sand",))
    with pytest.raises(InvalidSpecError, match="needs 2"):
        TerrainSpec("partition", ("Sand",))
    with pytest.raises(InvalidSpecError, match="Cardboard Sheet"):
        TerrainSpec("mixture", ("Sand", "Cardboard Sheet"))
    with pytest.raises(InvalidSpecError, match="unknown terrain spec keys"):
        TerrainSpec.from_dict({"composition": "single", "materials": ["Sand"], "colour": "red"})
    spec = TerrainSpec.from_dict({"composition": "Layers", "materials": ["Corn", "Slate", "Sand"]})
    assert TerrainSpec.from_dict(spec.to_dict()) == spec


def test_random_spec_draws_distinct_materials_from_the_pool():
    rng = np.random.default_rng(3)
    for comp in COMPOSITIONS:
        spec = random_spec(rng, comp, pool=NOVEL_MATERIALS)
        assert spec.composition == comp and len(set(spec.materials)) == len(spec.materials)
        assert set(spec.materials) <= set(NOVEL_MATERIALS)
        if comp == "mixture":
            assert "Cardboard Sheet" not in spec.materials


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_generated_topography_is_within_the_papers_limits(seed):
    t = Terrain()
    t.generate(random_spec(np.random.default_rng(seed), "partition", ("Sand", "Gravel")), seed)
    assert 0.0 < t.height.min() and t.height.max() <= MAX_ELEVATION
    # the topography (what the grains lying on it do not add) keeps the paper's 30 deg limit
    gy, gx = np.gradient(t.height - t.grain_relief, t.dy, t.dx)
    slope = np.degrees(np.arctan(np.hypot(gx, gy)))
    assert np.percentile(slope, 99.5) <= 30.0
    assert t.height.max() - t.height.min() > 0.02  # not flat: slopes, mounds, ridges
    # the gravel's grains stand out of it, no steeper than gravel's angle of repose from the
    # surface they lie on (the cells' slope to a neighbour without relief)
    assert t.grain_relief.max() > 0.005
    rise = np.diff(t.grain_relief, axis=1) / t.dx
    assert np.abs(rise).max() <= math.tan(MATERIALS["Gravel"].repose_angle) + 1e-9


def test_layers_hide_a_lower_material_that_digging_reveals():
    t = Terrain()
    spec = TerrainSpec("layers", ("Packing Peanuts", "Slate", "Sand"), partition_angle=0.0, partition_offset=0.1,
                       layer_thickness=0.02)  # fmt: skip
    t.generate(spec, 0)
    iy, ix = t.index_of(-0.2, 0.0)
    a, _, _ = t.surface_material()
    assert MATERIAL_NAMES[a[iy, ix]] == "Packing Peanuts"
    # the top layer is 2 cm thick on average and its interface is not level (a hidden field)
    left = (t.xs[None, :] < 0.05) & (t.ys[:, None] == t.ys[:, None])
    thickness = (t.height - t.grain_relief - t.interface)[left]
    assert np.median(thickness) == pytest.approx(0.02, rel=0.25)
    assert thickness.std() > 0.002
    t.height[iy, ix] = t.interface[iy, ix] - 0.005
    a, _, _ = t.surface_material()
    assert MATERIAL_NAMES[a[iy, ix]] == "Slate"
    iy2, ix2 = t.index_of(0.3, 0.0)
    assert MATERIAL_NAMES[a[iy2, ix2]] == "Sand"


def test_relaxation_keeps_mass_and_reaches_the_angle_of_repose():
    t = Terrain()
    t.generate(TerrainSpec("single", ("Sand",), features=(), base_height=0.05), 0)
    t.height[60, 90] += 0.05  # a spike of sand
    before = t.total_volume()
    t.relax(iterations=2000)
    assert t.total_volume() == pytest.approx(before, rel=1e-9)
    steep = np.abs(np.diff(t.height, axis=1)) / t.dx
    assert steep.max() <= math.tan(material("Sand").repose_angle) + 0.02  # settles to < 0.1 mm steps


def test_same_seed_same_terrain_different_seed_different():
    a, b, c = Terrain(), Terrain(), Terrain()
    spec = TerrainSpec("mixture", ("Corn", "Mulch"))
    a.generate(spec, 5)
    b.generate(spec, 5)
    c.generate(spec, 6)
    assert np.array_equal(a.height, b.height) and np.array_equal(a.packing, b.packing)
    assert not np.allclose(a.height, c.height)


def _sand_and_sheet() -> Terrain:
    """Sand on x < 0, a cardboard sheet on x > 0."""
    t = Terrain()
    t.generate(TerrainSpec("partition", ("Sand", "Cardboard Sheet"), features=(), base_height=0.06,
                           partition_angle=0.0, partition_offset=0.0), 0)  # fmt: skip
    return t


def test_sand_put_down_on_a_cardboard_sheet_lies_on_it_as_sand():
    t = _sand_and_sheet()
    sheet, sand = material_index("Cardboard Sheet"), material_index("Sand")
    iy, ix = t.index_of(0.2, 0.0)
    h0 = float(t.height[iy, ix])
    win = (slice(int(iy) - 10, int(iy) + 11), slice(int(ix) - 10, int(ix) + 11))
    mask = np.zeros((21, 21), dtype=bool)
    mask[10, 10] = True
    volumes = np.zeros(len(MATERIAL_NAMES))
    volumes[sand] = 1.0
    before = t.total_volume()
    t.deposit(win, mask, 0.03, volumes)  # a 3 cm pile of sand on one cell of the sheet
    t.relax(iterations=2000, window=win)
    assert t.total_volume() == pytest.approx(before + 0.03 * t.cell_area, rel=1e-9)
    a, _, _ = t.surface_material()
    covered = t.height[win] > h0 + 1e-4
    assert covered.sum() > 1  # the pile spread (sand slides at its repose angle, not the sheet's)
    assert np.all(a[win][covered] == sand) and np.all(t.lower[win][covered] == sheet)
    assert np.allclose(t.interface[win][covered], h0)  # the sheet stays where it was, under the sand
    assert t.height[win].max() < h0 + 0.03
