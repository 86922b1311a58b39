"""The closed-loop test terrains: the held-out plan of 15 scoopable terrains as simulator specs.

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
