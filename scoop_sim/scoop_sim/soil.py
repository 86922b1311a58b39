"""Reduced-order soil model coupled to the physics at every step.

Each step, given the scoop's pose, it
1. captures the material the bowl sweeps: soil above the bowl bottom inside the bowl's
   footprint leaves the height field and enters the scoop (not for unscoopable sheets);
2. spills what exceeds the bowl's capacity at the lowest open rim point (rim points under
   the pre-scoop surface are sealed by the soil);
3. lets the soil next to the bowl slide at its angle of repose, grains that fall over the
   walls land in the scoop (every few steps);
4. returns the soil's resistive force on the scoop: an elasto-plastic contact whose
   strength per direction of the tool frame comes from Reece's earth-moving equation
   (cutting with the inner face), bearing capacity (pressing with the outer face), blade
   friction and edge bearing (slicing along the blade), raised by grain interlocking for
   coarse angular grains (more where the blade meets rising ground: jamming) and by the
   hidden packing field.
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
from scoop_sim.terrain import MAX_ELEVATION, Terrain

G = 9.81
N_MAT = len(MATERIAL_NAMES)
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
# fraction of the material the bowl sweeps that climbs into it; the rest flows around the
# blade and over the side walls and is left beside the cut (observed for hand scoops in dry
# sand: roughly half of the swept volume ends up in the bowl)
CAPTURE_EFFICIENCY = 0.55
HEAP_FACTOR = 0.3  # heaped volume over the opening relative to a full repose-angle gable
_SCOOPABLE = np.array([MATERIALS[n].scoopable for n in MATERIAL_NAMES])
# stones at least half as wide as the scoop: counted whole and not held back by jamming
_STONE = _PROP["grain_size"] >= 0.5 * SCOOP_WIDTH
SOIL_STIFFNESS = 2.0e4  # N/m, elastic range of the soil contact before it yields (mm scale)
SOIL_DAMPING = 30.0  # N s/m, on the elastic part
EDGE_THICKNESS = 0.003  # m, blade edge
SIDE_WIDTH = 0.01  # m, extra cutting width of the two side walls
RESUME_RISE = 0.05  # m: a bowl that rose this far above the tray's walls after a scoop has left it
RAKE_MIN = math.radians(10)  # smallest rake angle of the inner face's cutting (Reece) model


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


def _heading(R: np.ndarray) -> np.ndarray:
    """Unit vector (2,) of the tool's x axis (the drag direction) in the tray plane."""
    return R[:2, 0] / max(float(np.linalg.norm(R[:2, 0])), 1e-9)


def _buried_length(d: float, pitch: float) -> float:
    """Length (m) of the bowl in the soil at depth d (m) and pitch (rad), at most the bowl's."""
    return min(bowl.L, d / max(math.sin(abs(pitch)), 0.3))


@dataclass
class SoilState:
    content: np.ndarray = field(default_factory=lambda: np.zeros(N_MAT))  # m^3 in the scoop
    in_scoop: bool = False
    h_start: np.ndarray | None = None
    anchor: np.ndarray | None = None
    last_tip: np.ndarray | None = None
    reached_depth: float = 0.0
    peak_force: float = 0.0
    stall_time: float = 0.0
    jam_noise: float = 1.0  # hidden jamming propensity where this scoop started (terrain.jamming)
    steps: int = 0
    window: tuple[slice, slice] | None = None  # grid region the scoop touched
    heap: float = 0.75  # 0..1, how well this scoop's load heaps (terrain.heap at the start)
    inflow_noise: float = 1.0  # how readily material enters this scoop (terrain.inflow at the start)
    entered: list = field(default_factory=list)  # arrays of grain indices that entered the bowl, in order
    grain_drop: tuple | None = None  # (tip xy (2,), heading (2,)) where the last grain entered
    resumable: bool = False  # a scoop just ended: meeting the soil again goes on with it
    pushed: np.ndarray = field(default_factory=lambda: np.zeros(N_MAT))  # m^3 per material shoved
    # aside by the blade, not yet put down beside the cut
    lock: float = 0.0  # largest interlocking term of this scoop so far (jammed grains stay jammed)


