"""Benchmark of the simulator: wall time per scoop (fast path and full cycle) and real-time factor.

Run (in the workspace environment):
    python -m scoop_experiments.sim_benchmark                 # 8 scoops each on random terrains
    python -m scoop_experiments.sim_benchmark --scoops 20 --seed 3

Fast path: execute_action(sim, ..., full_cycle=False): the arm is put at the scoop start and only
the scoop itself (penetrate, drag, close, lift) runs through the controller and soil model.
Full cycle: approach from the parked pose, scoop, lift and transfer to the measuring pose, all
through the controller. Real-time factor = simulated seconds / wall seconds.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from scoop_planner.scoop_motion import execute_action
from scoop_sim.errors import UnreachableError
from scoop_sim.sim import ScoopSim


def _run(
    sim: ScoopSim, rng: np.random.Generator, n: int, full_cycle: bool
) -> tuple[list[float], list[float]]:
    walls, sims = [], []
    while len(walls) < n:
        sim.reset(int(rng.integers(1 << 30)))
        action = (
            rng.uniform(-0.2, 0.2),
            rng.uniform(-0.1, 0.1),
            int(rng.integers(8)) * math.pi / 4,
            rng.uniform(0.03, 0.08),
            int(rng.integers(2)),
        )
        t0 = time.perf_counter()
        try:
            res = execute_action(sim, *action, full_cycle=full_cycle)
        except UnreachableError:
            continue
        walls.append(time.perf_counter() - t0)
        sims.append(res.sim_time)
    return walls, sims


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scoops", type=int, default=8, help="scoops per mode")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    sim = ScoopSim(seed=args.seed)
    t0 = time.perf_counter()
    for s in range(3):
        sim.reset(s)
    reset_wall = (time.perf_counter() - t0) / 3
    sim.render()  # GL context and first upload
    t0 = time.perf_counter()
    for _ in range(5):
        sim.terrain.version += 1  # force the height field and texture upload, as after a scoop
        sim.render()
    render_wall = (time.perf_counter() - t0) / 5
    print(f"physics step {sim.dt * 1000:.0f} ms; reset (terrain generation) {reset_wall * 1000:.0f} ms; "
          f"640x480 RGB-D render after a terrain change {render_wall * 1000:.0f} ms")  # fmt: skip
    for mode, full in (("fast path", False), ("full cycle", True)):
        walls, sims = _run(sim, rng, args.scoops, full)
        w, s = np.array(walls), np.array(sims)
        print(
            f"{mode:10s}: {len(w)} scoops, wall {w.mean():.3f} s per scoop (min {w.min():.3f}, max {w.max():.3f}), "
            f"simulated {s.mean():.2f} s, real-time factor {s.sum() / w.sum():.1f}"
        )
    sim.close()


if __name__ == "__main__":
    main()
