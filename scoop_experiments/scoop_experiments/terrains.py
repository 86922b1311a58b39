"""The terrains of the experiments as simulator specs: the closed loop's held-out plan of 15
scoopable terrains and the two terrains of the paper's Fig. 7.

Shared by the closed-loop protocol (``scoop_closed_loop``) and ``scoop_mission``'s terrain
choice; light on purpose (no torch, no MuJoCo), so the mission CLI starts in a second.
"""

from __future__ import annotations

from scoop_model.terrain_plans import held_out_plans, left_out_by_paper
from scoop_sim.materials import NOVEL_MATERIALS, TRAINING_MATERIALS


def closed_loop_terrains(seed: int = 0) -> list[dict]:
    """The 15 closed-loop test terrains as simulator specs (composition in lower case)."""
    plans = held_out_plans(list(NOVEL_MATERIALS), list(TRAINING_MATERIALS), seed=seed)
    specs = []
    for p in plans:
        if left_out_by_paper(p.composition, p.materials):
            continue
        specs.append({"composition": p.composition.lower(), "materials": list(p.materials)})
    return specs


# The two physical trials of the paper's Fig. 7 (Sec. V-D). On the first the deep mean
# predicts more on the unscoopable Cardboard Sheet than on the Gravel beside it; on the
# second the Packing Peanuts look promising but a Slate layer lies under them. Both need
# what a few scoops reveal.
FIG7_TERRAINS: dict[str, dict] = {
    "gravel-cardboard": {"composition": "partition", "materials": ["Gravel", "Cardboard Sheet"]},
    "peanuts-slate-shredded": {
        "composition": "layers",
        "materials": ["Packing Peanuts", "Slate", "Shredded Cardboard"],
    },
}
DEFAULT_MISSION_TERRAIN = "gravel-cardboard"
TEST_TERRAIN = "test"  # scoop_mission --terrain test: the closed loop's held-out terrain --seed (mod 15)
TERRAIN_CHOICES: tuple[str, ...] = (*FIG7_TERRAINS, TEST_TERRAIN)


def mission_terrain(name: str, seed: int) -> dict:
    """The spec of ``scoop_mission --terrain name --seed seed``.

    A Fig. 7 terrain by name (``seed`` then only shapes it: topography, grains), or, for
    ``test``, the held-out plan's terrain ``seed`` mod 15. Raises ValueError naming the
    valid names.
    """
    if name in FIG7_TERRAINS:
        return {k: (list(v) if isinstance(v, list) else v) for k, v in FIG7_TERRAINS[name].items()}
    if name == TEST_TERRAIN:
        specs = closed_loop_terrains(0)
        return specs[seed % len(specs)]
    raise ValueError(f"unknown terrain {name!r}: one of {', '.join(TERRAIN_CHOICES)}")
