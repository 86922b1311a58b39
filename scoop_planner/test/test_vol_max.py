import math

import numpy as np
import pytest

from scoop_planner.action_grid import GridSpec, build_grid, deployment_grid
from scoop_planner.decision import rank_actions
from scoop_planner.errors import PlannerError
from scoop_planner.vol_max import SCOOP_BOWL_DEPTH, HeightMap, SweptVolumeModel, swept_intersection

# The plain geometric intersection: everything above the tip, either stiffness, no overflow term.
UNBOUNDED = SweptVolumeModel(body_height=math.inf, stiffness=None, overflow_weight=0.0)


def flat_map(z=0.1, res=0.005):
    xs = np.arange(-0.45, 0.45 + 1e-9, res)
    ys = np.arange(-0.30, 0.30 + 1e-9, res)
    return HeightMap(np.full((ys.size, xs.size), z), float(xs[0]), float(ys[0]), res), xs, ys


def test_flat_terrain_matches_the_closed_form():
    hm, _, _ = flat_map()
    spec = GridSpec(x_count=1, y_count=1, yaw_count=8, depths=(0.03, 0.08), stiffnesses=(0, 1))
    grid = build_grid(spec)
    vol = swept_intersection(grid, hm, UNBOUNDED)
    capped = swept_intersection(grid, hm)
    h = SCOOP_BOWL_DEPTH
    # Profile area: the penetration triangle (run = depth at 135 deg) plus the drag rectangle;
    # the default model keeps the part below the top of the bowl, less half of what lies above.
    for depth in (0.03, 0.08):
        expected = (0.5 * depth * depth + depth * 0.06) * 0.08
        top, over = min(depth, h), max(depth - h, 0.0)
        inside = 0.5 * top * top + top * (depth - top) + top * 0.06
        above = 0.5 * over * over + over * 0.06  # bulldozed above the bowl, weighted 0.5
        expected_capped = (inside - 0.5 * above) * 0.08
        sel = np.isclose(grid.depth, depth)
        np.testing.assert_allclose(vol[sel], expected, rtol=0.03)
        hard = sel & (grid.stiffness == 1)
        np.testing.assert_allclose(capped[hard], expected_capped, rtol=0.03)
        assert np.all(np.isnan(capped[sel & (grid.stiffness == 0)]))  # Vol-Max scoops hard
    assert np.allclose(vol[0], vol[1])  # stiffness does not enter the geometry


def test_scooping_up_a_slope_beats_scooping_down_it_and_deeper_beats_shallow():
    hm, xs, ys = flat_map()
    slope = np.tan(np.radians(20.0))
    heights = 0.1 + slope * xs[None, :] + 0 * ys[:, None]  # rises along +x
    hm = HeightMap(heights, hm.x0, hm.y0, hm.resolution)
    spec = GridSpec(x_count=1, y_count=1, yaw_count=8, depths=(0.03, 0.08), stiffnesses=(1,))
    grid = build_grid(spec)
    vol = swept_intersection(grid, hm, UNBOUNDED)

    def at(v, yaw, depth=0.08):
        return v[(np.isclose(grid.yaw, yaw)) & np.isclose(grid.depth, depth)][0]

    assert at(vol, 0.0) > at(vol, math.pi / 2) > at(vol, math.pi) > 0
    assert vol[np.isclose(grid.depth, 0.08)].min() > vol[np.isclose(grid.depth, 0.03)].max()
    ranking = rank_actions("vol-max", swept_volume=vol)
    assert grid.yaw[ranking.best()] == 0.0 and grid.depth[ranking.best()] == pytest.approx(0.08)
    # Up a 20 deg face a deep cut rises above the bowl and bulldozes: the default model ranks
    # the level and downhill cuts first and, shallow, still prefers going up the slope.
    default = swept_intersection(grid, hm)
    assert at(default, 3 * math.pi / 4) > at(default, math.pi / 2) > at(default, 0.0)
    assert at(default, 0.0, 0.03) > at(default, math.pi, 0.03)
    over = SweptVolumeModel(overflow_weight=0.0)
    assert at(swept_intersection(grid, hm, over), 0.0) > at(default, 0.0)


def test_vol_max_picks_the_mound_on_the_paper_grid():
    hm, xs, ys = flat_map()
    gx, gy = np.meshgrid(xs, ys)
    heights = 0.08 + 0.06 * np.exp(-((gx - 0.12) ** 2 + (gy + 0.05) ** 2) / (2 * 0.04**2))
    hm = HeightMap(heights, hm.x0, hm.y0, hm.resolution)
    grid = deployment_grid()
    vol = swept_intersection(grid, hm, UNBOUNDED)
    assert vol.shape == (11_520,) and np.all(np.isfinite(vol))
    best = rank_actions("vol-max", swept_volume=vol).best()
    x, y, yaw, depth, _ = grid.action(best)
    # The best sweep ends inside the mound: its footprint covers the mound's centre region.
    end = np.array([x, y]) + (depth + 0.06) * np.array([np.cos(yaw), np.sin(yaw)])
    assert np.linalg.norm((np.array([x, y]) + end) / 2 - [0.12, -0.05]) < 0.06
    assert depth == pytest.approx(0.08)


def test_unknown_start_is_ineligible():
    hm, _, _ = flat_map()
    h = hm.heights.copy()
    h[:, :] = np.nan
    vol = swept_intersection(
        build_grid(GridSpec(x_count=1, y_count=1)), HeightMap(h, hm.x0, hm.y0, hm.resolution)
    )
    assert np.all(np.isnan(vol))
    assert rank_actions("vol-max", swept_volume=vol).order.size == 0


def test_height_map_sampling_and_errors():
    hm = HeightMap(np.array([[0.0, 1.0], [2.0, 3.0]]), 0.0, 0.0, 1.0)
    np.testing.assert_allclose(
        hm.sample(np.array([0.5, 0.0, 1.0]), np.array([0.5, 1.0, 0.0])), [1.5, 2.0, 1.0]
    )
    assert np.isnan(hm.sample(np.array([1.5]), np.array([0.0]))[0])
    with pytest.raises(PlannerError, match="shape"):
        HeightMap(np.zeros(3), 0.0, 0.0, 1.0)
    with pytest.raises(PlannerError, match="attack angle"):
        SweptVolumeModel(attack_angle=math.radians(80)).slope()
