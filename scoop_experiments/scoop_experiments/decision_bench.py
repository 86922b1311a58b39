"""Decision-latency and attempt wall-time benchmark (prints figures; no pass/fail).

Decision latency = observation to chosen action over the full 11,520-action grid:
patches at the 1,440 distinct starts, the model's posterior for all 11,520 actions (the CNN
runs once per distinct start), UCB ranking. Baseline in the same run: one patch and one CNN
pass per action (11,520), i.e. without the distinct-start index. Also Vol-Max (height map +
swept-volume intersection + ranking) and one full attempt (observe, decide, plan, execute in
the simulator, measure) through the mission loop. Then decision to plan: the ranked list
planned in one ``~/plan_first`` request of a trajectory node (in its own ROS domain, loopback
only) against the mission's former way, a local screen and plan and then ``~/plan``
(plan_bench.compare; the same path must win both ways).

    scoop_decision_bench [--repeats 5] [--model PATH] [--no-attempt] [--plan-rounds 5] [--domain-id 78]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np

from scoop_bringup.supervisor import MAX_DOMAIN_ID
from scoop_experiments import plan_bench
from scoop_experiments.sim_ports import SimPorts
from scoop_model.cli_args import int_in
from scoop_model.deep_gp import DeepGP
from scoop_model.features import Architecture, InputScaling
from scoop_model.model_io import LoadedModel, load_model
from scoop_model.scoring import Scorer
from scoop_model.scoring_node import default_model_path
from scoop_planner.action_grid import ActionGrid, deployment_grid
from scoop_planner.decision import rank_actions
from scoop_planner.mission import Mission, SupportSet, validate_goal
from scoop_planner.vol_max import swept_intersection
from scoop_sim.sim import ScoopSim


def _time(fn, repeats: int) -> tuple[float, float]:
    """(median, min) seconds of ``fn()`` over ``repeats`` runs after one warm-up."""
    fn()
    runs = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        runs.append(time.perf_counter() - t)
    return statistics.median(runs), min(runs)


def _scorer(model_path: str):
    try:
        model = load_model(model_path or default_model_path())
        note = f"model {model.name} ({model.method})"
    except Exception as err:
        module = DeepGP(Architecture(), InputScaling()).eval()
        model = LoadedModel("untrained", "codega", {}, module)
        note = f"UNTRAINED DeepGP of the default architecture (no model: {err})"
    return Scorer({model.name: model}, model.name), note


def _per_action_grid(grid: ActionGrid) -> ActionGrid:
    """The same actions with one start per action (no sharing): the baseline's patches."""
    return ActionGrid(
        start_x=grid.x, start_y=grid.y, start_yaw=grid.yaw,
        patch_index=np.arange(len(grid), dtype=np.uint32),
        depth=grid.depth, stiffness=grid.stiffness, spec=grid.spec,
    )  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="scoop_decision_bench", description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int_in(1, 1000), default=5, help="timed runs per figure (default 5)")
    ap.add_argument("--model", default="", help="model file (default: scoop_model's committed default)")
    ap.add_argument("--seed", type=int_in(0, 2**31 - 1), default=7, help="the simulated terrain's seed")
    ap.add_argument("--no-attempt", action="store_true", help="skip the full attempt in the simulator")
    ap.add_argument(
        "--plan-rounds",
        type=int_in(0, 1000),
        default=5,
        help="ranked lists planned both ways, decision to plan (default 5; 0 = skip)",
    )
    ap.add_argument(
        "--domain-id", type=int_in(0, MAX_DOMAIN_ID), default=78, help="ROS domain of the trajectory node"
    )
    args = ap.parse_args(argv)

    import torch

    grid = deployment_grid()
    naive = _per_action_grid(grid)
    scorer, note = _scorer(args.model)
    sim = ScoopSim()
    sim.reset(args.seed, {"composition": "partition", "materials": ["Sand", "Rock"]})
    ports = SimPorts(sim, scorer)
    obs = ports.observe()
    print(f"torch threads {torch.get_num_threads()}; {note}")
    print(f"grid: {len(grid)} actions over {grid.n_starts} distinct (x, y, yaw) starts")

    rng = np.random.default_rng(0)
    patches = ports.extract_patches(obs, grid)
    k = 5
    pick = rng.choice(grid.n_starts, k, replace=False)
    support = SupportSet(
        patches.patches[pick], np.full(k, 0.05), np.ones(k, np.uint8), rng.uniform(0, 5e-5, k)
    )

    def decide(g: ActionGrid) -> int:
        scorer.clear_cache()
        p = ports.extract_patches(obs, g)
        post = ports.score(obs, p, g, support)
        return rank_actions("codega-ucb", mean=post.mean, std=post.std, gamma=2.0).best()

    def decide_volmax() -> int:
        ports.extractor._height_maps.clear()
        hm = ports.height_map(obs)
        return rank_actions("vol-max", swept_volume=swept_intersection(grid, hm)).best()

    def rank_only() -> int:
        post = ports.score(obs, patches, grid, support)
        return rank_actions("codega-ucb", mean=post.mean, std=post.std).best()

    fast, fast_min = _time(lambda: decide(grid), args.repeats)
    slow, slow_min = _time(lambda: decide(naive), max(1, args.repeats // 2))
    patch_t, _ = _time(lambda: ports.extract_patches(obs, grid), args.repeats)
    vm, vm_min = _time(decide_volmax, args.repeats)
    print("decision latency, observation -> chosen action (median / min of runs):")
    print(f"  codega-ucb, 1,440 distinct patches + index : {fast * 1e3:8.1f} / {fast_min * 1e3:.1f} ms")
    print(f"    of which patch extraction (1,440)        : {patch_t * 1e3:8.1f} ms")
    print(f"  baseline, one patch + CNN pass per action  : {slow * 1e3:8.1f} / {slow_min * 1e3:.1f} ms")
    print(f"  speed-up of the distinct-start index        : {slow / fast:8.2f} x")
    print(f"  vol-max (height map + swept volume + rank)  : {vm * 1e3:8.1f} / {vm_min * 1e3:.1f} ms")
    cached, _ = _time(rank_only, args.repeats)
    print(f"  codega-ucb with cached features (re-score)  : {cached * 1e3:8.1f} ms")

    if not args.no_attempt:
        goal = validate_goal(1.0, 1, "codega-ucb", -1.0, "bench")
        t = time.perf_counter()
        result = Mission(goal, grid, SimPorts(sim, scorer), lambda a, p: None).run()
        total = time.perf_counter() - t
        a = result.attempts[-1]
        stages = ", ".join(f"{k} {v:.2f} s" for k, v in a.timings.items())
        print(
            f"one full attempt in the simulator: {total:.2f} s wall ({stages}); volume {a.volume * 1e6:.1f} cm^3"
        )
    if args.plan_rounds:
        print("decision to plan, the ranked list to its first feasible trajectory:")
        lines, rc = plan_bench.compare(args.plan_rounds, args.domain_id)
        print("\n".join(f"  {line}" for line in lines))
        if rc:
            return rc
    return 0


if __name__ == "__main__":
    sys.exit(main())
