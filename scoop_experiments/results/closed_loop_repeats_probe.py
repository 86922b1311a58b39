"""How each policy of the committed Table III runs spends its attempts: how often its first
scoop already reaches B, how often it scoops again at the start it just dug (or within 4.5 cm
of it), and the median volume per attempt over B; then how often a scoop reaches B first, later
on fresh ground, and later on ground the trial dug (a start within 4.5 cm of any earlier one).
Reads the closed-loop JSONs only.

    python scoop_experiments/results/closed_loop_repeats_probe.py scoop_experiments/results/closed_loop*.json
"""

from __future__ import annotations

import json
import sys

import numpy as np

NEAR_M = 0.045  # m, about half the scoop's 8 cm width plus a grid step


def summary(trials: list[dict], policy: str) -> str:
    """One line: first-scoop successes, repeated starts and median volume / B of ``policy``."""
    runs = [t for t in trials if t["policy"] == policy]
    first = sum(t["scoops"][0]["volume"] >= t["threshold"] for t in runs if t["scoops"])
    moves = [(a, b) for t in runs for a, b in zip(t["scoops"], t["scoops"][1:], strict=False)]
    gaps = np.array([np.hypot(a["x"] - b["x"], a["y"] - b["y"]) for a, b in moves])
    ratio = [s["volume"] / t["threshold"] for t in runs for s in t["scoops"]]
    deep_hard = np.mean([s["depth"] >= 0.079 and s["stiffness"] == 1 for t in runs for s in t["scoops"]])
    return (
        f"{policy:11s} first scoop reaches B {first:2d}/{len(runs)}; next start the same "
        f"{int(np.sum(gaps < 1e-6)):3d}/{gaps.size}, within {NEAR_M * 100:.1f} cm "
        f"{int(np.sum(gaps <= NEAR_M)):3d}/{gaps.size}; median volume/B {np.median(ratio):.2f}; "
        f"8 cm hard {100 * deep_hard:.0f} %"
    )


def hits(trials: list[dict], policy: str) -> str:
    """One line: per group (first scoop, later on fresh ground, later on dug ground), the share
    of ``policy``'s scoops that reach B, their count and their median volume / B."""
    groups: dict[str, list[tuple[float, bool]]] = {"first": [], "later, fresh": [], "later, dug": []}
    for t in trials:
        if t["policy"] != policy:
            continue
        for i, s in enumerate(t["scoops"]):
            dug = any(np.hypot(s["x"] - p["x"], s["y"] - p["y"]) <= NEAR_M for p in t["scoops"][:i])
            key = "first" if i == 0 else ("later, dug" if dug else "later, fresh")
            groups[key].append((s["volume"] / t["threshold"], s["volume"] >= t["threshold"]))
    cells = [
        f"{name} {100 * np.mean([h for _, h in g]):.0f} % of {len(g)} (median {np.median([v for v, _ in g]):.2f} B)"
        for name, g in groups.items()
        if g
    ]
    return f"{'':11s} reach B: " + " | ".join(cells)


def main(paths: list[str]) -> None:
    for path in paths:
        with open(path) as f:
            result = json.load(f)
        print(f"{path} (plan seed {result['protocol']['plan_seed']})")
        for policy in result["protocol"]["policies"]:
            print("  " + summary(result["trials"], policy))
            print("  " + hits(result["trials"], policy))


if __name__ == "__main__":
    main(sys.argv[1:])
