"""What decides a Rock scoop's catch: the stones the camera sees, or how deep the blade got?

Re-runs ``scoop_collect``'s own sampling (scoop_experiments.collect.collect_rows, so the actions
and outcomes are those of the database the same seed collects) on a few test terrains and, around
every scoop, reads the simulator's state: the Rock stones visible before it (their offset along and
across the drag from the scoop's start), the stones it took, how deep its blade reached and
whether it jammed. Prints per terrain how often a visible stone's centre lay in the scoop's path
(within the 8 cm opening, from the start to depth + 11 cm ahead) and how well that predicts a
catch (AUC), next to the blade's reached depth and its correlation with the commanded depth.

    source tools/env.sh
    python tools/rock_catch_probe.py --terrains 1003 1007 [--soil stone_interlock=true --soil grain_entry=clear]

Measured with it: scoop_model/results/README.md, "Stones as wide as the opening".
"""

from __future__ import annotations

import argparse
import math

import numpy as np
from scipy.stats import rankdata

import scoop_experiments.collect as collect
from scoop_sim import bowl
from scoop_sim.errors import InvalidSoilParamsError
from scoop_sim.materials import MATERIAL_NAMES
from scoop_sim.sim import ScoopSim
from scoop_sim.soil_params import SOIL_PARAMS

ROCK = MATERIAL_NAMES.index("Rock")
AHEAD = 0.11  # m past the commanded depth: the 45 deg penetration, the 6 cm drag, the bowl


def auc(score: np.ndarray, label: np.ndarray) -> float:
    """Area under the ROC curve of `score` for the bool `label` (NaN if one class is empty)."""
    label = np.asarray(label, bool)
    n1, n0 = int(label.sum()), int((~label).sum())
    if n1 == 0 or n0 == 0:
        return float("nan")
    r = rankdata(score)
    return float((r[label].sum() - n1 * (n1 + 1) / 2) / (n1 * n0))


def probe(db: str, terrains: list[int], overrides: dict[str, str], seed: int = 0) -> list[dict]:
    """One record per scoop of `terrains` (ids of database `db`), collected as scoop_collect does."""
    sim = ScoopSim(width=640, height=480, seed=0, soil_params=SOIL_PARAMS.with_overrides(overrides))
    plans = {p.terrain_id: p for p in collect.plans_for(db, seed)}
    records: list[dict] = []
    execute = collect.execute_action

    def observed(sim, x, y, yaw, depth, stiffness):
        g = sim.terrain.grains
        vis = g.surface(sim.terrain.height)
        vis = vis[g.mat[vis] == ROCK]
        before = g.present.copy()
        result = execute(sim, x, y, yaw, depth, stiffness)  # an unreachable start raises: no record
        dx, dy = g.x[vis] - x, g.y[vis] - y
        along = dx * math.cos(yaw) + dy * math.sin(yaw)
        across = -dx * math.sin(yaw) + dy * math.cos(yaw)
        in_path = (along >= -0.03) & (along <= depth + AHEAD) & (np.abs(across) <= bowl.W / 2)
        taken = np.nonzero(before & ~g.present)[0]
        taken = taken[g.mat[taken] == ROCK]
        records.append(
            {
                "terrain": current[0],
                "volume": result.volume,
                "depth": depth,
                "reached": result.reached_depth,
                "jammed": result.jammed,
                "caught": int(taken.size),
                "caught_visible": int(np.isin(taken, vis).sum()),
                "stone_in_path": bool(in_path.any()),
                "largest_in_path": float(g.d[vis][in_path].max()) if in_path.any() else 0.0,
            }
        )
        return result

    current = [0]
    collect.execute_action = observed
    try:
        for tid in terrains:
            current[0] = tid
            collect.collect_rows(sim, plans[tid], 100, seed)
    finally:
        collect.execute_action = execute
        sim.close()
    return records


def report(records: list[dict]) -> str:
    lines = []
    for tid in sorted({r["terrain"] for r in records}):
        rs = [r for r in records if r["terrain"] == tid]
        vol = np.array([r["volume"] for r in rs])
        caught = np.array([r["caught"] > 0 for r in rs])
        top5 = vol >= np.sort(vol)[-5]
        fires = np.array([r["stone_in_path"] for r in rs])
        largest = np.array([r["largest_in_path"] for r in rs])
        reached = np.array([r["reached"] for r in rs])
        commanded = np.array([r["depth"] for r in rs])
        n_caught = sum(r["caught"] for r in rs)
        lines.append(
            f"terrain {tid}: {len(rs)} scoops, {caught.sum()} caught a stone "
            f"({sum(r['caught_visible'] for r in rs)} of {n_caught} stones lay visible), "
            f"{sum(r['jammed'] for r in rs)} jammed; blade reached median {np.median(reached) * 100:.1f} cm "
            f"of {np.median(commanded) * 100:.1f} commanded (correlation {np.corrcoef(reached, commanded)[0, 1]:.2f})"
        )
        lines.append(
            f"  a visible stone's centre in the path: {fires.mean() * 100:.0f} % of scoops; "
            f"P(catch | it) {caught[fires].mean() if fires.any() else float('nan'):.2f}, "
            f"P(catch | none) {caught[~fires].mean() if (~fires).any() else float('nan'):.2f}; "
            f"AUC for a catch {auc(fires, caught):.2f}, for the 5 largest by the largest such stone "
            f"{auc(largest, top5):.2f}"
        )
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--db", default="test", choices=["test", "offline"])
    ap.add_argument("--terrains", type=int, nargs="+", default=[1003, 1007, 1012, 1015])
    ap.add_argument("--soil", action="append", default=[], metavar="NAME=VALUE")
    args = ap.parse_args()
    try:
        soil = collect.soil_overrides(args.soil)
    except (InvalidSoilParamsError, ValueError) as exc:
        ap.error(f"argument --soil: {exc}")
    print(report(probe(args.db, args.terrains, soil)))


if __name__ == "__main__":
    main()
