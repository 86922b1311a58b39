"""The required volume B by the paper's rule: the 5th largest of 100 random scoops on the terrain.

The paper sets each test terrain's B from 100 random scoops on it (Sec. V-C). The closed loop
(``scoop_closed_loop``) and ``scoop_mission`` both use :func:`threshold_for`; the mission,
which needs B before its goal, gets it from :func:`cached_threshold`: computed once in this
process with the simulator (about a minute on this 2-core machine) and kept in a small JSON
cache keyed by the terrain spec, the seed, the number of scoops and a fingerprint of the
simulator's source, so a changed simulator never reuses a stale B.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

CACHE_ENV = "SCOOP_CACHE_DIR"  # where the cache lives (default ~/.cache/scoop)
CACHE_FILE = "thresholds.json"


def threshold_for(
    sim,
    spec: dict,
    seed: int,
    grid,
    samples: int,
    rng: np.random.Generator,
    progress: Callable[[int], None] | None = None,
) -> float:
    """B (m^3): the ceil(samples / 20)-th largest volume of ``samples`` random grid scoops (5th of 100).

    The terrain ``(spec, seed)`` is made once and scooped ``samples`` times at grid actions drawn
    without replacement by ``rng``; an action the arm cannot execute is skipped. ``progress`` is
    called with 1 after each scoop. NaN when no scoop could be executed.
    """
    from scoop_planner.scoop_motion import execute_action

    sim.reset(seed, spec)
    volumes = []
    for index in rng.choice(len(grid), size=samples, replace=False):
        x, y, yaw, depth, stiffness = grid.action(int(index))
        try:
            volumes.append(execute_action(sim, x, y, yaw, depth, stiffness).volume)
        except Exception:
            continue
        finally:
            if progress is not None:
                progress(1)
    k = max(1, math.ceil(len(volumes) / 20))
    return float(np.sort(volumes)[-k]) if volumes else float("nan")


def sim_fingerprint() -> str:
    """sha256 (16 hex) of the simulator's source and the cell description it reads."""
    import scoop_description
    import scoop_sim

    h = hashlib.sha256()
    roots = [Path(scoop_sim.__file__).parent, Path(scoop_description.__file__).parent]
    for root in roots:
        for path in sorted(p for p in root.rglob("*") if p.suffix in (".py", ".yaml", ".xml")):
            h.update(path.name.encode())
            h.update(path.read_bytes())
    return h.hexdigest()[:16]


def threshold_key(spec: dict, seed: int, samples: int, fingerprint: str) -> str:
    """The cache key of one B: terrain spec, terrain seed, scoops and simulator fingerprint."""
    text = json.dumps(
        {"spec": spec, "seed": int(seed), "samples": int(samples), "sim": fingerprint}, sort_keys=True
    )
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def cache_dir() -> Path:
    """$SCOOP_CACHE_DIR, else ~/.cache/scoop."""
    return Path(os.environ.get(CACHE_ENV) or Path.home() / ".cache" / "scoop")


def cached_threshold(
    spec: dict, seed: int, samples: int = 100, directory: Path | None = None, show_progress: bool = True
) -> tuple[float, bool]:
    """(B in m^3, whether it came from the cache) for the terrain ``(spec, seed)``.

    On a miss, B is computed with a fresh ScoopSim (the terrain the mission's simulator makes
    from the same spec and seed) and the random scoops drawn from a generator of ``seed``
    alone; the result is written to the cache atomically. A cache that cannot be read or
    written is ignored (B is then computed each time).
    """
    from tqdm import tqdm

    from scoop_planner.action_grid import deployment_grid
    from scoop_sim.sim import ScoopSim

    path = (directory or cache_dir()) / CACHE_FILE
    key = threshold_key(spec, seed, samples, sim_fingerprint())
    try:
        table = json.loads(path.read_text())
    except (OSError, ValueError):
        table = {}
    entry = table.get(key) if isinstance(table, dict) else None
    if isinstance(entry, dict) and isinstance(entry.get("threshold"), float):
        return entry["threshold"], True
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), int(samples), 20]))
    with tqdm(
        total=samples, desc="B: random scoops", unit="scoop", disable=not show_progress, leave=False
    ) as bar:
        b = threshold_for(ScoopSim(), spec, seed, deployment_grid(), samples, rng, progress=bar.update)
    if not isinstance(table, dict):
        table = {}
    table[key] = {"threshold": b, "spec": spec, "seed": int(seed), "samples": int(samples)}
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps(table, indent=1))
        tmp.replace(path)
    except OSError:
        pass
    return b, False
