"""Coarse grains as objects lying in the terrain.

Materials whose grains are at least ``MIN_GRAIN`` (15 mm) across — Slate, Gravel, Paper Balls,
Shredded Cardboard, Mulch, Rock, Packing Peanuts, Bedding — are not a continuum at the scale of
an 8 cm scoop: what a scoop holds is a count of whole grains, and which grains it meets depends
on where they lie. Each such material's grains are placed once, when the terrain is made, on a
jittered 3D lattice filling the material's volume (one grain per bulk volume of a grain), each
with its own diameter and look. Grains at the surface raise the height field over their
footprint and are painted in the image where they lie, so the camera sees where the stones are.

A scoop takes the grains whose centres lie in the soil its bowl sweeps (``in_segments``); of
those, a grain enters the bowl only if it lies within the central band of the opening that the
inflow reaches and gets past the side walls (``enters``: it fits between them, or, by the
``centre`` rule, its centre lies inside the opening); the others are shoved aside by the
blade (``push_aside``). What the bowl keeps is counted in those whole grains (soil.py, the end
of a scoop). Grains whose support was dug away settle onto the new surface (``settle``).

Everything here is a property of the terrain: the same terrain seed gives the same grains, and
no random number is drawn while scooping.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from scoop_sim.materials import MATERIAL_NAMES, MATERIALS

MIN_GRAIN = 0.015  # m, materials with a typical grain at least this wide are counted in grains
PACKING_FRACTION = 0.6  # solid fraction of a random loose packing of grains
SIZE_LOW = 0.8  # the smallest grain of a material is SIZE_LOW x its typical size
EMBED = 0.5  # fraction of a surface grain's diameter sunk into the surface it lies on
_GRAIN_MIN = np.array([MATERIALS[n].grain_size for n in MATERIAL_NAMES])
_GRAIN_MAX = np.array([MATERIALS[n].grain_size_max for n in MATERIAL_NAMES])
# (N_MAT,) bool, materials counted in grains (not a sheet: one piece larger than the scoop)
COARSE = (_GRAIN_MIN >= MIN_GRAIN) & np.array([MATERIALS[n].scoopable for n in MATERIAL_NAMES])
_TAN_REPOSE = np.array([math.tan(MATERIALS[n].repose_angle) for n in MATERIAL_NAMES])
GRAIN_ENTRY_RULES: tuple[str, ...] = ("clear", "centre")  # how a grain gets past the side walls (enters)


def bulk_volume(d: np.ndarray | float) -> np.ndarray | float:
    """m^3 of bulk one grain of diameter d (m) occupies in a loose packing."""
    return math.pi / 6.0 * np.asarray(d) ** 3 / PACKING_FRACTION


@dataclass
class Grains:
    """The coarse grains of a terrain; arrays (N,), tray frame, m.

    x, y, z: centre; d: diameter; mat: material id; iy, ix: grid cell of the centre;
    alt: drawn in the material's second colour; shade: brightness factor of its colour;
    present: still lying in the terrain (False once taken into the scoop).
    """

    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    d: np.ndarray
    mat: np.ndarray
    iy: np.ndarray
    ix: np.ndarray
    alt: np.ndarray
    shade: np.ndarray
    present: np.ndarray
    version: int = 0  # bumped whenever a grain moves or leaves

    @classmethod
    def empty(cls) -> Grains:
        z = np.zeros(0)
        i = np.zeros(0, dtype=int)
        return cls(z, z, z, z, i, i, i, np.zeros(0, dtype=bool), z, np.zeros(0, dtype=bool))

    @property
    def n(self) -> int:
        return int(self.x.size)

    @classmethod
    def generate(cls, terrain, seed: int) -> Grains:
        """Grains of every coarse material of `terrain` (a built scoop_sim.terrain.Terrain).

        For each coarse material present, a lattice of spacing equal to the cube root of its mean
        grain's bulk volume spans the tray up to the highest surface; each site is jittered, gets
        a diameter uniform in [SIZE_LOW x grain_size, grain_size_max], and is kept where the
        terrain holds that material at the site (below the surface; in a Mixture, as many sites
        as the mixing fraction, chosen by a fixed per-site draw). A grain that reaches the
        surface belongs to the exposed material (a buried layer shows no grains through the one
        above it). Each material draws from its own stream of `seed`, so a material's grains lie
        the same whatever else is in the tray.
        """
        t = terrain
        ids = np.unique(np.concatenate([t.upper_a.ravel(), t.upper_b.ravel(), t.lower.ravel()]))
        parts = []
        top = float(t.height.max())
        for mid in ids:
            if not COARSE[mid]:
                continue
            rng = np.random.default_rng(np.random.SeedSequence([int(seed), 13, int(mid)]))
            lo, hi = SIZE_LOW * _GRAIN_MIN[mid], _GRAIN_MAX[mid]
            mean_cube = (hi**4 - lo**4) / (4.0 * (hi - lo))  # E[d^3] for d ~ U(lo, hi)
            s = float(bulk_volume(mean_cube ** (1.0 / 3.0))) ** (1.0 / 3.0)
            gx = np.arange(-t.size[0] / 2 + s / 2, t.size[0] / 2, s)
            gy = np.arange(-t.size[1] / 2 + s / 2, t.size[1] / 2, s)
            gz = np.arange(s / 2, top + s / 2, s)
            X, Y, Z = (a.ravel() for a in np.meshgrid(gx, gy, gz, indexing="ij"))
            n = X.size
            X = np.clip(X + rng.uniform(-0.45, 0.45, n) * s, -t.size[0] / 2, t.size[0] / 2)
            Y = np.clip(Y + rng.uniform(-0.45, 0.45, n) * s, -t.size[1] / 2, t.size[1] / 2)
            Z = Z + rng.uniform(-0.45, 0.45, n) * s
            d = rng.uniform(lo, hi, n)
            alt = rng.random(n) < 0.35
            shade = 1.0 + MATERIALS[MATERIAL_NAMES[mid]].colour_variation * np.clip(
                rng.standard_normal(n), -2.5, 2.5
            )
            pick = rng.random(n)
            iy, ix = t.index_of(X, Y)
            h = t.height[iy, ix]
            below_if = (Z < t.interface[iy, ix]) & (Z + 0.5 * d < h - 1e-3)
            f = t.upper_frac[iy, ix]
            here = np.where(
                below_if,
                t.lower[iy, ix] == mid,
                ((t.upper_a[iy, ix] == mid) & (pick < f)) | ((t.upper_b[iy, ix] == mid) & (pick >= f)),
            )
            keep = here & (Z < h) & (Z > 0.0)
            parts.append(
                (X[keep], Y[keep], Z[keep], d[keep], np.full(int(keep.sum()), mid), alt[keep], shade[keep])
            )
        if not parts:
            return cls.empty()
        x, y, z, d, mat, alt, shade = (np.concatenate(p) for p in zip(*parts, strict=True))
        iy, ix = t.index_of(x, y)
        return cls(x, y, z, d, mat.astype(int), iy, ix, alt, shade, np.ones(x.size, dtype=bool))

    # ------------------------------------------------------------------ queries
    def surface(self, height: np.ndarray) -> np.ndarray:
        """Indices of present grains whose top reaches the surface `height` (ny, nx) (visible)."""
        top = self.z + 0.5 * self.d
        return np.nonzero(self.present & (top >= height[self.iy, self.ix] - 1e-3))[0]

    def in_window(self, win: tuple[slice, slice]) -> np.ndarray:
        """Indices of present grains whose centre cell lies in the grid window `win`."""
        ys, xs = win
        return np.nonzero(
            self.present
            & (self.iy >= ys.start)
            & (self.iy < ys.stop)
            & (self.ix >= xs.start)
            & (self.ix < xs.stop)
        )[0]

    def in_segments(
        self,
        candidates: np.ndarray,
        iy: np.ndarray,
        ix: np.ndarray,
        z_lo: np.ndarray,
        z_hi: np.ndarray,
        nx: int,
    ) -> np.ndarray:
        """Of `candidates` (grain indices), those whose centre lies in a column segment
        [z_lo, z_hi] (m) of one of the cells (iy, ix) (arrays (K,)); nx: grid columns."""
        if candidates.size == 0 or iy.size == 0:
            return candidates[:0]
        key = iy * nx + ix
        order = np.argsort(key)
        skey = key[order]
        gkey = self.iy[candidates] * nx + self.ix[candidates]
        pos = np.clip(np.searchsorted(skey, gkey), 0, skey.size - 1)
        hit = skey[pos] == gkey
        seg = order[pos]
        z = self.z[candidates]
        inside = hit & (z >= z_lo[seg] - 1e-9) & (z <= z_hi[seg])
        return candidates[inside]

    def enters(
        self, idx: np.ndarray, lateral: np.ndarray, inflow: np.ndarray, width: float, rule: str = "clear"
    ) -> np.ndarray:
        """Which of the grains `idx` enter the bowl (bool (K,)).

        lateral: (K,) m, each grain's offset from the opening's centre line; inflow: (K,) the
        share of the swept soil that climbs into the bowl for each grain's material. A grain
        enters if it overlaps the central band of half-width inflow * width / 2 that flows into
        the bowl (its centre within d / 2 of the band) and gets past the side walls, by `rule`
        (GRAIN_ENTRY_RULES; SoilParams.grain_entry):

        - ``clear``: it fits between the walls where it lies (|lateral| <= (width - d) / 2); a
          grain the wall's edge meets is shoved aside;
        - ``centre``: it is narrower than the opening (d < width) and its centre lies within it
          (|lateral| <= width / 2): the wall's leading edge meets a grain it straddles on its
          outer part and turns it inward, into the bowl; one whose centre lies outside is
          turned outward. Under ``clear`` a 7 cm stone enters the 8 cm bowl only within 5 mm of
          the centre line (6 of the 100 Single Rock scoops of the test database held anything;
          19 under ``centre``).
        """
        d = self.d[idx]
        reach = inflow * width / 2.0 + d / 2.0
        if rule == "clear":
            band = np.minimum(reach, (width - d) / 2.0)
        elif rule == "centre":
            band = np.where(d < width, np.minimum(reach, width / 2.0), -1.0)
        else:
            raise ValueError(f"unknown grain entry rule {rule!r}; valid: {', '.join(GRAIN_ENTRY_RULES)}")
        return np.abs(lateral) <= band

    # ------------------------------------------------------------------ changes
    def take(self, idx: np.ndarray) -> None:
        """The grains `idx` leave the terrain (into the scoop)."""
        if idx.size:
            self.present[idx] = False
            self.version += 1

    def push_aside(self, idx: np.ndarray, side: np.ndarray, distance: np.ndarray, terrain) -> None:
        """Move grains `idx` by `distance` (K,) m along the unit tray vectors `side` (K, 2) and lay
        them on the surface there (sunk by EMBED of their diameter)."""
        if idx.size == 0:
            return
        t = terrain
        hx, hy = t.size[0] / 2, t.size[1] / 2
        self.x[idx] = np.clip(self.x[idx] + side[:, 0] * distance, -hx, hx)
        self.y[idx] = np.clip(self.y[idx] + side[:, 1] * distance, -hy, hy)
        self.iy[idx], self.ix[idx] = t.index_of(self.x[idx], self.y[idx])
        self.z[idx] = t.height[self.iy[idx], self.ix[idx]] + (0.5 - EMBED) * self.d[idx]
        self.version += 1

    def settle(self, height: np.ndarray, win: tuple[slice, slice] | None = None) -> None:
        """Grains (in grid window `win`) left hanging above the surface `height` drop onto it."""
        idx = self.in_window(win) if win is not None else np.nonzero(self.present)[0]
        if idx.size == 0:
            return
        h = height[self.iy[idx], self.ix[idx]]
        rest = h + (0.5 - EMBED) * self.d[idx]
        fall = self.z[idx] > rest + 1e-9
        if fall.any():
            self.z[idx[fall]] = rest[fall]
            self.version += 1

    def raise_surface(self, terrain) -> np.ndarray:
        """Surface grains stand out of the height field: each raises the cells under its footprint
        by as much as its top stands above the surface, tapering to its rim no steeper than its
        material's angle of repose (the flanks are filled with finer debris, so relaxation does
        not wear the grains down). The material of the cells is unchanged. Called once when the
        terrain is made; returns the relief added (ny, nx) m."""
        t = terrain
        before = t.height.copy()
        relief = np.zeros_like(before)
        for i in self.surface(before):
            r = 0.5 * self.d[i]
            top = self.z[i] + r - float(before[self.iy[i], self.ix[i]])
            if top <= 0.0:
                continue
            ys, xs = _footprint(t, self.x[i], self.y[i], r)
            dx = t.xs[xs][None, :] - self.x[i]
            dy = t.ys[ys][:, None] - self.y[i]
            bump = np.clip(
                np.minimum(top, (r - np.sqrt(dx * dx + dy * dy)) * _TAN_REPOSE[self.mat[i]]), 0.0, None
            )
            np.maximum(relief[ys, xs], bump, out=relief[ys, xs])
        t.height += relief
        return relief


def _footprint(t, x: float, y: float, r: float) -> tuple[slice, slice]:
    ix0 = max(math.floor((x - r + t.size[0] / 2) / t.dx), 0)
    ix1 = min(math.ceil((x + r + t.size[0] / 2) / t.dx) + 1, t.nx)
    iy0 = max(math.floor((y - r + t.size[1] / 2) / t.dy), 0)
    iy1 = min(math.ceil((y + r + t.size[1] / 2) / t.dy) + 1, t.ny)
    return slice(iy0, iy1), slice(ix0, ix1)
