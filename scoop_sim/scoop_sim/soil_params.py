"""The constants of the reduced-order soil model (soil.py), one frozen table.

Every number the soil model uses that is not a material property (materials.py), a length of
the scoop (robot.py, bowl.py) or the grid (terrain.py) is a field here, with its unit and why
it has its value. Three kinds of number stay in the code: halves that come from geometry (the
centre of a buried length, the two flanks of a blade, the mean of a pressure that grows
linearly with depth), the clamps of a ratio to [0, 1], and the right angle of a vertical back
face. Changing a field changes the model's outcomes; the defaults are the model that the
committed databases and the paper's tables were made with (``stone_interlock`` and
``grain_entry`` changed on 2026-12-24, ``sheet_holds_retreat`` on 2026-12-25: scoop_sim README).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

from scoop_sim.errors import InvalidSoilParamsError
from scoop_sim.grains import GRAIN_ENTRY_RULES


@dataclass(frozen=True)
class SoilParams:
    """Constants of SoilModel. SI units; angles in rad; grid distances in cells of the terrain grid."""

    # ------------------------------------------------------------------ physics
    gravity: float = 9.81  # m/s^2, standard gravity (the weight of the load and the soil's self-weight)

    # ------------------------------------------------------------------ where the bowl is
    # cells added around the bowl outline's bounding box to form the step's grid window, so the
    # cells around the footprint that can slide into it lie inside the window
    window_margin: int = 3
    # |det| of the tool rotation's tray-plane block below which the opening is seen edge-on from
    # above and no bowl coordinates can be taken (the bowl is treated as out of the soil)
    min_plane_det: float = 1e-3
    # m, a cell's surface must stand this far above the bowl bottom to be swept (hides round-off
    # of a surface the previous step cut down to the bottom)
    sweep_tolerance: float = 1e-5
    # m ahead of the tip along the drag direction where the blade's depth below the surface is
    # read (the ground the edge is about to cut, not the hole it stands in)
    depth_probe_ahead: float = 0.01
    # tool-frame point (m) where the load's weight acts while the blade is out of the soil:
    # inside the bowl, about half way between the edge and the back wall
    idle_force_point: tuple[float, float, float] = (-0.06, 0.0, -0.01)
    # m, how far every bowl outline point must stand above the surface for the bowl to count as
    # clear of the soil (a bowl in its own hole that just stopped touching is not out)
    clear_margin: float = 0.005
    # m above the tray's wall height: a bowl that rose this far after a scoop left the tray (e.g.
    # for the measuring pose), so meeting the soil again starts a new scoop
    resume_rise: float = 0.05

    # ------------------------------------------------------------------ capture
    # share of the swept soil that climbs into the bowl; the rest flows around the blade and over
    # the side walls and is left beside the cut (hand scoops in dry sand keep roughly half of
    # what they sweep)
    capture_efficiency: float = 0.55
    # grains at least this fraction of the scoop's width wide are stones: held whole between the
    # walls (never poured out), counted whole, and not held back by jamming (force chains need
    # many grains across the opening)
    stone_width_fraction: float = 0.5
    # whether interlocking also raises the soil's strength against a blade in stones (True: the
    # model the databases were made with until 2026-12-24, under which a blade stalled at a
    # median 1.3 cm in Rock whatever the command) or, as for their inflow, not (False, the
    # databases since: fewer than two stones span the opening, so no force chain forms across
    # it; the blade meets the stones one by one and catches or shoves each, Grains.enters)
    stone_interlock: bool = False
    # whether a sheet's apparent cohesion (materials.py: it stands for the sheet's bending
    # stiffness) also resists a blade that leaves it, pulled back or lifted out along its edge
    # (True: the test databases until 2026-12-25, under which a scoop stopped at a cardboard
    # sheet's edge by the force limit could not be lifted out) or only one that cuts into it or
    # presses on it (False: nothing adheres to a blade sliding off a sheet)
    sheet_holds_retreat: bool = False
    # m, a cell whose surface lies within this of its layer interface exposes the lower layer
    # (the same tolerance as terrain.py's surface_material)
    interface_tolerance: float = 1e-4

    # ------------------------------------------------------------------ spill and heap
    # heaped volume above the struck opening relative to a full gable at the angle of repose
    # (a heap slumps at the rim and does not reach the gable's ridge)
    heap_factor: float = 0.3
    # m^3, excess over the capacity that counts as a spill (round-off of the capacity sum)
    spill_tolerance: float = 1e-9

    # ------------------------------------------------------------------ beside the cut
    # physics steps between the flank deposits and the side slide: both are batched over a few
    # steps to keep the step fast (a relaxation sweep costs more than the rest of a step)
    flank_period: int = 4
    # m beyond a side wall where the soil the blade shoved aside is put down, as a plough leaves
    # its furrow's spoil on both flanks
    flank_clearance: float = 0.025
    # share of the bowl's length behind the tip where the flank deposits are centred (beside the
    # front half of the bowl, where the blade pushes the soil aside)
    flank_back: float = 0.3
    # cells, radius of the patch a deposit (flank spoil, spill) is spread over: 2 cm on the
    # default 5 mm grid
    deposit_radius: int = 4
    # relaxation sweeps of the soil around the bowl per side slide (one per call: the slide goes
    # on over the following calls while the bowl moves)
    side_slide_iterations: int = 1

    # ------------------------------------------------------------------ coarse grains
    # m, a grain shoved past a side wall comes to rest this far clear of it
    grain_side_clearance: float = 0.005
    # m, a grain that fell back out of the bowl lies this far ahead of the blade's last entry point
    grain_drop_clearance: float = 0.01
    # share of a grain's bulk volume that must be in the load for the last grain to count
    grain_keep_fraction: float = 0.5
    # how a grain the blade meets gets past the side walls (grains.GRAIN_ENTRY_RULES): "clear"
    # (it must fit between them where it lies; the databases until 2026-12-24) or "centre" (a
    # wall's leading edge turns a grain it straddles toward the side its centre is on, as a
    # wedge does; the databases since); see Grains.enters
    grain_entry: str = "centre"

    # ------------------------------------------------------------------ interlocking (jamming)
    # m ahead of the tip along the drag direction: first and last point, and number of points,
    # where the rise of the ground ahead of the blade is sampled (the next 6 cm the edge meets)
    lookahead_start: float = 0.01
    lookahead_end: float = 0.06
    lookahead_samples: int = 6
    # interlocking term for a fully interlocking material (interlock 1) whose grains are as wide
    # as the opening, on level ground: the cutting strength rises by 1 + this; hand-calibrated
    # with capture_efficiency and heap_factor (the phenomenon tests, test_physics_effects.py,
    # check what it does: gravel toward a slope jams and collects less)
    interlock_gain: float = 10.0
    # growth of the interlocking term per unit ratio of the rise ahead to the blade's depth:
    # grains ahead of a blade that meets rising ground are confined and jam sooner
    jam_rise_gain: float = 6.0
    # m, smallest depth in that ratio (a grazing blade does not make the ratio infinite)
    jam_min_depth: float = 0.01

    # ------------------------------------------------------------------ contact force
    # N/m, elastic range of the soil contact before it yields (reaches the strength over mm)
    stiffness: float = 2.0e4
    # N s/m, damping on the elastic part of the contact
    damping: float = 30.0
    # m, thickness of the blade's edge, the bearing area against motion along the drag direction
    edge_thickness: float = 0.003
    # m, extra cutting width the two side walls add to the scoop's width
    side_width: float = 0.01
    # smallest and largest rake angle (rad) given to the cutting model: the range Reece's
    # factors are tabulated over (reece.cutting_force clamps to 10..120 deg)
    rake_min: float = math.radians(10)
    rake_max: float = math.radians(120)
    # sin(pitch) floor of the buried length d / sin(pitch): a nearly level bowl is buried along at
    # most d / 0.3 (and never more than its length)
    min_buried_sin: float = 0.3
    # share of the rise of the ground ahead that loads the failure wedge as a surcharge (the
    # mean height of the rising bank over the wedge)
    rise_surcharge: float = 0.5
    # cosine between the imposed displacement and the drag direction at and above which the arm
    # counts as driving the blade fully into the bank ahead (the blend of the inner face's regimes)
    into_bank_span: float = 0.3
    # strength against sideways motion of the tool (+-y) as a share of the cutting force
    # (hand-set: a side wall cuts sideways through less soil than the edge faces)
    lateral_share: float = 0.5
    # wall friction of the cutting force that resists a pull back out of the cut (-x), on top of
    # the back wall's cutting force, as a share of the friction that resists a push (+x); hand-set
    back_friction_share: float = 0.5
    # share of the buried bottom's full plate bearing capacity that resists pressing the outer
    # face into the soil (-z of the tool); hand-set
    outer_bearing_share: float = 0.3
    # m, depth given to the contact when the bowl sweeps soil but its edge is not below the
    # surface ahead (the bowl's bottom still cuts)
    min_contact_depth: float = 0.002
    # N, a contact force clipped by more than this is yielding (round-off of the clip)
    yield_tolerance: float = 1e-9
    # m/s and N: a yielding blade moving slower than stall_speed under more than stall_force is
    # stalled; a scoop that stalled for more than jam_time (s) in total is reported as jammed
    stall_speed: float = 0.01
    stall_force: float = 5.0
    jam_time: float = 0.2
    # floor of a vector's norm before dividing by it (the drag direction, the imposed displacement)
    norm_floor: float = 1e-9

    # ------------------------------------------------------------------ end of a scoop
    # largest share of a compressible material's compressibility the blade realises, and the
    # peak force (N) at and above which it does (hand-set: a gentle scoop presses its load less)
    press_max: float = 0.5
    press_force: float = 20.0
    # cells around the region the scoop touched that settle at the scoop's end (6 cm on the
    # 5 mm grid, so the slopes around the hole settle too), and the relaxation sweeps they get
    settle_margin: int = 12
    settle_iterations: int = 60

    def __post_init__(self) -> None:
        if self.grain_entry not in GRAIN_ENTRY_RULES:
            raise InvalidSoilParamsError(
                f"grain_entry must be one of {', '.join(GRAIN_ENTRY_RULES)}; got {self.grain_entry!r}"
            )

    def with_overrides(self, overrides: dict[str, str]) -> SoilParams:
        """A copy with the fields named in `overrides` set from their text (NAME -> VALUE, each
        parsed as the field's type); raises InvalidSoilParamsError naming the valid fields."""
        kinds = {f.name: f.type for f in fields(self)}
        values = {}
        for name, text in overrides.items():
            if name not in kinds:
                raise InvalidSoilParamsError(f"unknown soil parameter {name!r}; valid: {', '.join(kinds)}")
            kind = kinds[name]
            try:
                if kind in ("float", float):
                    values[name] = float(text)
                elif kind in ("int", int):
                    values[name] = int(text)
                elif kind in ("str", str):
                    values[name] = str(text)
                elif kind in ("bool", bool):
                    values[name] = _parse_bool(text)
                else:
                    raise InvalidSoilParamsError(f"soil parameter {name!r} ({kind}) cannot be set from text")
            except ValueError as exc:
                raise InvalidSoilParamsError(f"soil parameter {name!r} wants a {kind}; got {text!r}") from exc
        return replace(self, **values)


def _parse_bool(text: str) -> bool:
    """true / 1 / yes / on or false / 0 / no / off (any case); raises ValueError otherwise."""
    word = str(text).strip().lower()
    if word in ("true", "1", "yes", "on"):
        return True
    if word in ("false", "0", "no", "off"):
        return False
    raise ValueError(text)


SOIL_PARAMS = SoilParams()  # the model of the committed databases
