"""Probe: where Table III's attempts go. Per policy, how often a scoop reaches B on the fresh
terrain (the first scoop of a trial) and later, on ground the trial has dug (a start within
4.5 cm of an earlier one, the blade's width) or not, with the median volume / B of each group.

    python scoop_experiments/results/closed_loop_hits_probe.py [CLOSED_LOOP_JSON ...]

Default: the committed closed_loop.json, closed_loop_plan1.json and closed_loop_plan2.json.
Reads the trials' recorded scoops only (no simulation).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
DEFAULT = [HERE / f"closed_loop{s}.json" for s in ("", "_plan1", "_plan2")]
NEAR_M = 0.045  # m, a start this close to an earlier start of the trial digs ground it dug


def groups(trials: list[dict], policy: str) -> dict[str, np.ndarray]:
    """Per group, (n, 2) rows of (volume / B, reached B) over the policy's scoops."""
    out: dict[str, list[tuple[float, bool]]] = {
        "first": [],
        "later, fresh ground": [],
        "later, dug ground": [],
    }
    for t in trials:
        if t["policy"] != policy:
            continue
        b = float(t["threshold"])
        for i, s in enumerate(t["scoops"]):
            near = any(np.hypot(s["x"] - p["x"], s["y"] - p["y"]) < NEAR_M for p in t["scoops"][:i])
            key = "first" if i == 0 else ("later, dug ground" if near else "later, fresh ground")
            out[key].append((s["volume"] / b, s["volume"] >= b))
    return {k: np.array(v, dtype=float).reshape(-1, 2) for k, v in out.items()}


def main(paths: list[str]) -> None:
    for path in paths or [str(p) for p in DEFAULT]:
        data = json.loads(Path(path).read_text())
        print(f"{Path(path).name} (plan seed {data['protocol']['plan_seed']}):")
        for policy, summary in data["summary"].items():
            cells = []
            for name, rows in groups(data["trials"], policy).items():
                if len(rows):
                    cells.append(
                        f"{name} {rows[:, 1].mean() * 100:4.0f} % of {len(rows):3d} (median {np.median(rows[:, 0]):.2f} B)"
                    )
            print(
                f"  {policy:11s} {summary['success_rate'] * 100:5.1f} % / {summary['avg_attempts']:5.2f} | "
                + " | ".join(cells)
            )


if __name__ == "__main__":
    main(sys.argv[1:])
