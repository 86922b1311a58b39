"""Benchmark: scoop trajectory planning time per action, and UR5e IK time.

Run (after ``source tools/env.sh``)::

    python -m scoop_experiments.bench_trajectory              # 60 random grid actions
    python -m scoop_experiments.bench_trajectory --actions 200 --seed 1

Prints the analytic IK time (all 8 solutions, and nearest-in-limits), batched FK time, and
for the same random actions of the paper's deployment grid (15 x 12 positions, 8 yaws, 4
depths) on a flat terrain, planned from the measuring-pose joints, once with the baseline
settings (the first version's: joint limits 1 rad/s, 2 rad/s^2, 10 rad/s^3; 0.05 m/s in the
soil; the elbow-down measuring configuration as branch reference) and once with the current
defaults: planning time per action (median, 90th percentile, max) for successes and failures,
the failure codes and the planned trajectories' durations (median, 90th percentile, max).
"""

from __future__ import annotations

import argparse
import math
import time
from collections import Counter

import numpy as np

from scoop_planner.path_timing import JointLimits
from scoop_planner.trajectory import CODE_NAMES, PlannerConfig, ScoopTrajectoryPlanner, TrajectoryError

BASELINE = PlannerConfig(
    joint_limits=JointLimits(np.full(6, 1.0), np.full(6, 2.0), np.full(6, 10.0)),
    branch_reference=(-1.15, -1.96, -2.32, -2.0, 0.42, -1.57),
    scoop_speed=0.05,
    scoop_angular_speed=0.5,
    closing_edge_speed=0.05,
    approach_speed=0.1,
    transfer_speed=0.25,
    transfer_angular_speed=1.0,
)


def _stats(values: list[float]) -> str:
    if not values:
        return "n/a"
    a = np.asarray(values) * 1e3
    return (
        f"median {np.median(a):.1f} ms, p90 {np.percentile(a, 90):.1f} ms, max {a.max():.1f} ms (n={a.size})"
    )


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--actions", type=int, default=60, help="random grid actions to plan")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--surface-z", type=float, default=0.1, help="flat terrain height in the tray frame, m")
    args = ap.parse_args(argv)

    planner = ScoopTrajectoryPlanner()
    k = planner.kinematics
    rng = np.random.default_rng(args.seed)
    qs = rng.uniform(-math.pi, math.pi, (2000, 6))
    poses = k.fk_many(qs)
    t = time.perf_counter()
    for T in poses:
        k.ik_all(T)
    ik_all = (time.perf_counter() - t) / len(poses)
    t = time.perf_counter()
    for T, q in zip(poses, qs, strict=True):
        k.ik_nearest(T, q + 0.01)
    ik_near = (time.perf_counter() - t) / len(poses)
    t = time.perf_counter()
    k.fk_many(qs)
    fk = (time.perf_counter() - t) / len(qs)
    print(
        f"IK (all solutions): {ik_all * 1e6:.1f} us/pose; IK nearest in limits: {ik_near * 1e6:.1f} us/pose"
    )
    print(f"FK (batched): {fk * 1e6:.2f} us/config")

    xs = -0.21 + 0.03 * np.arange(15)
    ys = -0.11 + 0.02 * np.arange(12)
    yaws = np.arange(8) * math.pi / 4
    depths = np.linspace(0.03, 0.08, 4)
    actions = [
        (rng.choice(xs), rng.choice(ys), rng.choice(yaws), rng.choice(depths)) for _ in range(args.actions)
    ]
    for name, config in (("baseline", BASELINE), ("current", PlannerConfig())):
        _bench_plans(name, ScoopTrajectoryPlanner(config), actions, args.surface_z)


def _bench_plans(name: str, planner: ScoopTrajectoryPlanner, actions: list[tuple], surface_z: float) -> None:
    home = planner.measure_pose_joints()
    ok_t, fail_t, durations = [], [], []
    codes: Counter[str] = Counter()
    for a in actions:
        t = time.perf_counter()
        try:
            tr = planner.plan(*a, surface_z, home)
            ok_t.append(time.perf_counter() - t)
            durations.append(tr.duration)
            codes["SUCCESS"] += 1
        except TrajectoryError as exc:
            fail_t.append(time.perf_counter() - t)
            codes[CODE_NAMES[exc.code]] += 1
    lim = planner.config.joint_limits
    print(
        f"[{name}] joint limits {lim.max_velocity[0]:g} rad/s, {lim.max_acceleration[0]:g} rad/s^2, "
        f"{lim.max_jerk[0]:g} rad/s^3; scoop {planner.config.scoop_speed:g} m/s; home {np.round(home, 2).tolist()}"
    )
    print(f"[{name}] planning, successes: {_stats(ok_t)}")
    print(f"[{name}] planning, failures:  {_stats(fail_t)}")
    print(f"[{name}] outcomes: {dict(codes)}")
    if durations:
        d = np.asarray(durations)
        print(
            f"[{name}] trajectory duration: median {np.median(d):.2f} s, p90 {np.percentile(d, 90):.2f} s, "
            f"max {d.max():.2f} s"
        )


if __name__ == "__main__":
    main()
