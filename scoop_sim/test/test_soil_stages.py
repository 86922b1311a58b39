"""Each stage of the soil model's step on a tiny hand-made terrain, deterministic and exact.

The terrain is a 30 x 20 cm patch on the 5 mm grid, level at 5 cm unless a test shapes it; the
bowl is level (tool frame = tray frame: drag along +x, opening up) with its tip at TIP, half a
cell off the grid so that no grid point lies on the footprint's outline: it spans x in
[-5.75, 5.25] cm, y in [-3.75, 4.25] cm, and its flat bottom lies on the tray floor.
The statistical phenomenon tests (test_physics_effects.py) check what the stages do together.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import math

import numpy as np
import pytest

from scoop_sim import bowl, soil
from scoop_sim.grains import Grains, bulk_volume
from scoop_sim.materials import MATERIALS, material_index
from scoop_sim.soil import SoilModel
from scoop_sim.soil_params import SOIL_PARAMS, SoilParams
from scoop_sim.terrain import Terrain

SAND = material_index("Sand")
GRAVEL = material_index("Gravel")
ROCK = material_index("Rock")
SHEET = material_index("Cardboard Sheet")
BEDDING = material_index("Bedding")
LEVEL = np.eye(3)
TIP = np.array([0.0525, 0.0025, 0.03])
SURFACE = 0.05


def yaw(angle: float) -> np.ndarray:
    """Level tool rotated about the vertical by `angle` (rad)."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def pitch_up(angle: float) -> np.ndarray:
    """Tool pitched about its y axis so that its edge points down by `angle` (rad)."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def patch(name: str = "Sand", height: float = SURFACE) -> Terrain:
    """A level 30 x 20 cm terrain of one material."""
    t = Terrain(size=(0.3, 0.2), cell=0.005)
    mid = material_index(name)
    t.height[:] = height
    t.upper_a[:] = mid
    t.upper_b[:] = mid
    t.lower[:] = mid
    t.tan_repose[:] = math.tan(MATERIALS[name].repose_angle)
    return t


def held(model: SoilModel) -> float:
    """m^3 the soil model holds off the height field: the load and what the blade pushes."""
    return float(model.state.content.sum() + model.state.pushed.sum())


def started(t: Terrain, params: SoilParams = SOIL_PARAMS) -> SoilModel:
    """A soil model on `t` whose scoop began at TIP."""
    m = SoilModel(t, params)
    m._begin(TIP)
    return m


# ------------------------------------------------------------------ the constants


def test_every_constant_of_the_model_is_a_named_soil_param():
    # the code of the soil model holds no number but the halves, units and indices of geometry
    src = inspect.getsource(soil.SoilModel)
    numbers = {
        n.value
        for n in ast.walk(ast.parse(src))
        if isinstance(n, ast.Constant) and type(n.value) in (int, float)
    }
    assert numbers <= {0, 0.5, 1, 2, 3}, sorted(numbers - {0, 0.5, 1, 2, 3})
    for f in dataclasses.fields(SoilParams):
        assert f"params.{f.name}" in src or f"P.{f.name}" in src, f"{f.name} is never read"
    with pytest.raises(dataclasses.FrozenInstanceError):
        SOIL_PARAMS.capture_efficiency = 0.9  # type: ignore[misc]


# ------------------------------------------------------------------ footprint


def test_footprint_of_a_level_bowl_covers_its_opening_and_reads_the_depth_ahead():
    t = patch()
    m = SoilModel(t)
    fp = m._footprint(TIP, LEVEL, m._window(TIP, LEVEL))
    X, Y = m._X[fp.win], m._Y[fp.win]
    inside = (X >= TIP[0] - bowl.L) & (X <= TIP[0]) & (np.abs(Y - TIP[1]) <= bowl.W / 2)
    assert np.array_equal(fp.foot, inside)
    assert fp.foot.sum() == 22 * 16  # 11 cm x 8 cm of 5 mm cells
    # the flat bottom is 3 cm under the edge at 3 cm: on the floor; the wall tops 1.5 cm over the edge
    flat = fp.foot & (X < TIP[0] - bowl.RAMP - 1e-9)
    assert np.all(fp.zb[flat] == 0.0)
    assert np.allclose(fp.ztop[fp.foot], TIP[2] + bowl.WALL)
    assert np.array_equal(fp.below, fp.foot)  # all of it is under the 5 cm surface
    assert fp.depth == pytest.approx(SURFACE - TIP[2], abs=1e-12)
    assert np.allclose(fp.heading, [1.0, 0.0]) and fp.engaged


def test_footprint_turns_with_the_heading_and_is_none_for_an_opening_seen_edge_on():
    t = patch()
    m = SoilModel(t)
    R = yaw(math.pi / 2)
    p = np.array([TIP[1], TIP[0], TIP[2]])
    fp = m._footprint(p, R, m._window(p, R))
    assert np.allclose(fp.heading, [0.0, 1.0], atol=1e-12)
    assert fp.foot.sum() == 16 * 22  # the same opening, now 8 cm along x and 11 cm along y
    edge_on = pitch_up(math.pi / 2)  # tool x straight down: the opening is vertical
    assert m._footprint(TIP, edge_on, m._window(TIP, edge_on)) is None


def test_a_bowl_above_the_ground_is_not_engaged():
    t = patch()
    m = SoilModel(t)
    p = np.array([0.05, 0.0, SURFACE + 0.04])
    fp = m._footprint(p, LEVEL, m._window(p, LEVEL))
    assert not fp.below.any() and fp.depth < 0.0 and not fp.engaged


# ------------------------------------------------------------------ capture


def test_capture_takes_the_swept_soil_and_conserves_it():
    t = patch()
    m = started(t)
    fp = m._footprint(TIP, LEVEL, m._window(TIP, LEVEL))
    before = t.total_volume()
    swept = m._capture(TIP, fp, m._inflow())
    assert swept == int(fp.below.sum())
    # the swept cells are cut down to the bowl bottom, nothing else moves
    h = t.height[fp.win]
    assert np.array_equal(h[fp.below], fp.zb[fp.below])
    assert np.all(t.height[~np.isin(np.arange(t.ny), np.arange(t.ny)[fp.win[0]])] == SURFACE)
    assert before - t.total_volume() == pytest.approx(held(m), rel=1e-12)
    # of what was swept, capture_efficiency x the terrain's inflow (1 here) enters the bowl
    assert m.state.content[SAND] / held(m) == pytest.approx(SOIL_PARAMS.capture_efficiency, rel=1e-12)
    assert m.state.content.sum() == m.state.content[SAND]


def test_capture_reads_its_efficiency_and_interlocking_from_the_state_and_params():
    t = patch("Gravel")
    m = started(t, dataclasses.replace(SOIL_PARAMS, capture_efficiency=0.8))
    m.state.lock = 1.0  # jammed grains resist flowing in: the inflow halves
    fp = m._footprint(TIP, LEVEL, m._window(TIP, LEVEL))
    m._capture(TIP, fp, m._inflow())
    assert m.state.content[GRAVEL] / held(m) == pytest.approx(0.4, rel=1e-12)
    # stones (Rock, as wide as the opening) are caught or pushed on their own: lock does not hold them
    assert m._inflow()[ROCK] == pytest.approx(0.8, rel=1e-12)


def test_a_sheet_is_not_captured_and_sand_on_it_is_taken_down_to_it():
    t = patch("Cardboard Sheet")
    m = started(t)
    fp = m._footprint(TIP, LEVEL, m._window(TIP, LEVEL))
    assert m._capture(TIP, fp, m._inflow()) == int(fp.below.sum())  # swept, yet nothing taken
    assert held(m) == 0.0 and np.all(t.height == SURFACE)
    # 2 cm of sand on a sheet whose top is at 4 cm: the bowl takes the sand down to the sheet only
    t = patch("Cardboard Sheet", height=0.06)
    t.upper_a[:] = t.upper_b[:] = SAND
    t.interface[:] = 0.04
    m = started(t)
    fp = m._footprint(TIP, LEVEL, m._window(TIP, LEVEL))
    m._capture(TIP, fp, m._inflow())
    assert np.allclose(t.height[fp.win][fp.below], 0.04)
    assert held(m) == pytest.approx(fp.below.sum() * t.cell_area * 0.02, rel=1e-9)
    assert m.state.content[SHEET] == 0.0


# ------------------------------------------------------------------ grain meeting


def grains_at(t: Terrain, xy: list[tuple[float, float]], z: float, d: float, mat: int) -> Grains:
    x = np.array([a for a, _ in xy])
    y = np.array([b for _, b in xy])
    n = x.size
    iy, ix = t.index_of(x, y)
    return Grains(
        x, y, np.full(n, z), np.full(n, d), np.full(n, mat), iy, ix,
        np.zeros(n, dtype=bool), np.ones(n), np.ones(n, dtype=bool),
    )  # fmt: skip


def test_grains_in_the_swept_soil_enter_at_the_centre_and_are_shoved_past_the_wall_beside_it():
    t = patch("Gravel")
    d = 0.02
    # one grain on the opening's centre line, one 3.5 cm to its left (it cannot fit beside the wall)
    t.grains = grains_at(t, [(0.0, 0.0), (0.0, 0.035)], z=0.02, d=d, mat=GRAVEL)
    m = started(t)
    fp = m._footprint(TIP, LEVEL, m._window(TIP, LEVEL))
    m._capture(TIP, fp, m._inflow())
    g = t.grains
    assert not g.present[0] and [list(e) for e in m.state.entered] == [[0]]
    assert g.present[1]
    # moved straight to the left until it clears the wall by grain_side_clearance
    assert g.x[1] == 0.0
    assert g.y[1] == pytest.approx(TIP[1] + bowl.W / 2 + d / 2 + SOIL_PARAMS.grain_side_clearance, abs=1e-12)
    assert np.allclose(m.state.grain_drop[0], TIP[:2]) and np.allclose(m.state.grain_drop[1], [1.0, 0.0])


def test_the_bowl_keeps_whole_grains_as_far_as_its_load_reaches():
    t = patch("Gravel")
    d = 0.02
    t.grains = grains_at(t, [(0.0, 0.0), (0.01, 0.0)], z=0.02, d=d, mat=GRAVEL)
    v = float(bulk_volume(d))
    for load, kept in ((1.6 * v, 2), (1.4 * v, 1)):  # the last grain counts if half of it is held
        g = t.grains
        g.present[:] = False
        m = started(t)
        m.state.entered = [np.array([0, 1])]
        m.state.grain_drop = (TIP[:2].copy(), np.array([1.0, 0.0]))
        m.state.content[GRAVEL] = load
        m._count_grains()
        assert m.state.content[GRAVEL] == pytest.approx(kept * v, rel=1e-12)
        assert list(np.concatenate(m.state.entered)) == list(range(kept))
        assert list(g.present) == [False] * kept + [True] * (2 - kept)  # the rest lies ahead again
    assert g.x[1] == pytest.approx(TIP[0] + d / 2 + SOIL_PARAMS.grain_drop_clearance, abs=1e-12)


# ------------------------------------------------------------------ spill


def test_spill_pours_the_excess_at_the_lowest_rim_point_and_keeps_stones():
    t = patch(height=0.02)
    m = SoilModel(t)
    R = pitch_up(math.radians(30))  # edge down: the front of the opening is the lowest rim point
    p = np.array([0.0, 0.0, 0.1])
    m.state.content[SAND] = 0.3 * bowl.VOLUME
    m.state.content[ROCK] = 0.1 * bowl.VOLUME
    cap, rim = m.capacity(R, p)  # the heap over the opening depends on the load
    before = t.total_volume()
    assert 0.1 * bowl.VOLUME < cap < 0.4 * bowl.VOLUME
    m._spill(cap, rim, None, None)
    assert m.state.content.sum() == pytest.approx(cap, rel=1e-12)
    assert m.state.content[ROCK] == 0.1 * bowl.VOLUME  # held whole between the walls
    assert t.total_volume() - before == pytest.approx(0.3 * bowl.VOLUME + 0.1 * bowl.VOLUME - cap, rel=1e-9)
    # it leaves over the edge (the lowest rim points; the first of them) and lands around that point
    assert np.allclose(R.T @ (rim - p), [0.0, -bowl.W / 2, 0.0], atol=1e-12)
    grew = np.argwhere(t.height > 0.02 + 1e-12)
    assert abs(np.mean(t.xs[grew[:, 1]]) - rim[0]) < t.dx and abs(np.mean(t.ys[grew[:, 0]]) - rim[1]) < t.dy
    radius = SOIL_PARAMS.deposit_radius * t.dx
    assert np.all(np.hypot(t.xs[grew[:, 1]] - rim[0], t.ys[grew[:, 0]] - rim[1]) <= radius + t.dx)


def test_heap_capacity_is_the_gable_over_the_opening_times_the_heap_factor():
    m = SoilModel(patch())
    cap0, _ = m.capacity(LEVEL, TIP)
    assert cap0 == bowl.capacity(LEVEL, TIP)[0]  # an empty bowl: the bowl's own, no heap
    m.state.content[SAND] = 1e-5
    m.state.heap = 0.5
    cap, _ = m.capacity(LEVEL, TIP)
    gable = bowl.W * bowl.L * min(bowl.W, bowl.L) / 2 * math.tan(MATERIALS["Sand"].repose_angle)
    assert cap - cap0 == pytest.approx(SOIL_PARAMS.heap_factor * gable * 0.5, rel=1e-12)


def test_a_buried_bowl_is_sealed_by_the_soil_and_does_not_spill():
    t = patch()
    m = started(t)
    m.state.content[SAND] = bowl.LEVEL_CAPACITY  # full to the edge, tilted edge down under the soil
    R = pitch_up(math.radians(30))
    p = np.array([0.0, 0.0, 0.02])
    before = t.total_volume()
    m._spill_over(p, R, m._footprint(p, R, m._window(p, R)))
    assert m.state.content[SAND] == bowl.LEVEL_CAPACITY and t.total_volume() == before


# ------------------------------------------------------------------ plough and side slide


def test_plough_puts_the_pushed_soil_on_both_flanks_half_each():
    t = patch()
    tip = np.array([TIP[0], 0.0, TIP[2]])  # on the tray's centre line: the flanks mirror each other
    m = SoilModel(t)
    m._begin(tip)
    m.state.pushed[SAND] = 2e-5
    fp = m._footprint(tip, LEVEL, m._window(tip, LEVEL))
    before = t.total_volume()
    m._plough(tip, LEVEL, fp)
    assert m.state.pushed.sum() == 0.0
    assert t.total_volume() - before == pytest.approx(2e-5, rel=1e-12)
    rise = t.height - SURFACE
    left, right = rise[t.ys > 0].sum(), rise[t.ys < 0].sum()
    assert left == pytest.approx(right, rel=1e-12) and rise[t.ys == 0].sum() == 0.0
    # centred flank_clearance beyond the walls, beside the front of the bowl, never on its footprint
    iy, ix = np.nonzero(rise > 0)
    off = bowl.W / 2 + SOIL_PARAMS.flank_clearance
    assert np.mean(np.abs(t.ys[iy])) == pytest.approx(off, abs=t.dy / 2)
    assert np.mean(t.xs[ix]) == pytest.approx(tip[0] - SOIL_PARAMS.flank_back * bowl.L, abs=t.dx / 2)
    assert not (np.abs(t.ys[iy]) <= bowl.W / 2).any()


def test_side_slide_sinks_what_slides_over_the_walls_and_conserves_it():
    t = patch()
    m = started(t)
    fp = m._footprint(TIP, LEVEL, m._window(TIP, LEVEL))
    m._capture(TIP, fp, m._inflow())  # the wall tops (4.5 cm) are now under the 5 cm bank around
    m.state.content[:] = 0.0
    m.state.pushed[:] = 0.0
    m.state.lock = 1.0  # jammed: half of what slides in stays beside the cut
    before = t.total_volume()
    m._side_slide(fp)
    sunk = before - t.total_volume()
    assert sunk > 0.0 and held(m) == pytest.approx(sunk, rel=1e-12)
    assert m.state.content[SAND] == pytest.approx(m.state.pushed[SAND], rel=1e-12)
    assert np.array_equal(t.height[fp.win][fp.foot], fp.zb[fp.foot])  # frozen: the bowl's cells keep


def test_settle_relaxes_the_touched_region_and_conserves_mass():
    t = patch(height=0.02)
    t.height[18:23, 28:33] = 0.08  # a 6 cm step: far steeper than sand's repose
    m = started(t)
    m.state.window = (slice(18, 23), slice(28, 33))
    before = t.total_volume()
    m._settle()
    assert t.total_volume() == pytest.approx(before, rel=1e-12)
    assert t.height.max() < 0.08 - 0.01


# ------------------------------------------------------------------ resistance


def contact(d: float, p: np.ndarray, push: np.ndarray, name: str = "Sand") -> np.ndarray:
    """Force (3,) N on a blade at depth d (m) whose anchor was set at p and that moved by push."""
    m = started(patch(name))
    mp = m._material_at(p)
    m._contact_force(p, LEVEL, d, 0.0, 0.002, mp, 0.0, 0.0)  # the first contact: no load yet
    return m._contact_force(p + push, LEVEL, d, 0.0, 0.002, mp, 0.0, 0.0), m


def test_the_soil_resists_a_push_elastically_then_at_its_strength():
    p = TIP
    f, m = contact(0.02, p, np.array([1e-5, 0.0, 0.0]))
    # a 0.01 mm push is in the elastic range: stiffness x displacement, against the motion (the
    # damping acts on the elastic part at the step's speed)
    k, c = SOIL_PARAMS.stiffness, SOIL_PARAMS.damping
    assert f[0] == pytest.approx(-(k * 1e-5 + c * 1e-5 / 0.002), rel=1e-9) and np.all(f[1:] == 0.0)
    f, m = contact(0.02, p, np.array([0.02, 0.0, 0.0]))
    caps_pos, _ = m._strengths(p + np.array([0.02, 0.0, 0.0]), LEVEL, 0.02, 0.0, m._material_at(p), 0.0, 0.0)
    assert f[0] == -caps_pos[0] and np.all(f[1:] == 0.0)  # yields: held at the strength
    # the anchor moved with the yielding soil: pulling back unloads at once
    assert m.state.anchor[0] == pytest.approx(p[0] + 0.02 - caps_pos[0] / k, rel=1e-12)


def test_the_soil_pushes_back_up_on_a_bowl_pressed_down_and_is_stronger_deeper():
    f, _ = contact(0.02, TIP, np.array([0.0, 0.0, -1e-4]))
    assert f[2] > 0.0 and f[0] == 0.0 and f[1] == 0.0
    m = started(patch("Gravel"))
    mp = m._material_at(TIP)
    m.state.anchor = TIP - np.array([0.01, 0.0, 0.0])  # driven forward into the bank
    caps = [
        np.concatenate(m._strengths(TIP, pitch_up(0.3), d, 0.3, mp, 0.0, 0.0))
        for d in (0.005, 0.01, 0.02, 0.04)
    ]
    assert np.all(np.diff(np.array(caps), axis=0) > 0.0)  # every direction's strength grows with depth
    # interlocking raises the strength the cutting edge meets, and a rise ahead loads the wedge
    base = m._strengths(TIP, pitch_up(0.3), 0.02, 0.3, mp, 0.0, 0.0)[0][0]
    assert m._strengths(TIP, pitch_up(0.3), 0.02, 0.3, mp, 0.0, 1.0)[0][0] > base
    assert m._strengths(TIP, pitch_up(0.3), 0.02, 0.3, mp, 0.03, 0.0)[0][0] > base


def test_a_stalled_blade_counts_jam_time_and_a_scoop_reports_it():
    m = started(patch("Gravel"))
    mp = m._material_at(TIP)
    dt = 0.002
    m._contact_force(TIP, LEVEL, 0.03, 0.0, dt, mp, 0.0, 0.0)
    far = TIP + np.array([0.05, 0.0, 0.0])  # the arm drives the blade 5 cm into the bank at once
    f = m._contact_force(far, LEVEL, 0.03, 0.0, dt, mp, 0.0, 0.0)
    assert np.linalg.norm(f) > SOIL_PARAMS.stall_force and m.state.stall_time == 0.0  # fast: not stalled
    steps = int(SOIL_PARAMS.jam_time / dt) + 2
    creep = 0.5 * SOIL_PARAMS.stall_speed * dt  # then keeps pushing at half the stall speed
    for k in range(1, steps + 1):
        m._contact_force(far + np.array([k * creep, 0.0, 0.0]), LEVEL, 0.03, 0.0, dt, mp, 0.0, 0.0)
    assert m.state.stall_time == pytest.approx(steps * dt, rel=1e-9)
    m._end()
    assert m.events[-1].jammed


def test_interlocking_grows_with_the_rise_ahead_and_not_in_sand():
    t = patch("Gravel", height=0.04)
    m = started(t)
    _, rise0, lock0 = m._interlock(TIP, LEVEL, 0.01)
    assert rise0 == 0.0
    mat = MATERIALS["Gravel"]
    assert lock0 == pytest.approx(
        mat.interlock * SOIL_PARAMS.interlock_gain * mat.grain_size / bowl.W, rel=1e-12
    )
    t.height[:, t.xs > TIP[0] + 0.03] = 0.06  # a 2 cm step 3 cm ahead of the edge
    _, rise, lock = m._interlock(TIP, LEVEL, 0.01)
    assert rise == pytest.approx(0.02, abs=1e-12)
    assert lock == pytest.approx(lock0 * (1.0 + SOIL_PARAMS.jam_rise_gain * 0.02 / 0.01), rel=1e-12)
    assert started(patch("Sand"))._interlock(TIP, LEVEL, 0.01)[2] == 0.0


# ------------------------------------------------------------------ end of a scoop and the whole step


def test_press_shrinks_compressible_loads_by_the_peak_force():
    m = started(patch("Bedding"))
    m.state.content[BEDDING] = 1e-4
    m.state.content[SAND] = 1e-4
    m.state.peak_force = 0.5 * SOIL_PARAMS.press_force
    m._press()
    comp = MATERIALS["Bedding"].compressibility
    assert m.state.content[BEDDING] == pytest.approx(
        1e-4 * (1.0 - comp * 0.5 * SOIL_PARAMS.press_max), rel=1e-12
    )
    assert m.state.content[SAND] == pytest.approx(
        1e-4 * (1.0 - MATERIALS["Sand"].compressibility * 0.25), rel=1e-12
    )


def test_a_drag_through_the_soil_conserves_mass_until_the_scoop_ends():
    t = patch()
    m = SoilModel(t)
    before = t.total_volume()
    R = pitch_up(math.radians(20))
    for k in range(40):  # 1 mm per 2 ms step along +x, 2 cm deep, every stage runs
        p = np.array([-0.06 + 0.001 * k, 0.0, 0.03])
        f, point = m.step(p, R, 0.002)
        assert np.all(np.isfinite(f)) and np.all(np.isfinite(point))
        assert t.total_volume() + held(m) == pytest.approx(before, rel=1e-12)
        if k > 1:
            assert (R.T @ f)[0] < 0.0  # the soil resists the drag
    assert m.state.in_scoop and m.state.content[SAND] > 0.0
    m.step(np.array([0.0, 0.0, 0.15]), R, 0.002)  # out of the soil: the scoop ends
    assert not m.state.in_scoop and len(m.events) == 1 and m.events[0].volume > 0.0
    assert m.events[0].reached_depth == pytest.approx(SURFACE - 0.03, abs=1e-9)


def test_a_bowl_that_left_the_tray_starts_a_new_scoop():
    m = SoilModel(patch())
    m.state.resumable = True
    m._leave_tray(np.array([0.0, 0.0, 0.2 + SOIL_PARAMS.resume_rise / 2]))
    assert m.state.resumable
    m._leave_tray(np.array([0.0, 0.0, 0.2 + 2 * SOIL_PARAMS.resume_rise]))
    assert not m.state.resumable
