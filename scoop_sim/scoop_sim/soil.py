"""Reduced-order soil model coupled to the physics at every step.

Each step, given the scoop's pose, runs these stages (SoilModel.step; the constants are
soil_params.SoilParams):
1. footprint: where the bowl is over the grid (bowl coordinates of the cells near it, the
   cells above its bottom) and how deep its edge is below the ground ahead;
2. capture: soil above the bowl bottom inside the bowl's footprint leaves the height field;
   a share of it enters the scoop, the rest is pushed aside (not for unscoopable sheets); the
   coarse grains in it enter or are shoved past a side wall (grain meeting);
3. spill: what exceeds the bowl's capacity pours out at the lowest open rim point (rim points
   under the pre-scoop surface are sealed by the soil);
4. plough and side slide (every few steps): the soil pushed aside is put down on both flanks
   of the blade, and the soil next to the bowl slides at its angle of repose, grains that fall
   over the walls landing in the scoop;
5. resistance: the soil's force on the scoop, an elasto-plastic contact whose strength per
   direction of the tool frame comes from Reece's earth-moving equation (cutting with the
   inner face), bearing capacity (pressing with the outer face), blade friction and edge
   bearing (slicing along the blade), raised by grain interlocking for coarse angular grains
   (more where the blade meets rising ground: jamming) and by the hidden packing field.
Material put down beside the cut (pushed aside, spilled) keeps its identity: it becomes the top
layer of the cells it lands on (Terrain.deposit); nothing that lands on a cardboard sheet
becomes sheet.
When the bowl leaves the soil after penetrating, the scoop "ends": coarse materials are counted
in the whole grains (grains.py) that entered the bowl, compressible material is pressed, the
soil relaxes.

Nothing here draws a random number: how a scoop's load heaps, how readily material climbs into
the bowl and how readily coarse grains jam are the terrain's hidden fields read where the
scoop starts (terrain.py), and which grains the bowl holds follows from where they lie. An
outcome depends only on the action and the terrain's state, not on the scoops before it
elsewhere.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from scoop_sim import bowl, reece
from scoop_sim.grains import COARSE, bulk_volume
from scoop_sim.materials import MATERIAL_NAMES, MATERIALS
from scoop_sim.robot import SCOOP_WIDTH
from scoop_sim.soil_params import SOIL_PARAMS, SoilParams
from scoop_sim.terrain import MAX_ELEVATION, Terrain

N_MAT = len(MATERIAL_NAMES)
# per-material property tables (N_MAT,), indexed by material id (materials.py)
_PROP = {
    k: np.array([getattr(MATERIALS[n], k) for n in MATERIAL_NAMES], dtype=float)
    for k in (
        "bulk_density",
        "friction_angle",
        "wall_friction_angle",
        "cohesion",
        "grain_size",
        "grain_size_max",
        "interlock",
        "compressibility",
    )
}
_TAN_REPOSE = np.array([math.tan(MATERIALS[n].repose_angle) for n in MATERIAL_NAMES])
_SCOOPABLE = np.array([MATERIALS[n].scoopable for n in MATERIAL_NAMES])


@dataclass
class ScoopEvent:
    """One finished scoop: what the bowl holds and what the soil did."""

    material_volumes: np.ndarray  # (N_MAT,) m^3 per material id
    reached_depth: float  # m, deepest blade tip below the pre-scoop surface
    peak_force: float  # N, largest soil force
    jammed: bool  # the blade stalled against the soil for a while

    @property
    def volume(self) -> float:
        return float(self.material_volumes.sum())


@dataclass
class SoilState:
    """What the soil model carries from one step to the next (the terrain holds the soil itself)."""

    content: np.ndarray = field(default_factory=lambda: np.zeros(N_MAT))  # m^3 in the scoop
    in_scoop: bool = False
    h_start: np.ndarray | None = None  # (ny, nx) m, the height field when this scoop began
    anchor: np.ndarray | None = None  # (3,) m, tip position at which the soil contact is unloaded
    last_tip: np.ndarray | None = None  # (3,) m, tip position at the previous contact step
    reached_depth: float = 0.0
    peak_force: float = 0.0
    stall_time: float = 0.0  # s the blade was held at the soil's strength hardly moving
    jam_noise: float = 1.0  # hidden jamming propensity where this scoop started (terrain.jamming)
    steps: int = 0  # physics steps since this scoop started
    window: tuple[slice, slice] | None = None  # grid region the scoop touched
    heap: float = 0.75  # 0..1, how well this scoop's load heaps (terrain.heap at the start)
    inflow_noise: float = 1.0  # how readily material enters this scoop (terrain.inflow at the start)
    entered: list = field(default_factory=list)  # arrays of grain indices that entered the bowl, in order
    grain_drop: tuple | None = None  # (tip xy (2,), heading (2,)) where the last grain entered
    resumable: bool = False  # a scoop just ended: meeting the soil again goes on with it
    pushed: np.ndarray = field(default_factory=lambda: np.zeros(N_MAT))  # m^3 per material shoved
    # aside by the blade, not yet put down beside the cut
    lock: float = 0.0  # largest interlocking term of this scoop so far (jammed grains stay jammed)


@dataclass(frozen=True)
class Footprint:
    """Where the bowl is over the grid this step (the footprint stage's result).

    win: the grid window (rows, columns) around the bowl; the arrays are the window's shape
    (h, w). foot: cells whose vertical line meets the bowl's opening; zb: m, height of the bowl
    bottom over each cell (floored at the tray floor); ztop: m, height of the wall tops over each
    cell; below: footprint cells whose surface stands above the bowl bottom (the soil to sweep).
    M (2, 2), det: the tool rotation's tray-plane block and its determinant (bowl coordinates);
    heading: (2,) unit drag direction; depth: m, the edge's depth below the surface just ahead
    (negative above it).
    """

    win: tuple[slice, slice]
    foot: np.ndarray
    zb: np.ndarray
    ztop: np.ndarray
    below: np.ndarray
    M: np.ndarray
    det: float
    heading: np.ndarray
    depth: float

    @property
    def engaged(self) -> bool:
        """The bowl sweeps soil or its edge is below the ground ahead."""
        return bool(self.below.any()) or self.depth > 0.0


class SoilModel:
    """The soil of one terrain; call step() once per physics step with the scoop pose.

    params: the model's constants (default: SOIL_PARAMS).
    """

    def __init__(self, terrain: Terrain, params: SoilParams = SOIL_PARAMS) -> None:
        self.terrain = terrain
        self.params = params
        self.state = SoilState()
        self.events: list[ScoopEvent] = []
        t = terrain
        self._X, self._Y = np.meshgrid(t.xs, t.ys)
        # (N_MAT,) bool, stones: grains at least stone_width_fraction of the scoop's width
        self._stone = _PROP["grain_size"] >= params.stone_width_fraction * SCOOP_WIDTH

    # ------------------------------------------------------------------ the step
    def step(self, p: np.ndarray, R: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Advance the soil by one physics step with the scoop tip at p (3,), rotation R (3x3).

        Returns the soil's force on the scoop (3,) N in the tray frame, the load's weight
        included, and its point of application (3,). Finished scoops are appended to `events`.
        """
        st = self.state
        st.steps += 1
        self._leave_tray(p)
        win = self._window(p, R)
        point = p + R @ np.array(self.params.idle_force_point)
        fp = self._footprint(p, R, win)
        if fp is None:  # no bowl coordinates here: out of the soil
            return self._spill_free(p, R, point, None, win)
        if not fp.engaged:
            if st.in_scoop and not self._clear(p, R):
                st.anchor = None  # in its own hole, not touching: no force, the scoop goes on
                st.last_tip = None
                return np.zeros(3) + self._content_weight(), point
            return self._spill_free(p, R, point, fp.foot, fp.win)
        if not st.in_scoop:
            self._begin(p)
        self._grow_window(fp.win)
        mp, rise, lock = self._interlock(p, R, max(fp.depth, 0.0))
        # force chains that formed once the blade met confined grains persist while the blade
        # keeps loading them (jamming is hysteretic): the closing turn does not unjam them, so
        # inflow follows the strongest interlocking of this scoop so far
        st.lock = max(st.lock, lock)
        swept = self._capture(p, fp, self._inflow())
        self._spill_over(p, R, fp)
        if st.steps % self.params.flank_period == 0:
            self._plough(p, R, fp)
            self._side_slide(fp)
        return self._resist(p, R, dt, fp, swept, mp, rise, lock)

    # ------------------------------------------------------------------ stages
    def _leave_tray(self, p: np.ndarray) -> None:
        """A bowl out of a scoop that rose resume_rise (m) above the tray's walls left the tray.

        Reads p (3,) m and state.in_scoop; clears state.resumable (the next contact starts a
        new scoop rather than going on with the last one).
        """
        st = self.state
        if st.resumable and not st.in_scoop and p[2] > MAX_ELEVATION + self.params.resume_rise:
            st.resumable = False  # the bowl left the tray (e.g. to the measuring pose)

    def _footprint(self, p: np.ndarray, R: np.ndarray, win: tuple[slice, slice]) -> Footprint | None:
        """Where the bowl with its tip at p (3,) m and rotation R (3x3) is over the grid window `win`.

        Reads terrain.height; writes nothing. Returns None where the window is empty (the bowl
        is beyond the grid) or the opening is edge-on from above (no bowl coordinates): then the
        bowl counts as out of the soil.
        """
        P = self.params
        t = self.terrain
        if win[0].stop <= win[0].start or win[1].stop <= win[1].start:
            return None
        H = t.height[win]
        X, Y = self._X[win], self._Y[win]
        # bowl coordinates (a, b) on the opening plane straight above/below each cell
        M = R[:2, :2]
        det = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
        if abs(det) < P.min_plane_det:
            return None
        dxw, dyw = X - p[0], Y - p[1]
        a = (M[1, 1] * dxw - M[0, 1] * dyw) / det
        b = (-M[1, 0] * dxw + M[0, 0] * dyw) / det
        foot = (a >= -bowl.L) & (a <= 0.0) & (np.abs(b) <= bowl.W / 2)
        zplane = p[2] + R[2, 0] * a + R[2, 1] * b
        zb = np.maximum(zplane + bowl.bottom_z(a) * R[2, 2], 0.0)
        ztop = zplane + bowl.WALL * R[2, 2]
        below = foot & (H > zb + P.sweep_tolerance)
        heading = self._heading(R)
        ahead = p[:2] + P.depth_probe_ahead * heading
        h_ahead = float(t.surface_height(ahead[0], ahead[1]))
        return Footprint(win, foot, zb, ztop, below, M, det, heading, h_ahead - p[2])

    def _grow_window(self, win: tuple[slice, slice]) -> None:
        """state.window becomes the smallest grid window holding it and `win` (the region the
        scoop touched, which settles at the scoop's end)."""
        st = self.state
        st.window = (
            (
                slice(min(st.window[0].start, win[0].start), max(st.window[0].stop, win[0].stop)),
                slice(min(st.window[1].start, win[1].start), max(st.window[1].stop, win[1].stop)),
            )
            if st.window is not None
            else win
        )

    def _inflow(self) -> np.ndarray:
        """(N_MAT,) share of the swept soil of each material that enters the bowl.

        Reads state.inflow_noise and state.lock: interlocked grains resist flowing in (that
        share is pushed ahead of the blade), except stones, which as wide as the opening are
        caught or pushed on their own (force chains need many grains across the opening).
        """
        st = self.state
        return self.params.capture_efficiency * st.inflow_noise / np.where(self._stone, 1.0, 1.0 + st.lock)

    def _capture(self, p: np.ndarray, fp: Footprint, inflow: np.ndarray) -> int:
        """The bowl takes the soil above its bottom in its footprint.

        Reads the terrain's layers at the swept cells (fp.below) and inflow (N_MAT,). Writes:
        terrain.height of the swept cells of scoopable material down to the bowl bottom (or to
        a sheet under a scoopable top); state.content += the swept volumes (m^3 per material)
        x inflow and state.pushed += the rest; the grains in the swept soil (_meet_grains).
        The swept volume leaves the height field exactly: content + pushed grow by it.
        Returns the number of swept cells (scoopable or not: the bowl bottom cuts them).
        """
        t = self.terrain
        st = self.state
        win = fp.win
        H = t.height[win]
        zb = fp.zb
        iy0, ix0 = win[0].start, win[1].start
        cy, cx = np.nonzero(fp.below)
        if cy.size:
            giy, gix = cy + iy0, cx + ix0
            zlo, zhi = zb[cy, cx], H[cy, cx]
            zi = t.interface[giy, gix]
            surf_mat = np.where(
                zhi <= zi + self.params.interface_tolerance, t.lower[giy, gix], t.upper_a[giy, gix]
            )
            ok = _SCOOPABLE[surf_mat]
            if ok.any():
                # a scoopable top over an unscoopable lower layer (material lying on a sheet)
                # is taken down to the sheet
                zlo = np.where(_SCOOPABLE[t.lower[giy, gix]], zlo, np.maximum(zlo, zi))
                vols = t.material_volumes(giy[ok], gix[ok], zlo[ok], zhi[ok])
                st.content += vols * inflow
                st.pushed += vols * (1.0 - inflow)
                self._meet_grains(
                    p, fp.M, fp.det, fp.heading, win, giy[ok], gix[ok], zlo[ok], zhi[ok], inflow
                )
                H[cy[ok], cx[ok]] = np.minimum(zlo[ok], zhi[ok])
        return int(cy.size)

    def _spill_over(self, p: np.ndarray, R: np.ndarray, fp: Footprint) -> None:
        """Spill what the bowl at p (3,) m, R (3x3) cannot hold, buried rim points sealed by the
        pre-scoop surface. Reads state.content; writes state.content and the terrain (_spill)."""
        cap, rim = self.capacity(R, p, sealed=True)
        self._spill(cap, rim, fp.foot, fp.win)

    def _plough(self, p: np.ndarray, R: np.ndarray, fp: Footprint) -> None:
        """Put the soil the blade pushed aside (state.pushed, m^3 per material) down on both flanks
        of the blade, half each, flank_clearance beyond the side walls beside the front of the
        bowl (p (3,) m, R (3x3)), as a plough leaves its spoil; state.pushed becomes 0."""
        st = self.state
        P = self.params
        if st.pushed.sum() > 0.0:
            heading = fp.heading
            side = np.array([-heading[1], heading[0], 0.0]) * (bowl.W / 2 + P.flank_clearance)
            mid = p + R @ np.array([-P.flank_back * bowl.L, 0.0, 0.0])
            self._deposit(mid + side, 0.5 * st.pushed, fp.foot, fp.win)
            self._deposit(mid - side, 0.5 * st.pushed, fp.foot, fp.win)
            st.pushed[:] = 0.0

    def _side_slide(self, fp: Footprint) -> None:
        """The soil next to the bowl slides at its angle of repose; what slides onto the footprint
        above the wall tops (fp.ztop, m) falls into the bowl.

        Reads the exposed material of the footprint's cells (the ring's mix); writes
        terrain.height in fp.win (relaxation, footprint frozen) and, of the sunk volume (m^3),
        state.content += sunk / (1 + state.lock) and state.pushed += the rest, both split over
        the materials by the footprint's exposed cells: content + pushed grow by what left the
        height field.
        """
        t = self.terrain
        st = self.state
        foot, win = fp.foot, fp.win
        ring_ids = t.surface_material(win)[0][foot]
        sunk = t.relax(
            iterations=self.params.side_slide_iterations, window=win, frozen=foot, sink_height=fp.ztop
        )
        if sunk > 0 and ring_ids.size:
            # grains held in force chains around a jammed blade do not avalanche into the
            # bowl: that share stays beside the cut (put down with the pushed material)
            into = sunk / (1.0 + st.lock)
            ids, counts = np.unique(ring_ids, return_counts=True)
            st.content[ids] += into * counts / counts.sum()
            st.pushed[ids] += (sunk - into) * counts / counts.sum()

    def _resist(
        self,
        p: np.ndarray,
        R: np.ndarray,
        dt: float,
        fp: Footprint,
        swept: int,
        mp: dict[str, float],
        rise: float,
        lock: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The soil's force on the bowl at p (3,) m, R (3x3) after dt (s).

        Reads fp.depth (m), swept (cells swept this step), the tip's soil mp, the rise ahead (m)
        and the interlocking term lock. Writes state.reached_depth, state.peak_force and the
        contact's state (anchor, last_tip, stall_time; cleared where the bowl does not touch).
        Returns the force (3,) N in the tray frame with the load's weight, and its point (3,) m:
        the centre of the buried part of the bowl.
        """
        st = self.state
        hs_tip = float(self._seal(np.array(p[0]), np.array(p[1])))
        st.reached_depth = max(st.reached_depth, hs_tip - p[2])
        d = max(fp.depth, 0.0)
        pitch = math.asin(min(max(-float(R[2, 0]), -1.0), 1.0))
        buried = self._buried_length(d, pitch)
        point = p + R @ np.array([-0.5 * buried, 0.0, -0.5 * bowl.LIP])
        if d > 0.0 or swept:
            force = self._contact_force(
                p, R, max(d, self.params.min_contact_depth), pitch, dt, mp, rise, lock
            )
        else:
            force = np.zeros(3)
            st.anchor = None
            st.last_tip = None
        st.peak_force = max(st.peak_force, float(np.linalg.norm(force)))
        return force + self._content_weight(), point

    # ------------------------------------------------------------------ helpers
    def _heading(self, R: np.ndarray) -> np.ndarray:
        """Unit vector (2,) of the tool's x axis (the drag direction) in the tray plane."""
        return R[:2, 0] / max(float(np.linalg.norm(R[:2, 0])), self.params.norm_floor)

    def _buried_length(self, d: float, pitch: float) -> float:
        """Length (m) of the bowl in the soil at depth d (m) and pitch (rad), at most the bowl's."""
        return min(bowl.L, d / max(math.sin(abs(pitch)), self.params.min_buried_sin))

    def _seal(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Pre-scoop surface height (m) at tray points x, y (-inf before any scoop)."""
        hs = self.state.h_start
        if hs is None:
            return np.full(np.shape(x), -np.inf)
        saved = self.terrain.height
        self.terrain.height = hs
        try:
            return self.terrain.surface_height(x, y)
        finally:
            self.terrain.height = saved

    def _window(self, p: np.ndarray, R: np.ndarray) -> tuple[slice, slice]:
        """Grid window (rows, columns) around the bowl outline at p (3,) m, R (3x3), clipped to the grid."""
        t = self.terrain
        margin = self.params.window_margin
        pts = bowl.OUTLINE @ R.T + p
        ix0 = int(np.floor((pts[:, 0].min() + t.size[0] / 2) / t.dx)) - margin
        ix1 = int(np.ceil((pts[:, 0].max() + t.size[0] / 2) / t.dx)) + margin + 1
        iy0 = int(np.floor((pts[:, 1].min() + t.size[1] / 2) / t.dy)) - margin
        iy1 = int(np.ceil((pts[:, 1].max() + t.size[1] / 2) / t.dy)) + margin + 1
        return slice(max(iy0, 0), max(min(iy1, t.ny), 0)), slice(max(ix0, 0), max(min(ix1, t.nx), 0))

    def _material_at(self, p: np.ndarray) -> dict[str, float]:
        """The soil's properties at the grid point nearest p (3,) m: the lower layer's below the
        interface, else the upper mixture's (fraction-weighted), the hidden packing, the share of
        stones ("stone") and of unscoopable sheet ("sheet")."""
        t = self.terrain
        iy, ix = t.index_of(p[0], p[1])
        iy, ix = int(iy), int(ix)
        if p[2] < t.interface[iy, ix]:
            w = np.zeros(N_MAT)
            w[t.lower[iy, ix]] = 1.0
        else:
            w = np.zeros(N_MAT)
            f = t.upper_frac[iy, ix]
            w[t.upper_a[iy, ix]] += f
            w[t.upper_b[iy, ix]] += 1.0 - f
        out = {k: float(w @ v) for k, v in _PROP.items()}
        out["packing"] = float(t.packing[iy, ix])
        out["stone"] = float(w @ self._stone)
        out["sheet"] = float(w @ ~_SCOOPABLE)
        return out

    def _deposit(self, at: np.ndarray, volumes: np.ndarray, exclude: np.ndarray | None, win) -> None:
        """Put `volumes` (N_MAT,) m^3 of material on the cells within deposit_radius of `at` (3,) m,
        not on `exclude` (bool, the shape of grid window `win`: the bowl's footprint) where there
        is room beside it; nothing where `at` is outside the tray (spilled over its wall)."""
        t = self.terrain
        volume = float(volumes.sum())
        if volume <= 0.0:
            return
        if abs(at[0]) > t.size[0] / 2 or abs(at[1]) > t.size[1] / 2:
            return  # spilled outside the tray
        r = self.params.deposit_radius
        cy, cx = t.index_of(at[0], at[1])
        ys = slice(max(int(cy) - r, 0), min(int(cy) + r + 1, t.ny))
        xs = slice(max(int(cx) - r, 0), min(int(cx) + r + 1, t.nx))
        d2 = (self._X[ys, xs] - at[0]) ** 2 + (self._Y[ys, xs] - at[1]) ** 2
        mask = d2 <= (r * t.dx) ** 2
        if exclude is not None:  # not onto the bowl's own footprint when there is room beside it
            full = np.zeros((t.ny, t.nx), dtype=bool)
            full[win] = exclude
            if (mask & ~full[ys, xs]).any():
                mask &= ~full[ys, xs]
        n = int(mask.sum())
        if n == 0:
            return
        t.deposit((ys, xs), mask, volume / (n * t.cell_area), volumes)

    def _meet_grains(
        self,
        p: np.ndarray,
        M: np.ndarray,
        det: float,
        heading: np.ndarray,
        win: tuple[slice, slice],
        iy: np.ndarray,
        ix: np.ndarray,
        z_lo: np.ndarray,
        z_hi: np.ndarray,
        inflow: np.ndarray,
    ) -> None:
        """The grains whose centres lie in the soil the bowl takes this step (cells iy, ix, column
        segments [z_lo, z_hi] m) enter the bowl or are shoved aside past the nearer side wall.

        M, det: the tool's rotation restricted to the tray plane and its determinant (bowl
        coordinates); inflow: (N_MAT,) share of the swept soil that enters, per material.
        Writes the grains (taken, or moved grain_side_clearance past the wall), state.entered
        (the indices that entered, appended) and state.grain_drop (p's xy and heading).
        """
        g = self.terrain.grains
        if g.n == 0:
            return
        met = g.in_segments(g.in_window(win), iy, ix, z_lo, z_hi, self.terrain.nx)
        if met.size == 0:
            return
        lateral = (-M[1, 0] * (g.x[met] - p[0]) + M[0, 0] * (g.y[met] - p[1])) / det
        inside = g.enters(met, lateral, inflow[g.mat[met]], bowl.W, self.params.grain_entry)
        g.take(met[inside])
        self.state.entered.append(met[inside])
        self.state.grain_drop = (p[:2].copy(), heading.copy())
        out = met[~inside]
        if out.size:
            left = np.array([-heading[1], heading[0]])
            sign = np.where(lateral[~inside] >= 0.0, 1.0, -1.0)
            distance = (
                bowl.W / 2 + 0.5 * g.d[out] + self.params.grain_side_clearance - np.abs(lateral[~inside])
            )
            g.push_aside(out, sign[:, None] * left[None, :], distance, self.terrain)

    def _drop_back(self, idx: np.ndarray) -> None:
        """Grains that entered the bowl but are not in its load (spilled, rolled off) lie again in
        front of the blade where the last grain entered."""
        g = self.terrain.grains
        if idx.size == 0 or self.state.grain_drop is None:
            return
        at, heading = self.state.grain_drop
        g.present[idx] = True
        g.x[idx], g.y[idx] = at[0], at[1]
        g.push_aside(
            idx,
            np.broadcast_to(heading, (idx.size, 2)),
            0.5 * g.d[idx] + self.params.grain_drop_clearance,
            self.terrain,
        )

    def _clear(self, p: np.ndarray, R: np.ndarray) -> bool:
        """Every outline point of the bowl at p (3,) m, R (3x3) stands clear_margin above the surface."""
        pts = bowl.OUTLINE @ R.T + p
        return bool(
            np.all(pts[:, 2] > self.terrain.surface_height(pts[:, 0], pts[:, 1]) + self.params.clear_margin)
        )

    def _content_weight(self) -> np.ndarray:
        """The load's weight (3,) N in the tray frame."""
        return np.array([0.0, 0.0, -self.params.gravity * float(self.state.content @ _PROP["bulk_density"])])

    def _interlock(self, p: np.ndarray, R: np.ndarray, d: float) -> tuple[dict[str, float], float, float]:
        """Soil parameters at the tip, rise of the ground ahead (m) and the interlocking term.

        Interlocking grows with the grain size relative to the scoop opening and where the
        blade meets rising ground (the grains ahead are confined): it raises the soil's
        strength and keeps grains from flowing into the bowl (jamming). d: m, the blade's depth.
        Reads the terrain and state.jam_noise; writes nothing.
        """
        P = self.params
        mp = self._material_at(p)
        heading = self._heading(R)
        s = np.linspace(P.lookahead_start, P.lookahead_end, P.lookahead_samples)
        hz = self.terrain.surface_height(p[0] + s * heading[0], p[1] + s * heading[1])
        rise = max(0.0, float(hz.max() - hz[0]))
        grain = mp["grain_size"]
        lock = (
            mp["interlock"]
            * P.interlock_gain
            * min(grain / SCOOP_WIDTH, 1.0)
            * (1.0 + P.jam_rise_gain * rise / max(d, P.jam_min_depth))
        )
        if not P.stone_interlock:
            lock *= 1.0 - mp["stone"]
        return mp, rise, lock * self.state.jam_noise

    def _strengths(
        self,
        p: np.ndarray,
        R: np.ndarray,
        d: float,
        pitch: float,
        mp: dict[str, float],
        rise: float,
        lock: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The soil's strength (N) against motion of the tool along +x, +y, +z and along -x, -y, -z.

        d: m, blade depth; pitch: rad; mp: the tip's soil; rise: m of rising ground ahead; lock:
        interlocking term. Reads state.content (surcharge of the load) and state.anchor (set:
        which way the arm drives the blade); writes nothing. Returns (caps_pos (3,), caps_neg (3,)).
        """
        P = self.params
        st = self.state
        gamma, phi, delta, c = (
            mp["bulk_density"],
            mp["friction_angle"],
            mp["wall_friction_angle"],
            mp["cohesion"],
        )
        # surcharge: rising ground ahead of the blade and the material already in the bowl
        fill = float(st.content.sum()) / (bowl.W * bowl.L)
        q = gamma * P.gravity * (P.rise_surcharge * rise + fill)
        rho = min(max(abs(pitch), P.rake_min), P.rake_max)
        width = SCOOP_WIDTH + P.side_width
        f_free = reece.cutting_force(width, d, rho, phi, delta, gamma, c, q) * mp["packing"]
        f_cut = f_free * (1.0 + lock)
        nq, nc = reece.bearing_factors(phi)
        bearing = (gamma * P.gravity * d * nq + c * nc) * mp["packing"]
        # A sheet's apparent cohesion stands for its bending stiffness: it resists a blade that
        # cuts into it or presses on it, not one that leaves it (pulled back or lifted out of
        # its cut along the sheet's edge, where nothing adheres): retreat strengths omit it.
        c_retreat = c if P.sheet_holds_retreat else c * (1.0 - mp["sheet"])
        f_retreat = (
            f_cut
            if c_retreat == c
            else reece.cutting_force(width, d, rho, phi, delta, gamma, c_retreat, q)
            * mp["packing"]
            * (1.0 + lock)
        )
        f_back = reece.cutting_force(
            width, min(d, bowl.LIP + bowl.WALL), math.pi / 2, phi, delta, gamma, c_retreat, 0.0
        )
        buried = self._buried_length(d, pitch)
        # how far the arm drives the blade forward into the bank ahead (1) rather than up or
        # back out of its cut (0): the cosine between the imposed displacement and the heading
        push = p - st.anchor
        ahead = float(push[:2] @ self._heading(R)) / max(float(np.linalg.norm(push)), P.norm_floor)
        into_bank = min(max(ahead / P.into_bank_span, 0.0), 1.0)
        caps_pos = np.array(  # strength against motion along +x, +y, +z of the tool
            [
                math.tan(delta) * f_cut + SCOOP_WIDTH * P.edge_thickness * bearing,
                P.lateral_share * f_cut,
                self._inner_face_strength(f_cut, f_free, into_bank, pitch, d, buried, mp, lock, c_retreat),
            ]
        )
        caps_neg = np.array(  # against motion along -x, -y, -z
            [
                f_back + P.back_friction_share * math.tan(delta) * f_retreat,
                P.lateral_share * f_cut,
                P.outer_bearing_share * SCOOP_WIDTH * buried * bearing,
            ]
        )
        return caps_pos, caps_neg

    def _contact_force(
        self,
        p: np.ndarray,
        R: np.ndarray,
        d: float,
        pitch: float,
        dt: float,
        mp: dict[str, float],
        rise: float,
        lock: float,
    ) -> np.ndarray:
        """The elasto-plastic soil contact's force (3,) N in the tray frame on the tip at p (3,) m.

        The soil's elastic range is tracked at the blade tip (a material point of the scoop):
        stiffness x (anchor - p) in the tool frame, with damping on its elastic part, clipped
        per tool axis to the strengths (_strengths). Writes state.anchor (where the clipped force
        would be unloaded: the soil yields), state.last_tip and state.stall_time (+dt while the
        blade is held at the strength hardly moving).
        """
        P = self.params
        st = self.state
        if st.anchor is None:
            st.anchor = p.copy()
        caps_pos, caps_neg = self._strengths(p, R, d, pitch, mp, rise, lock)
        f_loc = R.T @ (P.stiffness * (st.anchor - p))
        clipped = np.clip(f_loc, -caps_pos, caps_neg)
        yielding = np.abs(clipped - f_loc) > P.yield_tolerance
        st.anchor = p + R @ clipped / P.stiffness
        if st.last_tip is not None:
            v_loc = R.T @ (p - st.last_tip) / dt
            speed = float(np.linalg.norm(v_loc))
            # the damping of the elastic range is part of the soil's resistance: together they
            # never exceed its strength (a bowl grazing a grain's top at speed is not held by
            # the damping times its speed)
            clipped = np.clip(clipped - np.where(yielding, 0.0, P.damping * v_loc), -caps_pos, caps_neg)
            # a blade held at its full strength but hardly moving is stalled (jamming)
            if yielding.any() and speed < P.stall_speed and float(np.linalg.norm(clipped)) > P.stall_force:
                st.stall_time += dt
        st.last_tip = p.copy()
        return R @ clipped

    def _inner_face_strength(
        self,
        f_cut: float,
        f_free: float,
        into_bank: float,
        pitch: float,
        d: float,
        buried: float,
        mp: dict[str, float],
        lock: float,
        c_retreat: float,
    ) -> float:
        """Strength (N) against motion along the opening's normal (+z of the tool).

        The inner face cuts only soil it faces. Soil above the bowl's footprint has been
        taken (the capture stage), so what it can meet is the bank ahead of the
        cutting edge, and only while the opening faces forward (a pitch of at least the
        cutting model's smallest rake angle) and the arm drives the blade into that bank
        (``into_bank`` 1; e.g. the closing turn, whose edge moves forward and up): then it
        cuts the bank (``f_cut``, jammed grains included). A scoop that the arm lifts up or
        pulls back out of its own cut (``into_bank`` 0), or whose opening faces up (closed),
        slides past the bank beside the edge: the soil resists by friction on the buried faces,
        the earth pressure at rest (``1 - sin(phi)``) times the wall friction, raised by grains
        wedged between blade and bank, at most the unjammed cutting force ``f_free``. Force
        chains of jammed grains resist the blade moving into the confined grains, not away
        from them: a jammed scoop that the arm lifts out is not held. Between the regimes the
        strengths blend. c_retreat: Pa, the cohesion that acts on faces sliding out of the cut
        (a sheet's is 0, see _strengths).
        """
        P = self.params
        gamma, phi, delta = mp["bulk_density"], mp["friction_angle"], mp["wall_friction_angle"]
        k0 = 1.0 - math.sin(phi)  # Jaky's earth pressure at rest
        area = (SCOOP_WIDTH + 2.0 * buried) * d  # the edge and the two side walls in the soil
        normal = (k0 * 0.5 * P.gravity * gamma * d + c_retreat) * area  # mean pressure over the depth
        slide = min(math.tan(delta) * normal * (1.0 + lock) * mp["packing"], f_free)
        facing = min(max(math.sin(pitch) / math.sin(P.rake_min), 0.0), 1.0) * into_bank
        return facing * f_cut + (1.0 - facing) * slide

    def capacity(self, R: np.ndarray, p: np.ndarray, sealed: bool = False) -> tuple[float, np.ndarray]:
        """What the bowl holds at this pose (m^3) and where it spills (3,), heap included.

        Above the struck level the held material heaps at its angle of repose over the
        opening; how well it heaps varies from scoop to scoop (grain arrangement).
        """
        cap, rim = bowl.capacity(R, p, self._seal if sealed else None)
        content = self.state.content
        total = float(content.sum())
        if total > 0.0:
            tan_r = float(content @ _TAN_REPOSE) / total
            cap += (
                self.params.heap_factor * bowl.W * bowl.L * min(bowl.W, bowl.L) / 2 * tan_r * self.state.heap
            )
        return cap, rim

    def _spill(self, cap: float, rim: np.ndarray, foot: np.ndarray | None, win) -> None:
        """Pour what exceeds `cap` (m^3) out at `rim` (3,). Stones (half the opening or wider) are
        held whole between the walls and do not pour out: the rest of the load does, each
        material in proportion to its share of it. Writes state.content and the terrain
        (_deposit; foot, win as there)."""
        st = self.state
        total = float(st.content.sum())
        if total > cap + self.params.spill_tolerance:
            loose = np.where(self._stone, 0.0, st.content)
            n = float(loose.sum())
            if n <= 0.0:
                return
            excess = loose * min(1.0, (total - cap) / n)
            st.content -= excess
            self._deposit(rim, excess, foot, win)

    def _spill_free(
        self, p: np.ndarray, R: np.ndarray, point: np.ndarray, foot: np.ndarray | None, win
    ) -> tuple[np.ndarray, np.ndarray]:
        """The bowl is out of the soil: end the scoop if one was going on; spill above capacity.

        Returns no soil force, only the load's weight (3,) N, at `point` (3,) m.
        """
        st = self.state
        if st.in_scoop:
            self._end()
        if st.content.sum() > 0:
            cap, rim = self.capacity(R, p)
            self._spill(cap, rim, foot, win)
        st.anchor = None
        st.last_tip = None
        return np.zeros(3) + self._content_weight(), point

    def finish(self) -> None:
        """End the scoop in progress, if any (the caller knows the scoop is out of the soil)."""
        if self.state.in_scoop:
            self._end()

    def new_scoop(self) -> None:
        """The load of the last scoop was delivered (the bowl is empty): the next contact with the
        soil starts a new scoop."""
        self.state.resumable = False
        self.state.content[:] = 0.0

    def _begin(self, p: np.ndarray) -> None:
        """The blade meets the soil with its tip at p (3,).

        Right after a scoop ended (the bowl came clear of the surface but has not left the tray,
        resume_rise above its walls, since, nor was a new scoop announced) this is the same scoop
        going on: its load, grains and records are kept. Otherwise a new scoop starts: the previous
        sample was delivered, and the hidden fields are read where this one starts.
        """
        st = self.state
        t = self.terrain
        st.in_scoop = True
        st.anchor = None
        st.last_tip = None
        if st.resumable:
            return
        st.content[:] = 0.0  # the previous sample was delivered
        st.h_start = self.terrain.height.copy()
        st.reached_depth = 0.0
        st.peak_force = 0.0
        st.stall_time = 0.0
        st.lock = 0.0
        iy, ix = t.index_of(p[0], p[1])
        st.jam_noise = float(t.jamming[iy, ix])
        st.heap = float(t.heap[iy, ix])
        st.inflow_noise = float(t.inflow[iy, ix])
        st.window = None
        st.entered = []
        st.grain_drop = None
        st.pushed[:] = 0.0  # what a blade still pushed when it left the soil fell back into its cut
        st.steps = 0  # the stages that run every few steps count from the scoop's own start

    def _end(self) -> None:
        """The bowl left the soil: count the grains, press the load, let the soil settle, record."""
        st = self.state
        st.in_scoop = False
        st.resumable = True
        self._count_grains()
        self._press()
        self._settle()
        self.events.append(
            ScoopEvent(
                st.content.copy(),
                float(max(st.reached_depth, 0.0)),
                st.peak_force,
                st.stall_time > self.params.jam_time,
            )
        )

    def _count_grains(self) -> None:
        """Coarse materials: the bowl holds the whole grains that entered it.

        In the order they entered, as far as its load of that material (after spills) reaches:
        a last grain counts if at least grain_keep_fraction of it is in the load; a stone counts
        whole if any of its material is left in the bowl. Writes state.content of the coarse
        materials (m^3: the kept grains' bulk volume, at most the bowl's), state.entered (the
        kept grains) and the grains not kept (back in front of the blade, _drop_back).
        """
        st = self.state
        content = st.content
        entered = np.concatenate(st.entered) if st.entered else np.zeros(0, dtype=int)
        grains = self.terrain.grains
        held: list[np.ndarray] = []
        for mid in np.nonzero(COARSE)[0]:
            mine = entered[grains.mat[entered] == mid]
            if content[mid] <= 0.0 and mine.size == 0:
                continue
            vg = bulk_volume(grains.d[mine])
            left = float(content[mid])
            kept = 0.0
            n_kept = 0
            for v in vg:
                if left <= 0.0 or (not self._stone[mid] and left < self.params.grain_keep_fraction * v):
                    break
                left -= v
                kept += v
                n_kept += 1
            content[mid] = min(kept, bowl.VOLUME)
            self._drop_back(mine[n_kept:])
            held.append(mine[:n_kept])
        st.entered = held  # a scoop that goes on counts these again with what it takes next

    def _press(self) -> None:
        """Compressible material is pressed by the blade, harder for larger forces: state.content
        (m^3 per material) shrinks by compressibility x press_max x min(1, peak force / press_force)."""
        P = self.params
        press = P.press_max * min(1.0, self.state.peak_force / P.press_force)
        self.state.content *= 1.0 - _PROP["compressibility"] * press

    def _settle(self) -> None:
        """The region the scoop touched (state.window) and settle_margin cells around it relax
        (terrain.height; mass conserved), and the grains left hanging there drop onto the surface."""
        st = self.state
        if st.window is not None:
            t = self.terrain
            m = self.params.settle_margin
            w = st.window
            region = (
                slice(max(w[0].start - m, 0), min(w[0].stop + m, t.ny)),
                slice(max(w[1].start - m, 0), min(w[1].stop + m, t.nx)),
            )
            t.relax(iterations=self.params.settle_iterations, window=region)
            t.grains.settle(t.height, region)
