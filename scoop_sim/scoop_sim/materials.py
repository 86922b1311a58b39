"""The 12 materials of the paper: appearance and mechanical parameters, one table.

Every number carries its source or the reason it was chosen. Bulk densities and angles of
repose are typical handbook values for the loose, dry material; internal friction angles
of cohesionless materials are set near their angle of repose (loose packing), and the
soil-tool friction angle delta to about 2/3 of phi (a common value for steel on soil, see
McKyes, Soil Cutting and Tillage, 1985). Fibrous and entangled materials get an apparent
cohesion that stands for fibre entanglement. `interlock` (0..1) is the tendency of coarse
angular grains to form force chains and jam a tool; `compressibility` is the fraction of
bulk volume lost when the material is pressed in the scoop.

The novel materials are deliberately chosen so their behaviour cannot be read from their
look: Packing Peanuts are white and almost weightless, Cardboard Sheet looks like the
training Shredded Cardboard but is one flat sheet that cannot be scooped, Bedding looks
like pale Corn/Mulch but is a fluffy, compressible tangle, Rock looks like large Gravel but
its grains are as wide as the scoop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from scoop_sim.errors import UnknownMaterialError


@dataclass(frozen=True)
class Material:
    """One granular material. SI units; angles in rad."""

    name: str
    # appearance
    rgb: tuple[float, float, float]  # mean colour, 0..1
    rgb_alt: tuple[float, float, float]  # second colour mixed in by the grain texture
    colour_variation: float  # std of per-grain brightness, 0..1
    grain_scale: float  # m, size of one texture grain in the rendered image
    # mechanics
    bulk_density: float  # kg/m^3, loose dry bulk density
    friction_angle: float  # rad, internal friction angle phi
    wall_friction_angle: float  # rad, soil-tool friction angle delta
    cohesion: float  # Pa (apparent cohesion for entangled fibres)
    grain_size: float  # m, typical grain diameter (D50)
    grain_size_max: float  # m, largest grains
    interlock: float  # 0..1, jamming tendency of coarse angular grains
    compressibility: float  # 0..1, bulk volume lost when pressed in the scoop
    repose_angle: float  # rad, angle of repose the surface relaxes to
    packing_variance: float  # relative std of the hidden packing field
    scoopable: bool = True  # False: one piece larger than the scoop (nothing can be captured)
    flat: bool = False  # laid flat (a sheet): the terrain under it has no topography


def _deg(a: float) -> float:
    return math.radians(a)


MATERIALS: dict[str, Material] = {
    m.name: m
    for m in (
        # Play sand, << 1 mm: 1600 kg/m^3 and ~34 deg repose are the textbook values for dry
        # loose sand; cohesionless when dry.
        Material(
            "Sand", (0.80, 0.70, 0.52), (0.72, 0.62, 0.45), 0.04, 0.002,
            1600.0, _deg(34), _deg(23), 0.0, 0.0005, 0.001, 0.0, 0.02, _deg(34), 0.10,
        ),
        # Pebbles, rounded, 0.8-1.0 cm: rounded grains pack densely and roll; little interlock.
        Material(
            "Pebbles", (0.55, 0.50, 0.45), (0.40, 0.36, 0.32), 0.18, 0.009,
            1550.0, _deg(35), _deg(22), 0.0, 0.009, 0.010, 0.2, 0.0, _deg(33), 0.15,
        ),
        # Slate, flat angular plates 2-4 cm: plates overlap and wedge (strong interlock),
        # loose packing of plates (~50 % voids of rock at 2700 kg/m^3).
        Material(
            "Slate", (0.30, 0.32, 0.35), (0.22, 0.24, 0.27), 0.12, 0.030,
            1350.0, _deg(45), _deg(28), 0.0, 0.030, 0.040, 0.9, 0.0, _deg(42), 0.25,
        ),
        # Gravel, angular 1.5-3 cm: crushed-rock gravel ~1500 kg/m^3, phi ~42 deg, interlocks.
        Material(
            "Gravel", (0.52, 0.48, 0.42), (0.65, 0.60, 0.55), 0.20, 0.022,
            1500.0, _deg(42), _deg(27), 0.0, 0.022, 0.030, 0.8, 0.0, _deg(40), 0.25,
        ),
        # Crumpled paper balls 4-6 cm: ~30 kg/m^3 (a 5 g ball in ~150 cm^3 of bulk), soft.
        Material(
            "Paper Balls", (0.93, 0.93, 0.90), (0.80, 0.80, 0.78), 0.08, 0.050,
            30.0, _deg(38), _deg(25), 30.0, 0.050, 0.060, 0.15, 0.30, _deg(45), 0.20,
        ),
        # Dry shelled corn 3-7 mm: 721 kg/m^3 (56 lb per bushel), repose 23-27 deg.
        Material(
            "Corn", (0.93, 0.74, 0.25), (0.85, 0.60, 0.18), 0.08, 0.006,
            720.0, _deg(27), _deg(15), 0.0, 0.006, 0.008, 0.05, 0.0, _deg(25), 0.10,
        ),
        # Shredded cardboard 1-8 cm: ~50 kg/m^3 loose, strips entangle (apparent cohesion).
        Material(
            "Shredded Cardboard", (0.66, 0.50, 0.34), (0.55, 0.40, 0.26), 0.10, 0.030,
            50.0, _deg(40), _deg(28), 150.0, 0.040, 0.080, 0.3, 0.40, _deg(50), 0.20,
        ),
        # Red wood landscape mulch: 250-400 kg/m^3, fibrous chips entangle.
        Material(
            "Mulch", (0.55, 0.20, 0.14), (0.40, 0.14, 0.10), 0.12, 0.020,
            320.0, _deg(40), _deg(27), 100.0, 0.020, 0.050, 0.35, 0.20, _deg(45), 0.20,
        ),
        # Rock 5-8 cm: grains as wide as the 8 cm scoop, strongly interlocking (they jam the
        # blade); counted as whole stones: most scoops push them aside, some catch one.
        Material(
            "Rock", (0.45, 0.44, 0.42), (0.58, 0.56, 0.52), 0.22, 0.065,
            1550.0, _deg(45), _deg(30), 0.0, 0.065, 0.080, 1.0, 0.0, _deg(42), 0.30,
        ),
        # Expanded-polystyrene loose fill 2 x 4 cm: 4-10 kg/m^3, slippery, springy; white.
        Material(
            "Packing Peanuts", (0.96, 0.96, 0.95), (0.88, 0.88, 0.86), 0.04, 0.030,
            8.0, _deg(35), _deg(18), 5.0, 0.030, 0.040, 0.4, 0.15, _deg(40), 0.25,
        ),
        # One flat corrugated cardboard sheet: it cannot be cut by the blade nor enter the
        # scoop; its bending stiffness is represented by a large apparent cohesion.
        Material(
            "Cardboard Sheet", (0.68, 0.52, 0.36), (0.62, 0.47, 0.32), 0.03, 0.010,
            100.0, _deg(45), _deg(30), 1.0e5, 0.9, 0.9, 0.0, 0.0, _deg(89), 0.02,
            scoopable=False, flat=True,
        ),
        # Small-animal bedding, wood shavings 0.2-3 cm: ~100 kg/m^3, fluffy tangle that the
        # scoop compresses.
        Material(
            "Bedding", (0.90, 0.80, 0.58), (0.80, 0.68, 0.45), 0.10, 0.015,
            100.0, _deg(40), _deg(25), 200.0, 0.015, 0.030, 0.2, 0.50, _deg(50), 0.20,
        ),
    )
}  # fmt: skip

TRAINING_MATERIALS: tuple[str, ...] = (
    "Sand",
    "Pebbles",
    "Slate",
    "Gravel",
    "Paper Balls",
    "Corn",
    "Shredded Cardboard",
    "Mulch",
)
NOVEL_MATERIALS: tuple[str, ...] = ("Rock", "Packing Peanuts", "Cardboard Sheet", "Bedding")
MATERIAL_NAMES: tuple[str, ...] = TRAINING_MATERIALS + NOVEL_MATERIALS


def material(name: str) -> Material:
    """The material called `name`; raises UnknownMaterialError listing the valid names."""
    try:
        return MATERIALS[name]
    except KeyError:
        raise UnknownMaterialError(
            f"unknown material {name!r}; valid materials: {', '.join(MATERIAL_NAMES)}"
        ) from None


def material_index(name: str) -> int:
    """Index of `name` in MATERIAL_NAMES (the id stored in terrain grids)."""
    material(name)
    return MATERIAL_NAMES.index(name)
