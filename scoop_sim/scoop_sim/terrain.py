"""The terrain in the tray: a height field with, per grid point, the material layers under it.

Grid: vertices on the tray floor, x in [-0.45, 0.45] (ncol = nx) and y in [-0.3, 0.3]
(nrow = ny), spacing `cell` (5 mm by default); arrays are indexed [iy, ix] like MuJoCo's
height field rows. Heights are metres above the tray floor.

Each grid point has an upper layer, a mixture of materials `upper_a` and `upper_b` with
fraction `upper_frac` of `upper_a` (1 for a pure material), and below `interface` (m above
the floor) the material `lower` (Layers composition; elsewhere interface = 0).

Everything random about a terrain is drawn when it is made, from its seed, never while it is
scooped: the topography, the layout, the coarse grains lying in it (``grains``: objects in the
height field and the image, see grains.py) and the hidden fields, which the camera cannot see
and which vary smoothly in space (correlation length ``HIDDEN_SIGMA``), so that a few nearby
scoops reveal them as on a real tray:

- ``packing`` (multiplier near 1): how densely the material is packed, raising the soil's
  strength and resistance; a tray-wide compaction (how the tray was filled: poured loose or
  tamped; log-normal, TRAY_COMPACTION_SIGMA) times a local variation (the material's
  packing_variance), so that the first scoops of a terrain tell how hard all of it is: whether a
  deep stiff scoop stays under the arm's force limit or aborts;
- ``jamming`` (multiplier, log-normal with sigma 0.35): how readily coarse grains form force
  chains against the blade (grain arrangement and angularity);
- ``heap`` (0.5..1): how well a scoop's load heaps above the bowl's rim (moisture, fines);
- ``inflow`` (0.85..1.15): how readily material climbs into the bowl rather than flowing
  around the blade;
- in a Layers terrain, the top layer's thickness varies around its mean (a buried interface
  that is not level).
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, fields

import numpy as np
from scipy.ndimage import gaussian_filter
from scipy.special import ndtr

from scoop_sim.errors import InvalidSpecError, UnknownCompositionError
from scoop_sim.grains import Grains
from scoop_sim.materials import (
    MATERIAL_NAMES,
    MATERIALS,
    TRAINING_MATERIALS,
    material,
    material_index,
)

COMPOSITIONS: tuple[str, ...] = ("single", "mixture", "partition", "layers")
N_MATERIALS: dict[str, int] = {"single": 1, "mixture": 2, "partition": 2, "layers": 3}
MAX_ELEVATION = 0.2  # m, the tray's wall height and the terrain's highest point
MAX_SLOPE = math.radians(30.0)
# grid cells (5 mm): std of the Gaussian smoothing of the hidden fields, about 6 cm, so two
# scoops one grid step (2-3 cm) apart see nearly the same hidden soil and two 20 cm apart
# see unrelated soil
HIDDEN_SIGMA = 12.0
TRAY_COMPACTION_SIGMA = 0.3  # log-std of the tray-wide packing factor (x0.74..x1.35 at 1 sigma)
LAYER_THICKNESS_VARIATION = 0.35  # relative std of the top layer's thickness (Layers)
FEATURE_KINDS: tuple[str, ...] = ("slope", "mound", "ridge", "trench")


@dataclass(frozen=True)
class TerrainSpec:
    """What terrain to build. Unset (None) values are drawn from the reset seed.

    composition: single | mixture | partition | layers.
    materials: single [m]; mixture [a, b]; partition [a, b]; layers [top, bottom, other]
        (the first partition holds `top` over `bottom`, the second holds `other`).
    base_height: m, mean fill level.
    features: topography features, each a dict {kind: slope|mound|ridge|trench, x, y (m, tray
        frame), height (m), width (m), angle (rad)}; None = random.
    partition_angle: rad, direction of the partition line's normal; partition_offset: m.
    layer_thickness: m, mean thickness of the top layer (layers composition); it varies
        smoothly around this value (a hidden field, LAYER_THICKNESS_VARIATION).
    mixture_fraction: fraction of materials[0] in a mixture.
    """

    composition: str
    materials: tuple[str, ...]
    base_height: float | None = None
    features: tuple[dict, ...] | None = None
    partition_angle: float | None = None
    partition_offset: float | None = None
    layer_thickness: float | None = None
    mixture_fraction: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "materials", tuple(self.materials))
        if self.composition not in COMPOSITIONS:
            raise UnknownCompositionError(
                f"unknown composition {self.composition!r}; valid compositions: {', '.join(COMPOSITIONS)}"
            )
        for name in self.materials:
            material(name)
        need = N_MATERIALS[self.composition]
        if len(self.materials) != need:
            raise InvalidSpecError(
                f"composition {self.composition!r} needs {need} material(s), got {len(self.materials)}: "
                f"{list(self.materials)}"
            )
        if self.composition == "mixture" and "Cardboard Sheet" in self.materials:
            raise InvalidSpecError("a Cardboard Sheet cannot be part of a mixture (it is one flat sheet)")
        if self.composition == "layers" and self.materials[0] == self.materials[1]:
            raise InvalidSpecError("the top and bottom layers must be different materials")
        if self.features is not None:
            object.__setattr__(self, "features", tuple(_check_feature(f) for f in self.features))
        for name, lo, hi in (
            ("base_height", 0.0, MAX_ELEVATION),
            ("layer_thickness", 0.005, 0.15),
            ("mixture_fraction", 0.0, 1.0),
            ("partition_offset", -0.3, 0.3),
        ):
            v = getattr(self, name)
            if v is not None and not (lo <= float(v) <= hi):
                raise InvalidSpecError(f"{name} = {v} is outside [{lo}, {hi}]")

    @classmethod
    def from_dict(cls, d: dict) -> TerrainSpec:
        """Build from a plain dict (e.g. parsed YAML); unknown keys raise InvalidSpecError."""
        if not isinstance(d, dict):
            raise InvalidSpecError(f"a terrain spec must be a mapping, got {type(d).__name__}")
        valid = [f.name for f in fields(cls)]
        unknown = sorted(set(d) - set(valid))
        if unknown:
            raise InvalidSpecError(f"unknown terrain spec keys {unknown}; valid keys: {', '.join(valid)}")
        if "composition" not in d or "materials" not in d:
            raise InvalidSpecError("a terrain spec needs 'composition' and 'materials'")
        mats = d["materials"]
        if isinstance(mats, str) or not isinstance(mats, Sequence):
            raise InvalidSpecError(f"'materials' must be a list of names, got {mats!r}")
        kw = dict(d)
        kw["composition"] = str(d["composition"]).lower()
        kw["materials"] = tuple(str(m) for m in mats)
        if kw.get("features") is not None:
            if not isinstance(kw["features"], Sequence):
                raise InvalidSpecError("'features' must be a list of feature mappings")
            kw["features"] = tuple(kw["features"])
        try:
            return cls(**kw)
        except TypeError as e:  # e.g. a number given as a string
            raise InvalidSpecError(f"invalid terrain spec: {e}") from None

    def to_dict(self) -> dict:
        """Plain dict (YAML-serialisable) of the set fields."""
        out: dict = {"composition": self.composition, "materials": list(self.materials)}
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name not in out and v is not None:
                out[f.name] = [dict(x) for x in v] if f.name == "features" else v
        return out


def _check_feature(f: dict) -> dict:
    if not isinstance(f, dict):
        raise InvalidSpecError(f"a topography feature must be a mapping, got {f!r}")
    valid = ("kind", "x", "y", "height", "width", "angle")
    unknown = sorted(set(f) - set(valid))
    if unknown:
        raise InvalidSpecError(f"unknown feature keys {unknown}; valid keys: {', '.join(valid)}")
    if f.get("kind") not in FEATURE_KINDS:
        raise InvalidSpecError(
            f"unknown feature kind {f.get('kind')!r}; valid kinds: {', '.join(FEATURE_KINDS)}"
        )
    try:
        out = {"kind": f["kind"], **{k: float(f.get(k, 0.0)) for k in valid[1:]}}
    except (TypeError, ValueError):
        raise InvalidSpecError(f"feature values must be numbers: {f!r}") from None
    if not all(math.isfinite(v) for k, v in out.items() if k != "kind"):
        raise InvalidSpecError(f"feature values must be finite: {f!r}")
    for k, (lo, hi) in FEATURE_RANGES.items():
        if not lo <= out[k] <= hi:
            raise InvalidSpecError(f"feature {k} = {out[k]} is outside [{lo}, {hi}]: {f!r}")
    return out


# bounds of the topography features' values (m, rad): within reach of the tray, the elevation
# range, and sizes from a grid cell to beyond the tray
FEATURE_RANGES = {
    "x": (-1.0, 1.0),
    "y": (-1.0, 1.0),
    "height": (-MAX_ELEVATION, MAX_ELEVATION),
    "width": (0.0, 2.0),
    "angle": (-4 * math.pi, 4 * math.pi),
}


def random_spec(
    rng: np.random.Generator,
    composition: str | None = None,
    materials: Sequence[str] | None = None,
    pool: Sequence[str] = TRAINING_MATERIALS,
) -> TerrainSpec:
    """A random spec: composition (uniform if None) and materials drawn from `pool` (distinct)."""
    comp = composition if composition is not None else str(rng.choice(COMPOSITIONS))
    if comp not in COMPOSITIONS:
        raise UnknownCompositionError(
            f"unknown composition {comp!r}; valid compositions: {', '.join(COMPOSITIONS)}"
        )
    if materials is None:
        candidates = [m for m in pool if not (comp == "mixture" and m == "Cardboard Sheet")]
        n = N_MATERIALS[comp]
        if len(candidates) < n:
            raise InvalidSpecError(f"the pool {list(pool)} has too few materials for {comp!r}")
        materials = [str(m) for m in rng.choice(candidates, size=n, replace=False)]
    return TerrainSpec(comp, tuple(materials))


@dataclass(frozen=True)
class TerrainInfo:
    """What was built: the id every record of this terrain carries."""

    terrain_id: str
    composition: str
    materials: tuple[str, ...]
    seed: int
    spec: TerrainSpec = field(repr=False, compare=False)


def terrain_id(spec: TerrainSpec, seed: int) -> str:
    """A readable, unique id: composition, materials and seed plus a short hash of the spec."""
    names = "+".join(m.lower().replace(" ", "_") for m in spec.materials)
    h = hashlib.sha1(repr((spec.to_dict(), seed)).encode()).hexdigest()[:6]
    return f"{spec.composition}-{names}-s{seed}-{h}"


def _streams(seed: int, n: int) -> list[np.random.Generator]:
    return [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(n)]


class Terrain:
    """The terrain state. Heights and material grids, plus the operations the soil model needs."""

    def __init__(self, size: tuple[float, float] = (0.9, 0.6), cell: float = 0.005) -> None:
        self.size = (float(size[0]), float(size[1]))
        self.nx = round(self.size[0] / cell) + 1
        self.ny = round(self.size[1] / cell) + 1
        self.dx = self.size[0] / (self.nx - 1)
        self.dy = self.size[1] / (self.ny - 1)
        self.cell_area = self.dx * self.dy
        self.xs = np.linspace(-self.size[0] / 2, self.size[0] / 2, self.nx)
        self.ys = np.linspace(-self.size[1] / 2, self.size[1] / 2, self.ny)
        shape = (self.ny, self.nx)
        self.height = np.zeros(shape)
        self.upper_a = np.zeros(shape, dtype=np.int16)
        self.upper_b = np.zeros(shape, dtype=np.int16)
        self.upper_frac = np.ones(shape)
        self.lower = np.zeros(shape, dtype=np.int16)
        self.interface = np.zeros(shape)
        self.packing = np.ones(shape)
        self.jamming = np.ones(shape)
        self.heap = np.full(shape, 0.75)
        self.inflow = np.ones(shape)
        self.grains = Grains.empty()
        self.grain_relief = np.zeros(shape)  # m the surface grains raised the height field when made
        # Layers: (mean top-layer thickness m, the top layer's side (ny, nx) bool, the surface
        # (ny, nx) m the thickness is measured from); None for the other compositions
        self._layers: tuple[float, np.ndarray, np.ndarray] | None = None
        self.tan_repose = np.zeros(shape)
        self.version = 0  # bumped on every change (renderers re-upload when it changes)
        self._tan_by_id = np.array([math.tan(MATERIALS[n].repose_angle) for n in MATERIAL_NAMES])
        self._flat_by_id = np.array([MATERIALS[n].flat for n in MATERIAL_NAMES])

    # ------------------------------------------------------------------ generation
    def generate(self, spec: TerrainSpec, seed: int) -> None:
        """Build the terrain of `spec`; values the spec leaves unset are drawn from `seed`."""
        r_topo, r_layout = _streams(seed, 2)
        X, Y = np.meshgrid(self.xs, self.ys)
        base = spec.base_height if spec.base_height is not None else float(r_topo.uniform(0.06, 0.10))
        feats = spec.features if spec.features is not None else _random_features(r_topo, self.size)
        h = np.full(X.shape, base)
        for f in feats:
            h += _feature_field(f, X, Y)
        h += gaussian_filter(r_topo.normal(0.0, 0.004, X.shape), 2.0)
        ids = [material_index(m) for m in spec.materials]
        angle = (
            spec.partition_angle
            if spec.partition_angle is not None
            else float(r_layout.uniform(0, 2 * np.pi))
        )
        offset = (
            spec.partition_offset if spec.partition_offset is not None else float(r_layout.uniform(-0.1, 0.1))
        )
        side0 = (X * np.cos(angle) + Y * np.sin(angle)) <= offset
        self.upper_frac[:] = 1.0
        self.interface[:] = 0.0
        if spec.composition == "single":
            a = np.full(X.shape, ids[0])
            b = a
        elif spec.composition == "mixture":
            a = np.full(X.shape, ids[0])
            b = np.full(X.shape, ids[1])
            frac = (
                spec.mixture_fraction
                if spec.mixture_fraction is not None
                else float(r_layout.uniform(0.35, 0.65))
            )
            self.upper_frac[:] = np.clip(
                frac + 0.12 * _smooth_field(r_layout, X.shape, HIDDEN_SIGMA), 0.05, 0.95
            )
        elif spec.composition == "partition":
            a = np.where(side0, ids[0], ids[1])
            b = a
        else:  # layers: side 0 holds top over bottom, side 1 holds the other material
            a = np.where(side0, ids[0], ids[2])
            b = a
        self.upper_a[:] = a
        self.upper_b[:] = b
        self.lower[:] = a
        # flat sheets: the terrain under a sheet is levelled
        for mid in set(ids):
            if MATERIALS[MATERIAL_NAMES[mid]].flat:
                region = self.upper_a == mid
                if region.any():
                    h[region] = float(np.mean(h[region]))
        self.height[:] = np.clip(h, 0.01, MAX_ELEVATION)
        # hand-made slopes are at most 30 deg: cut what is steeper (8 neighbours, so the
        # gradient magnitude is bounded), then let each material settle at its angle of repose
        sheet = np.array([MATERIALS[n].flat for n in MATERIAL_NAMES])[a]
        self.height[:] = np.where(
            sheet, self.height, _limit_slopes(self.height, math.tan(MAX_SLOPE) * 0.9, self.dx)
        )
        self.tan_repose[:] = np.minimum(self._tan_by_id[self.upper_a], self._tan_by_id[self.upper_b])
        self.relax(iterations=300)
        self._layers = None
        if spec.composition == "layers":
            t = (
                spec.layer_thickness
                if spec.layer_thickness is not None
                else float(r_layout.uniform(0.02, 0.04))
            )
            self.lower[side0] = ids[1]
            self._layers = (t, side0, self.height.copy())
        self.draw_hidden(seed)
        self.grains = Grains.generate(self, seed)
        before = self.height.copy()
        self.grains.raise_surface(self)
        np.clip(self.height, 0.0, MAX_ELEVATION, out=self.height)
        self.grain_relief = self.height - before
        self.version += 1

    def draw_hidden(self, seed: int) -> None:
        """(Re)draw the hidden fields from `seed` (generate() uses the terrain seed).

        Nothing visible changes, except, in a Layers terrain, where the top layer ends below the
        surface (the interface). Call before any scoop; used alone to measure how much of an
        outcome the hidden fields decide (scoop_experiments.repeat_cv).
        """
        r_pack, r_jam, r_heap, r_inflow, r_layer, r_tray = (
            np.random.default_rng(s) for s in np.random.SeedSequence([int(seed), 7]).spawn(6)
        )
        shape = self.height.shape
        sig = np.array([MATERIALS[n].packing_variance for n in MATERIAL_NAMES])[self.upper_a]
        compaction = TRAY_COMPACTION_SIGMA * float(r_tray.standard_normal())
        self.packing[:] = np.exp(compaction + sig * _smooth_field(r_pack, shape, HIDDEN_SIGMA))
        self.jamming[:] = np.exp(0.35 * _smooth_field(r_jam, shape, HIDDEN_SIGMA))
        self.heap[:] = 0.5 + 0.5 * ndtr(_smooth_field(r_heap, shape, HIDDEN_SIGMA))
        self.inflow[:] = 0.85 + 0.3 * ndtr(_smooth_field(r_inflow, shape, HIDDEN_SIGMA))
        if self._layers is not None:
            mean_thickness, side0, top = self._layers
            t = mean_thickness * np.exp(
                LAYER_THICKNESS_VARIATION * _smooth_field(r_layer, shape, HIDDEN_SIGMA)
            )
            self.interface[:] = 0.0
            self.interface[side0] = np.maximum(top[side0] - np.clip(t, 0.005, 0.15)[side0], 0.0)

    # ------------------------------------------------------------------ queries
    def surface_height(self, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray:
        """Bilinear surface height (m above the tray floor) at tray points x, y (any shape)."""
        if np.ndim(x) == 0 and np.ndim(y) == 0:  # one point: plain floats (the soil model's hot path)
            fx = min(max((float(x) + self.size[0] / 2) / self.dx, 0.0), self.nx - 1.000001)
            fy = min(max((float(y) + self.size[1] / 2) / self.dy, 0.0), self.ny - 1.000001)
            ix, iy = int(fx), int(fy)
            tx, ty = fx - ix, fy - iy
            h = self.height
            return np.float64(
                (h[iy, ix] * (1 - tx) + h[iy, ix + 1] * tx) * (1 - ty)
                + (h[iy + 1, ix] * (1 - tx) + h[iy + 1, ix + 1] * tx) * ty
            )
        fx = np.clip((np.asarray(x, dtype=float) + self.size[0] / 2) / self.dx, 0, self.nx - 1.000001)
        fy = np.clip((np.asarray(y, dtype=float) + self.size[1] / 2) / self.dy, 0, self.ny - 1.000001)
        ix, iy = fx.astype(int), fy.astype(int)
        tx, ty = fx - ix, fy - iy
        h = self.height
        return (
            h[iy, ix] * (1 - tx) * (1 - ty)
            + h[iy, ix + 1] * tx * (1 - ty)
            + h[iy + 1, ix] * (1 - tx) * ty
            + h[iy + 1, ix + 1] * tx * ty
        )

    def index_of(self, x: np.ndarray | float, y: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Nearest grid indices (iy, ix) of tray points."""
        if np.ndim(x) == 0 and np.ndim(y) == 0:
            ix = min(max(round((float(x) + self.size[0] / 2) / self.dx), 0), self.nx - 1)
            iy = min(max(round((float(y) + self.size[1] / 2) / self.dy), 0), self.ny - 1)
            return np.int64(iy), np.int64(ix)
        ix = np.clip(np.rint((np.asarray(x) + self.size[0] / 2) / self.dx), 0, self.nx - 1).astype(int)
        iy = np.clip(np.rint((np.asarray(y) + self.size[1] / 2) / self.dy), 0, self.ny - 1).astype(int)
        return iy, ix

    def surface_material(
        self, window: tuple[slice, slice] | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Exposed material ids (a, b) and fraction of a at every grid point of `window` (all: (ny, nx))."""
        w = window if window is not None else (slice(None), slice(None))
        below = self.height[w] <= self.interface[w] + 1e-4
        a = np.where(below, self.lower[w], self.upper_a[w])
        b = np.where(below, self.lower[w], self.upper_b[w])
        frac = np.where(below, 1.0, self.upper_frac[w])
        return a, b, frac

    def material_volumes(
        self, iy: np.ndarray, ix: np.ndarray, z_lo: np.ndarray, z_hi: np.ndarray
    ) -> np.ndarray:
        """Volume per material id (len(MATERIAL_NAMES),) of the column segments [z_lo, z_hi] at cells."""
        z_lo = np.asarray(z_lo)
        z_hi = np.maximum(np.asarray(z_hi), z_lo)
        zi = self.interface[iy, ix]
        v_low = np.clip(np.minimum(z_hi, zi) - z_lo, 0.0, None) * self.cell_area
        v_up = (z_hi - z_lo) * self.cell_area - v_low
        f = self.upper_frac[iy, ix]
        n = len(MATERIAL_NAMES)
        out = np.bincount(self.lower[iy, ix], weights=v_low, minlength=n)
        out += np.bincount(self.upper_a[iy, ix], weights=v_up * f, minlength=n)
        out += np.bincount(self.upper_b[iy, ix], weights=v_up * (1 - f), minlength=n)
        return out

    def exposed_tan_repose(self, window: tuple[slice, slice] | None = None) -> np.ndarray:
        """tan(angle of repose) of the exposed material at every grid point of `window` (all: (ny, nx))."""
        w = window if window is not None else (slice(None), slice(None))
        below = self.height[w] <= self.interface[w] + 1e-4
        return np.where(below, self._tan_by_id[self.lower[w]], self.tan_repose[w])

    def total_volume(self) -> float:
        """m^3 of material in the tray (height field integral)."""
        return float(self.height.sum() * self.cell_area)

    def deposit(self, win: tuple[slice, slice], mask: np.ndarray, dh: float, volumes: np.ndarray) -> None:
        """Put a layer dh (m) thick of material `volumes` on the cells `mask` (bool, the window's shape).

        volumes: (len(MATERIAL_NAMES),) m^3 per material id of what is put down (its mix; only
        the proportions count). Where the deposit's main material is exposed (one of the cell's
        top materials) the cell just grows (a buried lower layer grows with it); elsewhere the
        deposit becomes the cell's top layer over what was exposed, which is then the cell's
        lower material (a column keeps two layers: a lower layer that was buried under an
        exposed top is merged into that top). Cells are capped at the tray's wall height:
        what would rise above it falls out of the tray.
        """
        if dh <= 0.0 or not mask.any():
            return
        order = np.argsort(volumes)[::-1]
        a, b = int(order[0]), int(order[1])
        va, vb = float(volumes[a]), float(volumes[b])
        frac = 1.0 if va + vb <= 0.0 or vb <= 0.0 else va / (va + vb)
        if frac > 0.95:
            b, frac = a, 1.0
        h = self.height[win]
        zi = self.interface[win]
        low, ua, ub, uf = self.lower[win], self.upper_a[win], self.upper_b[win], self.upper_frac[win]
        buried = h <= zi + 1e-4
        ea, eb, _ = self.surface_material(win)
        same = mask & ((ea == a) | (eb == a))
        new = mask & ~same
        # the exposed material becomes the lower layer under the deposit
        main = np.where(buried | (uf >= 0.5), ea, eb)
        low[new] = main[new]
        zi[new] = np.where(buried, np.minimum(zi, h), h)[new]  # a film on the lower layer stays a film
        ua[new], ub[new], uf[new] = a, b, frac
        self.tan_repose[win][new] = min(self._tan_by_id[a], self._tan_by_id[b])
        grow_low = same & buried
        h[mask] = np.minimum(h[mask] + dh, MAX_ELEVATION)
        zi[grow_low] = h[grow_low]
        self.version += 1

    # ------------------------------------------------------------------ relaxation
    def relax(
        self,
        iterations: int = 50,
        window: tuple[slice, slice] | None = None,
        frozen: np.ndarray | None = None,
        sink_height: np.ndarray | None = None,
    ) -> float:
        """Let slopes steeper than the exposed material's angle of repose slide down.

        Material moves between 4-neighbours until every slope is at most the repose angle of
        the cell it leaves (mass conserving; the tray walls are closed). `frozen` (bool, the
        window's shape) marks cells that neither give nor take (the scoop's footprint); with
        `sink_height` (m, same shape) frozen cells take material that slides onto them above
        that height, which is removed from the terrain and returned (m^3) — the grains that
        fall over the scoop's side walls into it. Material that slides onto a flat sheet lies
        on it as a top layer of its own material (a sheet is never buried in itself). Returns
        the sunk volume.
        """
        win = window if window is not None else (slice(0, self.ny), slice(0, self.nx))
        h = self.height[win]
        tanr = self.exposed_tan_repose(win)
        sunk = 0.0
        c = 0.2  # fraction of the excess moved per iteration (stable for 4 neighbours)
        give = np.ones(h.shape, dtype=bool) if frozen is None else ~frozen
        sheets = bool((self._flat_by_id[self.lower[win]] | self._flat_by_id[self.upper_a[win]]).any())
        on_top = self._above_sheet(win) if sheets else None
        for _ in range(iterations):
            hh = h if frozen is None else np.where(frozen, np.inf if sink_height is None else sink_height, h)
            delta = np.zeros_like(h)
            moved = False
            for axis, d in ((0, self.dy), (1, self.dx)):
                lo = (slice(None, -1), slice(None)) if axis == 0 else (slice(None), slice(None, -1))
                hi = (slice(1, None), slice(None)) if axis == 0 else (slice(None), slice(1, None))
                # from the lower-index cell to the higher-index one, and back
                for src, dst in ((lo, hi), (hi, lo)):
                    flow = c * np.clip(h[src] - hh[dst] - d * tanr[src], 0.0, None) * give[src]
                    if sheets:  # what lies on a sheet slides off it, the sheet stays
                        flow = np.minimum(flow, 0.25 * on_top[src])
                    if not flow.any() or flow.max() < 2e-5:  # settled to well under 0.1 mm
                        continue
                    moved = True
                    delta[src] -= flow
                    if frozen is not None:
                        into = frozen[dst]
                        sunk += float(flow[into].sum())
                        flow = np.where(into, 0.0, flow)
                    if sheets:
                        self._cover_sheet(win, src, dst, flow)
                    delta[dst] += flow
            if not moved:
                break
            h += delta
            if sheets:  # cells just covered relax as their new top material
                tanr = self.exposed_tan_repose(win)
                on_top = self._above_sheet(win)
        self.version += 1
        return sunk * self.cell_area

    def _above_sheet(self, win: tuple[slice, slice]) -> np.ndarray:
        """m of material that can slide off each cell of the window: what lies on a sheet (inf: no sheet)."""
        zi = self.interface[win]
        return np.where(self._flat_by_id[self.lower[win]], np.maximum(self.height[win] - zi, 0.0), np.inf)

    def _cover_sheet(self, win: tuple[slice, slice], src: tuple, dst: tuple, flow: np.ndarray) -> None:
        """Sheet cells (window `win`) that receive `flow` from src now carry the source's exposed material."""
        h, zi = self.height[win], self.interface[win]
        ua, ub, uf, low = self.upper_a[win], self.upper_b[win], self.upper_frac[win], self.lower[win]
        flat = self._flat_by_id
        d_h, d_ua, d_ub, d_uf, d_low, d_zi = h[dst], ua[dst], ub[dst], uf[dst], low[dst], zi[dst]
        d_buried = d_h <= d_zi
        s_buried = h[src] <= zi[src] + 1e-4
        src_a = np.where(s_buried, low[src], ua[src])
        hit = (flow > 0.0) & np.where(d_buried, flat[d_low], flat[d_ua]) & ~flat[src_a]
        if not hit.any():
            return
        src_b = np.where(s_buried, low[src], ub[src])
        src_f = np.where(s_buried, 1.0, uf[src])
        sheet_id = np.where(d_buried, d_low, d_ua)
        d_low[hit] = sheet_id[hit]
        d_zi[hit] = d_h[hit]
        d_ua[hit], d_ub[hit], d_uf[hit] = src_a[hit], src_b[hit], src_f[hit]
        tr = self.tan_repose[win][dst]
        tr[hit] = np.minimum(self._tan_by_id[src_a[hit]], self._tan_by_id[src_b[hit]])


def _smooth_field(rng: np.random.Generator, shape: tuple[int, int], sigma: float) -> np.ndarray:
    """A Gaussian random field (shape) with zero mean, unit std, smoothed over `sigma` cells."""
    f = gaussian_filter(rng.normal(0.0, 1.0, shape), sigma, mode="reflect")
    f -= f.mean()
    return f / max(float(f.std()), 1e-9)


def _limit_slopes(h: np.ndarray, tan_max: float, d: float) -> np.ndarray:
    """Lower every point so that no slope to its 8 neighbours exceeds tan_max (not mass conserving)."""
    h = h.copy()
    steps = [(1, 0, d), (-1, 0, d), (0, 1, d), (0, -1, d)]
    steps += [(i, j, d * math.sqrt(2.0)) for i in (1, -1) for j in (1, -1)]
    for _ in range(500):
        before = h.copy()
        for di, dj, dist in steps:
            src = h[max(di, 0) : h.shape[0] + min(di, 0), max(dj, 0) : h.shape[1] + min(dj, 0)]
            dst = h[max(-di, 0) : h.shape[0] + min(-di, 0), max(-dj, 0) : h.shape[1] + min(-dj, 0)]
            np.minimum(dst, src + dist * tan_max, out=dst)
        if np.allclose(before, h, atol=1e-7, rtol=0.0):
            break
    return h


def _random_features(rng: np.random.Generator, size: tuple[float, float]) -> tuple[dict, ...]:
    """2-4 hand-made-looking features: ramps, mounds, ridges, trenches."""
    n = int(rng.integers(2, 5))
    feats = []
    for _ in range(n):
        kind = str(rng.choice(FEATURE_KINDS, p=[0.3, 0.3, 0.25, 0.15]))
        feats.append(
            {
                "kind": kind,
                "x": float(rng.uniform(-0.35, 0.35)),
                "y": float(rng.uniform(-0.22, 0.22)),
                "height": float(rng.uniform(0.03, 0.09)),
                "width": float(rng.uniform(0.08, 0.20)),
                "angle": float(rng.uniform(0, np.pi * 2)),
            }
        )
    return tuple(feats)


def _feature_field(f: dict, X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """Height added by one feature; widths are widened so its slope stays under 30 deg."""
    a, w = f["height"], max(f["width"], 0.02)
    c, s = math.cos(f["angle"]), math.sin(f["angle"])
    u = (X - f["x"]) * c + (Y - f["y"]) * s  # across the feature
    v = -(X - f["x"]) * s + (Y - f["y"]) * c  # along it
    tmax = math.tan(math.radians(27.0))
    if f["kind"] == "slope":  # a ramp rising by `height` over `width` along the angle
        w = max(w, abs(a) / tmax)
        return a * np.clip(u / w + 0.5, 0.0, 1.0)
    sigma = max(w / 2, 0.61 * abs(a) / tmax)  # max slope of a Gaussian is 0.61 a / sigma
    if f["kind"] == "mound":
        return a * np.exp(-(u**2 + v**2) / (2 * sigma**2))
    sign = 1.0 if f["kind"] == "ridge" else -1.0
    taper = np.exp(-(np.clip(np.abs(v) - 0.15, 0.0, None) ** 2) / (2 * 0.05**2))
    return sign * a * np.exp(-(u**2) / (2 * sigma**2)) * taper
