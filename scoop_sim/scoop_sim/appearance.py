"""The terrain's colour texture: each material's grains painted at their scale, composited by
the material exposed at each point (a Layers terrain shows its lower material where the top
was dug away; a Mixture shows grains of both), and over it the coarse grains lying at the
surface (grains.py), each a shaded disc where it lies, so the image shows where the stones,
paper balls or peanuts are; between them the material lies in their shadow."""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter, zoom

from scoop_sim.grains import COARSE
from scoop_sim.materials import MATERIAL_NAMES, MATERIALS
from scoop_sim.terrain import Terrain


def material_pattern(name: str, shape: tuple[int, int], texel: float, rng: np.random.Generator) -> np.ndarray:
    """(H, W, 3) float RGB in 0..1 of one material over the whole tray texture."""
    m = MATERIALS[name]
    g = max(m.grain_scale / texel, 1.0)  # grain size in texels
    small = (max(int(shape[0] / g) + 2, 2), max(int(shape[1] / g) + 2, 2))
    grain_val = rng.normal(0.0, 1.0, small)  # one value per grain
    alt = rng.random(small) < 0.35  # which grains have the second colour
    up = (shape[0] / small[0] * 1.0001, shape[1] / small[1] * 1.0001)
    val = zoom(grain_val, up, order=0)[: shape[0], : shape[1]]
    alt_up = zoom(alt.astype(float), up, order=0)[: shape[0], : shape[1]] > 0.5
    # cell-like grain boundaries: darken texels between grains
    edges = gaussian_filter(rng.normal(0.0, 1.0, small), 0.7)
    edge_up = np.abs(zoom(edges, up, order=1)[: shape[0], : shape[1]])
    shade = 1.0 + m.colour_variation * np.clip(val, -2.5, 2.5)
    if g >= 3.0:
        shade *= 0.75 + 0.25 * np.clip(edge_up / (edge_up.mean() + 1e-9), 0.0, 1.0)
    fine = 1.0 + 0.03 * rng.normal(0.0, 1.0, shape)
    base = np.where(alt_up[..., None], np.array(m.rgb_alt), np.array(m.rgb))
    return np.clip(base * (shade * fine)[..., None], 0.0, 1.0)


class TerrainPainter:
    """Paints the texture of a terrain; patterns are drawn once per reset (seeded)."""

    def __init__(self, terrain: Terrain, tex_shape: tuple[int, int], seed: int) -> None:
        self.terrain = terrain
        self.shape = tex_shape  # (rows along y, cols along x)
        self.texel = terrain.size[0] / tex_shape[1]
        ids = np.unique(
            np.concatenate([terrain.upper_a.ravel(), terrain.upper_b.ravel(), terrain.lower.ravel()])
        )
        # one stream per material: a material looks the same whatever else is in the tray
        self.patterns = {}
        for i in ids:
            rng = np.random.default_rng(np.random.SeedSequence([seed, 5, int(i)]))
            self.patterns[int(i)] = material_pattern(MATERIAL_NAMES[i], tex_shape, self.texel, rng)
        self.mix_noise = np.random.default_rng(np.random.SeedSequence([seed, 6])).random(tex_shape)
        ty = np.linspace(0, terrain.ny - 1, tex_shape[0])
        tx = np.linspace(0, terrain.nx - 1, tex_shape[1])
        self._iy = np.rint(ty).astype(int)[:, None]
        self._ix = np.rint(tx).astype(int)[None, :]
        # texel centres in the tray frame (m)
        self._tx = (np.arange(tex_shape[1]) + 0.5) * self.texel - terrain.size[0] / 2
        self._ty = (np.arange(tex_shape[0]) + 0.5) * (terrain.size[1] / tex_shape[0]) - terrain.size[1] / 2

    def paint(self) -> np.ndarray:
        """(H, W, 3) uint8 texture, row 0 at -y (flip rows for MuJoCo, whose row 0 is +y)."""
        a, b, frac = self.terrain.surface_material()
        a_t, b_t, f_t = a[self._iy, self._ix], b[self._iy, self._ix], frac[self._iy, self._ix]
        pick = np.where(self.mix_noise < f_t, a_t, b_t)
        out = np.zeros((*self.shape, 3))
        for i, pat in self.patterns.items():
            sel = pick == i
            out[sel] = pat[sel]
        out[COARSE[pick]] *= GAP_SHADE
        self._paint_grains(out)
        return (np.clip(out, 0.0, 1.0) * 255).astype(np.uint8)

    def _paint_grains(self, out: np.ndarray) -> None:
        """Draw the visible grains into `out` (H, W, 3) as discs, darker towards their rim."""
        g = self.terrain.grains
        idx = g.surface(self.terrain.height)
        for i in idx[np.argsort(g.z[idx] + 0.5 * g.d[idx], kind="stable")]:  # higher grains on top
            r = 0.5 * g.d[i]
            x0, x1 = np.searchsorted(self._tx, [g.x[i] - r, g.x[i] + r])
            y0, y1 = np.searchsorted(self._ty, [g.y[i] - r, g.y[i] + r])
            if x1 <= x0 or y1 <= y0:
                continue
            ddx = self._tx[x0:x1][None, :] - g.x[i]
            ddy = self._ty[y0:y1][:, None] - g.y[i]
            rho2 = (ddx * ddx + ddy * ddy) / (r * r)
            disc = rho2 <= 1.0
            if not disc.any():
                continue
            m = MATERIALS[MATERIAL_NAMES[g.mat[i]]]
            rgb = np.array(m.rgb_alt if g.alt[i] else m.rgb) * g.shade[i]
            light = 1.0 - RIM_SHADE * np.clip(rho2, 0.0, 1.0)  # a rounded top is lit in the middle
            patch = out[y0:y1, x0:x1]
            patch[disc] = rgb[None, :] * light[disc][:, None]


GAP_SHADE = 0.7  # brightness between coarse grains (in their shadow), relative to the pattern
RIM_SHADE = 0.35  # how much darker a grain's rim is than its top