class SoilModel:
    """The soil of one terrain; call step() once per physics step with the scoop pose."""

    def __init__(self, terrain: Terrain) -> None:
        self.terrain = terrain
        self.state = SoilState()
        self.events: list[ScoopEvent] = []
        t = terrain
        self._X, self._Y = np.meshgrid(t.xs, t.ys)

    # ------------------------------------------------------------------ helpers
    def _seal(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        hs = self.state.h_start
        if hs is None:
            return np.full(np.shape(x), -np.inf)
        saved = self.terrain.height
        self.terrain.height = hs
        try:
            return self.terrain.surface_height(x, y)
        finally:
            self.terrain.height = saved

    def _window(self, p: np.ndarray, R: np.ndarray, margin: int = 3) -> tuple[slice, slice]:
        t = self.terrain
        pts = bowl.OUTLINE @ R.T + p
        ix0 = int(np.floor((pts[:, 0].min() + t.size[0] / 2) / t.dx)) - margin
        ix1 = int(np.ceil((pts[:, 0].max() + t.size[0] / 2) / t.dx)) + margin + 1
        iy0 = int(np.floor((pts[:, 1].min() + t.size[1] / 2) / t.dy)) - margin
        iy1 = int(np.ceil((pts[:, 1].max() + t.size[1] / 2) / t.dy)) + margin + 1
        return slice(max(iy0, 0), max(min(iy1, t.ny), 0)), slice(max(ix0, 0), max(min(ix1, t.nx), 0))

    def _params_at(self, p: np.ndarray) -> dict[str, float]:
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
        return out

    def _deposit(self, at: np.ndarray, volumes: np.ndarray, exclude: np.ndarray | None, win) -> None:
        """Put `volumes` (N_MAT,) m^3 of material on the cells around `at` (outside the footprint)."""
        t = self.terrain
        volume = float(volumes.sum())
        if volume <= 0.0:
            return
        if abs(at[0]) > t.size[0] / 2 or abs(at[1]) > t.size[1] / 2:
            return  # spilled outside the tray
        r = 4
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

    # ------------------------------------------------------------------ the step
    def step(self, p: np.ndarray, R: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Advance the soil by one physics step with the scoop tip at p (3,), rotation R (3x3).

        Returns the soil's force on the scoop (3,) N in the tray frame and its point of
        application (3,). Finished scoops are appended to `events`.
        """
        st = self.state
        t = self.terrain
        st.steps += 1
        if st.resumable and not st.in_scoop and p[2] > MAX_ELEVATION + RESUME_RISE:
            st.resumable = False  # the bowl left the tray (e.g. to the measuring pose)
        win = self._window(p, R)
        force = np.zeros(3)
        point = p + R @ np.array([-0.06, 0.0, -0.01])
        if win[0].stop <= win[0].start or win[1].stop <= win[1].start:
            return self._spill_free(p, R, force, point, None, win)
        H = t.height[win]
        X, Y = self._X[win], self._Y[win]
        # bowl coordinates (a, b) on the opening plane straight above/below each cell
        M = R[:2, :2]
        det = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
        if abs(det) < 1e-3:
            return self._spill_free(p, R, force, point, None, win)
        dxw, dyw = X - p[0], Y - p[1]
        a = (M[1, 1] * dxw - M[0, 1] * dyw) / det
        b = (-M[1, 0] * dxw + M[0, 0] * dyw) / det
        foot = (a >= -bowl.L) & (a <= 0.0) & (np.abs(b) <= bowl.W / 2)
        zplane = p[2] + R[2, 0] * a + R[2, 1] * b
        zb = np.maximum(zplane + bowl.bottom_z(a) * R[2, 2], 0.0)
        ztop = zplane + bowl.WALL * R[2, 2]
        below = foot & (H > zb + 1e-5)
        heading = _heading(R)
        ahead = p[:2] + 0.01 * heading
        h_ahead = float(t.surface_height(ahead[0], ahead[1]))
        depth = h_ahead - p[2]
        engaged = bool(below.any()) or depth > 0.0
        if not engaged:
            if st.in_scoop and not self._clear(p, R):
                st.anchor = None  # in its own hole, not touching: no force, the scoop goes on
                st.last_tip = None
                return force + self._content_weight(), point
            return self._spill_free(p, R, force, point, foot, win)
        if not st.in_scoop:
            self._begin(p)
        st.window = (
            (
                slice(min(st.window[0].start, win[0].start), max(st.window[0].stop, win[0].stop)),
                slice(min(st.window[1].start, win[1].start), max(st.window[1].stop, win[1].stop)),
            )
            if st.window is not None
            else win
        )
        mp, rise, lock = self._interlock(p, R, max(depth, 0.0))
        # 1. capture; interlocked grains resist flowing in: that share is pushed ahead of the blade.
        # Force chains that formed once the blade met confined grains persist while the blade keeps
        # loading them (jamming is hysteretic): the closing turn does not unjam them, so inflow
        # follows the strongest interlocking of this scoop so far.
        st.lock = max(st.lock, lock)
        # per material; a stone as wide as the opening is caught or pushed on its own (force
        # chains need many grains across the opening), so jamming does not hold it back
        inflow = CAPTURE_EFFICIENCY * st.inflow_noise / np.where(_STONE, 1.0, 1.0 + st.lock)
        iy0, ix0 = win[0].start, win[1].start
        cy, cx = np.nonzero(below)
        if cy.size:
            giy, gix = cy + iy0, cx + ix0
            zlo, zhi = zb[cy, cx], H[cy, cx]
            zi = t.interface[giy, gix]
            surf_mat = np.where(zhi <= zi + 1e-4, t.lower[giy, gix], t.upper_a[giy, gix])
            ok = _SCOOPABLE[surf_mat]
            if ok.any():
                # a scoopable top over an unscoopable lower layer (material lying on a sheet)
                # is taken down to the sheet
                zlo = np.where(_SCOOPABLE[t.lower[giy, gix]], zlo, np.maximum(zlo, zi))
                vols = t.material_volumes(giy[ok], gix[ok], zlo[ok], zhi[ok])
                st.content += vols * inflow
                st.pushed += vols * (1.0 - inflow)
                self._meet_grains(p, M, det, heading, win, giy[ok], gix[ok], zlo[ok], zhi[ok], inflow)
                H[cy[ok], cx[ok]] = np.minimum(zlo[ok], zhi[ok])
        # 2. spill what the bowl cannot hold
        cap, rim = self.capacity(R, p, sealed=True)
        self._spill(cap, rim, foot, win)
        # 3. grains sliding next to the bowl, over the walls into it
        if st.pushed.sum() > 0.0 and st.steps % 4 == 0:  # left to both flanks of the blade, as by a plough
            side = np.array([-heading[1], heading[0], 0.0]) * (bowl.W / 2 + 0.025)
            mid = p + R @ np.array([-0.3 * bowl.L, 0.0, 0.0])
            self._deposit(mid + side, 0.5 * st.pushed, foot, win)
            self._deposit(mid - side, 0.5 * st.pushed, foot, win)
            st.pushed[:] = 0.0
        if st.steps % 4 == 0:
            ring_ids = t.surface_material(win)[0][foot]
            sunk = t.relax(iterations=1, window=win, frozen=foot, sink_height=ztop)
            if sunk > 0 and ring_ids.size:
                # grains held in force chains around a jammed blade do not avalanche into the
                # bowl: that share stays beside the cut (put down with the pushed material)
                into = sunk / (1.0 + st.lock)
                ids, counts = np.unique(ring_ids, return_counts=True)
                st.content[ids] += into * counts / counts.sum()
                st.pushed[ids] += (sunk - into) * counts / counts.sum()
        # 4. resistive force
        hs_tip = float(self._seal(np.array(p[0]), np.array(p[1])))
        st.reached_depth = max(st.reached_depth, hs_tip - p[2])
        d = max(depth, 0.0)
        pitch = math.asin(min(max(-float(R[2, 0]), -1.0), 1.0))
        buried = _buried_length(d, pitch)
        point = p + R @ np.array([-0.5 * buried, 0.0, -0.5 * bowl.LIP])
        if d > 0.0 or cy.size:
            force = self._contact_force(p, R, point, max(d, 0.002), pitch, dt, mp, rise, lock)
        else:
            st.anchor = None
            st.last_tip = None
        st.peak_force = max(st.peak_force, float(np.linalg.norm(force)))
        return force + self._content_weight(), point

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
        """
        g = self.terrain.grains
        if g.n == 0:
            return
        met = g.in_segments(g.in_window(win), iy, ix, z_lo, z_hi, self.terrain.nx)
        if met.size == 0:
            return
        lateral = (-M[1, 0] * (g.x[met] - p[0]) + M[0, 0] * (g.y[met] - p[1])) / det
        inside = g.enters(met, lateral, inflow[g.mat[met]], bowl.W)
        g.take(met[inside])
        self.state.entered.append(met[inside])
        self.state.grain_drop = (p[:2].copy(), heading.copy())
        out = met[~inside]
        if out.size:
            left = np.array([-heading[1], heading[0]])
            sign = np.where(lateral[~inside] >= 0.0, 1.0, -1.0)
            distance = bowl.W / 2 + 0.5 * g.d[out] + 0.005 - np.abs(lateral[~inside])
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
        g.push_aside(idx, np.broadcast_to(heading, (idx.size, 2)), 0.5 * g.d[idx] + 0.01, self.terrain)

    def _clear(self, p: np.ndarray, R: np.ndarray, margin: float = 0.005) -> bool:
        pts = bowl.OUTLINE @ R.T + p
        return bool(np.all(pts[:, 2] > self.terrain.surface_height(pts[:, 0], pts[:, 1]) + margin))

    def _content_weight(self) -> np.ndarray:
        return np.array([0.0, 0.0, -G * float(self.state.content @ _PROP["bulk_density"])])

    def _interlock(self, p: np.ndarray, R: np.ndarray, d: float) -> tuple[dict[str, float], float, float]:
        """Soil parameters at the tip, rise of the ground ahead (m) and the interlocking term.

        Interlocking grows with the grain size relative to the scoop opening and where the
        blade meets rising ground (the grains ahead are confined): it raises the soil's
        strength and keeps grains from flowing into the bowl (jamming).
        """
        mp = self._params_at(p)
        heading = _heading(R)
        s = np.linspace(0.01, 0.06, 6)
        hz = self.terrain.surface_height(p[0] + s * heading[0], p[1] + s * heading[1])
        rise = max(0.0, float(hz.max() - hz[0]))
        grain = mp["grain_size"]
        lock = mp["interlock"] * 10.0 * min(grain / SCOOP_WIDTH, 1.0) * (1.0 + 6.0 * rise / max(d, 0.01))
        return mp, rise, lock * self.state.jam_noise

    def _contact_force(
        self,
        p: np.ndarray,
        R: np.ndarray,
        point: np.ndarray,
        d: float,
        pitch: float,
        dt: float,
        mp: dict[str, float],
        rise: float,
        lock: float,
    ) -> np.ndarray:
        st = self.state
        gamma, phi, delta, c = (
            mp["bulk_density"],
            mp["friction_angle"],
            mp["wall_friction_angle"],
            mp["cohesion"],
        )
        # surcharge: rising ground ahead of the blade and the material already in the bowl
        fill = float(st.content.sum()) / (bowl.W * bowl.L)
        q = gamma * G * (0.5 * rise + fill)
        rho = min(max(abs(pitch), RAKE_MIN), math.radians(120))
        width = SCOOP_WIDTH + SIDE_WIDTH
        f_free = reece.cutting_force(width, d, rho, phi, delta, gamma, c, q) * mp["packing"]
        f_cut = f_free * (1.0 + lock)
        nq, nc = reece.bearing_factors(phi)
        bearing = (gamma * G * d * nq + c * nc) * mp["packing"]
        f_back = reece.cutting_force(
            width, min(d, bowl.LIP + bowl.WALL), math.pi / 2, phi, delta, gamma, c, 0.0
        )
        buried = _buried_length(d, pitch)
        if st.anchor is None:
            st.anchor = p.copy()
        # how far the arm drives the blade forward into the bank ahead (1) rather than up or
        # back out of its cut (0): the cosine between the imposed displacement and the heading
        push = p - st.anchor
        ahead = float(push[:2] @ _heading(R)) / max(float(np.linalg.norm(push)), 1e-9)
        into_bank = min(max(ahead / 0.3, 0.0), 1.0)
        caps_pos = np.array(  # strength against motion along +x, +y, +z of the tool
            [
                math.tan(delta) * f_cut + SCOOP_WIDTH * EDGE_THICKNESS * bearing,
                0.5 * f_cut,
                self._inner_face_strength(f_cut, f_free, into_bank, pitch, d, buried, mp, lock),
            ]
        )
        caps_neg = np.array(  # against motion along -x, -y, -z
            [
                f_back + 0.5 * math.tan(delta) * f_cut,
                0.5 * f_cut,
                0.3 * SCOOP_WIDTH * buried * bearing,
            ]
        )
        # the soil's elastic range is tracked at the blade tip (a material point of the scoop);
        # the force acts at the centre of the buried part
        f_loc = R.T @ (SOIL_STIFFNESS * (st.anchor - p))
        clipped = np.clip(f_loc, -caps_pos, caps_neg)
        yielding = np.abs(clipped - f_loc) > 1e-9
        st.anchor = p + R @ clipped / SOIL_STIFFNESS
        if st.last_tip is not None:
            v_loc = R.T @ (p - st.last_tip) / dt
            speed = float(np.linalg.norm(v_loc))
            # the damping of the elastic range is part of the soil's resistance: together they
            # never exceed its strength (a bowl grazing a grain's top at speed is not held by
            # 30 N s/m x its speed)
            clipped = np.clip(clipped - np.where(yielding, 0.0, SOIL_DAMPING * v_loc), -caps_pos, caps_neg)
            # a blade held at its full strength but hardly moving is stalled (jamming)
            if yielding.any() and speed < 0.01 and float(np.linalg.norm(clipped)) > 5.0:
                st.stall_time += dt
        st.last_tip = p.copy()
        return R @ clipped

    @staticmethod
    def _inner_face_strength(
        f_cut: float,
        f_free: float,
        into_bank: float,
        pitch: float,
        d: float,
        buried: float,
        mp: dict[str, float],
        lock: float,
    ) -> float:
        """Strength (N) against motion along the opening's normal (+z of the tool).

        The inner face cuts only soil it faces. Soil above the bowl's footprint has been
        taken (capture, step 1 of the step), so what it can meet is the bank ahead of the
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
        strengths blend.
        """
        gamma, phi, delta, c = (
            mp["bulk_density"],
            mp["friction_angle"],
            mp["wall_friction_angle"],
            mp["cohesion"],
        )
        k0 = 1.0 - math.sin(phi)
        area = (SCOOP_WIDTH + 2.0 * buried) * d  # the edge and the two side walls in the soil
        normal = (k0 * 0.5 * G * gamma * d + c) * area
        slide = min(math.tan(delta) * normal * (1.0 + lock) * mp["packing"], f_free)
        facing = min(max(math.sin(pitch) / math.sin(RAKE_MIN), 0.0), 1.0) * into_bank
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
            cap += HEAP_FACTOR * bowl.W * bowl.L * min(bowl.W, bowl.L) / 2 * tan_r * self.state.heap
        return cap, rim

    def _spill(self, cap: float, rim: np.ndarray, foot: np.ndarray | None, win) -> None:
        """Pour what exceeds `cap` (m^3) out at `rim` (3,). Stones (half the opening or wider) are
        held whole between the walls and do not pour out: the rest of the load does."""
        st = self.state
        total = float(st.content.sum())
        if total > cap + 1e-9:
            loose = np.where(_STONE, 0.0, st.content)
            n = float(loose.sum())
            if n <= 0.0:
                return
            excess = loose * min(1.0, (total - cap) / n)
            st.content -= excess
            self._deposit(rim, excess, foot, win)

    def _spill_free(self, p, R, force, point, foot, win) -> tuple[np.ndarray, np.ndarray]:
        """The bowl is out of the soil: end the scoop if one was going on; spill above capacity."""
        st = self.state
        if st.in_scoop:
            self._end()
        if st.content.sum() > 0:
            cap, rim = self.capacity(R, p)
            self._spill(cap, rim, foot, win)
        st.anchor = None
        st.last_tip = None
        return force + self._content_weight(), point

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
        RESUME_RISE above its walls, since, nor was a new scoop announced) this is the same scoop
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
        st = self.state
        st.in_scoop = False
        st.resumable = True
        content = st.content
        # coarse materials: the bowl holds the whole grains that entered it, in the order they
        # entered, as far as its load of that material (after spills) reaches: a last grain
        # counts if at least half of it is in the load; a stone (half the opening or wider)
        # counts whole if any of its material is left in the bowl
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
                if left <= 0.0 or (not _STONE[mid] and left < 0.5 * v):
                    break
                left -= v
                kept += v
                n_kept += 1
            content[mid] = min(kept, bowl.VOLUME)
            self._drop_back(mine[n_kept:])
            held.append(mine[:n_kept])
        st.entered = held  # a scoop that goes on counts these again with what it takes next
        # compressible material is pressed by the blade (harder for larger forces)
        press = 0.5 * min(1.0, st.peak_force / 20.0)
        content *= 1.0 - _PROP["compressibility"] * press
        if st.window is not None:  # the disturbed region and its surroundings settle
            t = self.terrain
            m = 12
            w = st.window
            region = (
                slice(max(w[0].start - m, 0), min(w[0].stop + m, t.ny)),
                slice(max(w[1].start - m, 0), min(w[1].stop + m, t.nx)),
            )
            t.relax(iterations=60, window=region)
            t.grains.settle(t.height, region)
        self.events.append(
            ScoopEvent(content.copy(), float(max(st.reached_depth, 0.0)), st.peak_force, st.stall_time > 0.2)
        )
