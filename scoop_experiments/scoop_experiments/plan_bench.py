"""Planning latency of one mission attempt: the ranked list in one ``~/plan_first`` request
against the mission's former way (screen locally with a planner of its own, plan locally, then
ask ``~/plan`` for the action that passed, and the next while planning fails).

Starts one ``trajectory_node`` in its own ROS domain (loopback only). Each round ranks the
11,520-action grid in a random order (seeded), keeps the distinct paths (stiffness twins share
one), and plans from the measuring-pose joints on the planner's branch: the same action wins
both ways (checked), so the figures compare only where the work is done and how many round
trips it takes. Prints the median and range per way and their ratio.

    python -m scoop_experiments.plan_bench [--rounds 10] [--domain-id 78]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np

from scoop_bringup.supervisor import MAX_DOMAIN_ID
from scoop_bringup.testing import call
from scoop_experiments.bench_graph import one_node_graph
from scoop_model.cli_args import int_in
from scoop_msgs.msg import ScoopAction
from scoop_msgs.srv import PlanFirstFeasible, PlanScoopTrajectory
from scoop_planner.action_grid import GridSpec, build_grid
from scoop_planner.trajectory import ScoopTrajectoryPlanner

SURFACE_Z = 0.10  # m, a flat terrain's fill level
MAX_PATHS = 2000  # the mission's max_screen_tries
MAX_PLANS = 100  # the mission's max_plan_tries


def _msg(action: tuple[float, float, float, float, int]) -> ScoopAction:
    x, y, yaw, depth, stiffness = action
    return ScoopAction(x=float(x), y=float(y), yaw=float(yaw), depth=float(depth), stiffness=int(stiffness))


def ranked_paths(seed: int) -> list[tuple[float, float, float, float, int]]:
    """The grid's actions in a random order, one per distinct path, at most MAX_PATHS."""
    grid = build_grid(GridSpec())
    order = np.random.default_rng(seed).permutation(len(grid))
    seen: set[tuple[float, float, float, float]] = set()
    out = []
    for i in order:
        x, y, yaw, depth, stiffness = grid.action(int(i))
        if (x, y, yaw, depth) not in seen:
            seen.add((x, y, yaw, depth))
            out.append((x, y, yaw, depth, int(stiffness)))
        if len(out) >= MAX_PATHS:
            break
    return out


def former_way(local: ScoopTrajectoryPlanner, plan_client, paths, q0: np.ndarray) -> tuple[int, int]:
    """The mission's former planning step: local screen + local plan, then ~/plan; (index, requests)."""
    requests = 0
    for i, (x, y, yaw, depth, stiffness) in enumerate(paths):
        if requests >= MAX_PLANS:
            break
        if local.screen(x, y, yaw, depth, SURFACE_Z, q0) is not None:
            continue
        try:
            local.plan(x, y, yaw, depth, SURFACE_Z, q0)
        except Exception:
            continue
        requests += 1
        req = PlanScoopTrajectory.Request(surface_z=SURFACE_Z, start_joints=[float(v) for v in q0])
        req.action = _msg((x, y, yaw, depth, stiffness))
        if call(plan_client, req, 60.0).error_code == PlanScoopTrajectory.Response.SUCCESS:
            return i, requests
    return -1, requests


def one_request(first_client, paths, q0: np.ndarray) -> int:
    req = PlanFirstFeasible.Request(max_plans=MAX_PLANS, start_joints=[float(v) for v in q0])
    req.actions = [_msg(p) for p in paths]
    req.surface_z = [SURFACE_Z] * len(paths)
    res = call(first_client, req, 60.0)
    return int(res.index) if res.error_code == PlanFirstFeasible.Response.SUCCESS else -1


def _summary(values: list[float]) -> str:
    ms = [v * 1e3 for v in values]
    return f"median {statistics.median(ms):7.1f} ms  (min {min(ms):.1f}, max {max(ms):.1f})"


def compare(rounds: int, domain_id: int) -> tuple[list[str], int]:
    """Plan ``rounds`` ranked lists both ways against one trajectory node in ``domain_id``.

    Returns the printed lines and an exit code (1: the node did not appear, or the two ways
    chose different paths, which the lines say)."""
    spec = {"package": "scoop_planner", "executable": "trajectory_node", "name": "scoop_trajectory"}
    with one_node_graph(spec, domain_id, "plan_bench") as (node, _sup):
        plan_client = node.create_client(PlanScoopTrajectory, "/scoop_trajectory/plan")
        first_client = node.create_client(PlanFirstFeasible, "/scoop_trajectory/plan_first")
        for c in (plan_client, first_client):
            if not c.wait_for_service(timeout_sec=120):
                return [f"plan_bench: {c.srv_name} did not appear within 120 s"], 1
        local = ScoopTrajectoryPlanner()  # the mission's former planner of its own (defaults)
        q0 = local.measure_pose_joints()
        former, batched, depth = [], [], []
        for r in range(rounds):
            paths = ranked_paths(r)
            t0 = time.perf_counter()
            i_former, _requests = former_way(local, plan_client, paths, q0)
            t1 = time.perf_counter()
            i_batched = one_request(first_client, paths, q0)
            t2 = time.perf_counter()
            if i_former != i_batched:
                return [f"plan_bench: round {r}: the two ways chose paths {i_former} and {i_batched}"], 1
            former.append(t1 - t0)
            batched.append(t2 - t1)
            depth.append(i_batched)
    return [
        f"{rounds} ranked lists of {MAX_PATHS} distinct paths; the first feasible was at ranks "
        f"{min(depth)}-{max(depth)} (median {statistics.median(depth):.0f})",
        f"former (local screen + local plan + ~/plan): {_summary(former)}",
        f"one ~/plan_first request:                    {_summary(batched)}",
        f"ratio one request / former: {statistics.median(batched) / statistics.median(former):.2f}",
    ], 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="plan_bench", description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int_in(1, 1000), default=10, help="ranked lists to plan (default 10)")
    ap.add_argument("--domain-id", type=int_in(0, MAX_DOMAIN_ID), default=78)
    args = ap.parse_args(argv)
    lines, rc = compare(args.rounds, args.domain_id)
    print("\n".join(lines), file=sys.stderr if rc else sys.stdout)
    return rc


if __name__ == "__main__":
    sys.exit(main())
