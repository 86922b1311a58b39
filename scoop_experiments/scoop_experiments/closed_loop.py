"""Closed-loop benchmark: the paper's Table III (physical deployment) in simulation.

Protocol (RSS 2023, Sec. VI-C): 15 test terrains (the 16 held-out terrains without the
Cardboard-Sheet-only one), 3 trials each, budget 20 attempts; CoDeGa-UCB (gamma 2) vs the
Non-adaptive deep mean (greedy) vs Vol-Max (greedy) vs a random referee (uniform over the
grid actions that plan); success rate and average / maximum attempts (a failed trial counts
its 20 attempts), each with a bootstrap 95 % interval over terrains and trials (two-stage:
terrains, then trials within each, resampled with replacement from a seeded generator, the
same draws for every policy). The RGB-D image is re-captured before every decision. The
threshold B of a terrain is the 5th largest of 100 random grid scoops on it (the paper's
definition); ``--b-samples n`` uses the ceil(n/20)-th largest of n. Trial k rebuilds the
terrain of the same plan from its own seed (the paper's manual reset gives slightly different
surfaces).

Seeds: every task (a terrain's B, one trial's terrain, the random policy's order) takes its seed
from ``task_seed(plan seed, trial seed, terrain, trial, purpose)``, never from a stream shared
across tasks, so results do not depend on the order, on ``--jobs`` or on resuming, and every
terrain, Single ones included, changes with ``--plan-seed``. Torch runs one thread per task
(``SCOOP_CLOSED_LOOP_THREADS`` overrides it; other thread counts may round differently).

Terrains run in ``--jobs`` processes; every finished trial is appended (fsync'd) to
``OUT.trials/terrain_XX.jsonl`` with the terrain's B and seeds, and a rerun with the same OUT
resumes from there.

Each mission is the mission loop of the mission node (scoop_planner.mission) with in-process
ports (scoop_experiments.sim_ports). Writes ``scoop_experiments/results/closed_loop.{json,md}``.

    scoop_closed_loop [--terrains 15] [--trials 3] [--budget 20] [--b-samples 100]
                      [--policies codega-ucb greedy vol-max random] [--model PATH]
                      [--greedy-model PATH] [--plan-seed 0] [--trial-seed 0] [--jobs 2] [--out PATH]
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from scoop_experiments.sim_ports import SimPorts
from scoop_experiments.terrains import closed_loop_terrains
from scoop_experiments.threshold import threshold_for
from scoop_model.cli_args import int_in
from scoop_model.model_io import load_model
from scoop_model.scoring import Scorer
from scoop_model.scoring_node import default_model_path
from scoop_model.terrain_plans import MIN_SCOOPABLE_B
from scoop_planner.action_grid import deployment_grid
from scoop_planner.decision import POLICIES
from scoop_planner.mission import Mission, validate_goal
from scoop_sim.sim import ScoopSim

PAPER_TABLE_III = {  # physical deployment, 15 terrains x 3 trials, budget 20
    "codega-ucb": {"avg_attempts": 3.1, "success_rate": 1.0},
    "vol-max": {"avg_attempts": 7.3, "max_attempts": 20, "success_rate": 0.911},
    "greedy": {"avg_attempts": 6.2, "success_rate": 0.844},
}
RESULTS_DIR = Path(__file__).resolve().parents[1] / "results"
# Purposes of task seeds (the last entry of the key).
SEED_TRIAL_TERRAIN, SEED_B_TERRAIN, SEED_B_SAMPLES, SEED_RANDOM_POLICY = 0, 1, 2, 3
BOOTSTRAP_RESAMPLES = 2000
FIGURES = ("success_rate", "avg_attempts", "max_attempts")


def task_seed(plan_seed: int, trial_seed: int, terrain: int, trial: int, purpose: int) -> int:
    """The seed (0 <= s < 2^32) of one task, a pure function of its key (numpy SeedSequence)."""
    key = [plan_seed, trial_seed, terrain, trial, purpose]
    return int(np.random.SeedSequence(key).generate_state(1)[0])


@dataclass
class Trial:
    terrain: int
    plan: str
    trial: int
    policy: str
    threshold: float
    success: bool
    attempts: int
    best_volume: float
    code: str
    wall_s: float


def load_scorer(model_path: str, greedy_model_path: str):
    """A Scorer with the CoDeGa model (default name) and, if given, the non-adaptive model 'greedy'."""

    main = load_model(model_path or default_model_path())
    models = {main.name: main}
    if greedy_model_path:
        models["greedy"] = load_model(greedy_model_path, name="greedy")
    return Scorer(models, main.name), ("greedy" if greedy_model_path else main.name)


def _figures(attempts: np.ndarray, success: np.ndarray) -> dict[str, float]:
    """The three figures of attempts / success arrays of any shape (failures count the budget)."""
    return {
        "success_rate": float(np.mean(success)),
        "avg_attempts": float(np.mean(attempts)),
        "max_attempts": float(np.max(attempts)),
    }


def bootstrap_intervals(
    trials: list[Trial], budget: int, resamples: int = BOOTSTRAP_RESAMPLES, seed: int = 0
) -> dict[str, dict[str, list[float]]]:
    """Per policy and figure, the bootstrap 95 % interval [lo, hi] over terrains and trials.

    Two-stage resampling with replacement: the terrains, then the trials of each drawn terrain;
    one generator seeded by ``seed``, the same draws for every policy (paired). Terrains with
    missing trials of a policy are left out of that policy's resampling (resumed runs).
    """
    out: dict[str, dict[str, list[float]]] = {}
    terrains = sorted({t.terrain for t in trials})
    trial_ids = sorted({t.trial for t in trials})
    policies = list(dict.fromkeys(t.policy for t in trials))
    rng = np.random.default_rng(seed)
    n_t, n_k = len(terrains), len(trial_ids)
    t_draw = rng.integers(n_t, size=(resamples, n_t))
    k_draw = rng.integers(n_k, size=(resamples, n_t, n_k))
    for policy in policies:
        att = np.full((n_t, n_k), np.nan)
        ok = np.full((n_t, n_k), np.nan)
        for t in trials:
            if t.policy == policy:
                i, j = terrains.index(t.terrain), trial_ids.index(t.trial)
                att[i, j] = t.attempts if t.success else budget
                ok[i, j] = float(t.success)
        full = ~np.isnan(att).any(axis=1)
        if not full.any():
            continue
        rows = np.flatnonzero(full)
        # Map the shared draws onto this policy's complete terrains.
        sel = rows[t_draw % len(rows)]
        a = att[sel[..., None], k_draw]  # (R, T, K)
        s = ok[sel[..., None], k_draw]
        stats = {
            "success_rate": s.mean(axis=(1, 2)),
            "avg_attempts": a.mean(axis=(1, 2)),
            "max_attempts": a.max(axis=(1, 2)),
        }
        out[policy] = {f: [float(v) for v in np.percentile(stats[f], [2.5, 97.5])] for f in FIGURES}
    return out


def summarise(trials: list[Trial], budget: int, seed: int = 0) -> dict[str, dict]:
    """Success rate and average/max attempts per policy (failures count the full budget), each
    with its bootstrap 95 % interval (``FIGURE_ci95``); wall time per trial for information."""
    out = {}
    intervals = bootstrap_intervals(trials, budget, seed=seed)
    for policy in dict.fromkeys(t.policy for t in trials):
        ts = [t for t in trials if t.policy == policy]
        attempts = np.array([t.attempts if t.success else budget for t in ts], dtype=np.float64)
        figures = _figures(attempts, np.array([t.success for t in ts], dtype=np.float64))
        out[policy] = {
            "trials": len(ts),
            **figures,
            "max_attempts": int(figures["max_attempts"]),
            **{f"{f}_ci95": intervals.get(policy, {}).get(f) for f in FIGURES},
            "avg_wall_s_per_trial": float(np.mean([t.wall_s for t in ts])),
        }
    return out


def per_terrain_lines(trials: list[Trial], budget: int) -> list[str]:
    """A markdown table: per terrain, B and each policy's successes and mean attempts."""
    policies = list(dict.fromkeys(t.policy for t in trials))
    lines = [
        "| terrain | B (cm^3) | " + " | ".join(f"{p} successes / mean attempts" for p in policies) + " |",
        "| --- | --- | " + " | ".join("---" for _ in policies) + " |",
    ]
    for ti in sorted({t.terrain for t in trials}):
        ts = [t for t in trials if t.terrain == ti]
        cells = []
        for p in policies:
            tp = [t for t in ts if t.policy == p]
            attempts = [t.attempts if t.success else budget for t in tp]
            cells.append(f"{sum(t.success for t in tp)}/{len(tp)}, {np.mean(attempts):.1f}" if tp else "-")
        lines.append(f"| {ti} {ts[0].plan} | {ts[0].threshold * 1e6:.1f} | " + " | ".join(cells) + " |")
    return lines


def markdown(summary: dict, args: argparse.Namespace, n_terrains: int, trials: list[Trial] = ()) -> str:
    lines = [
        "# Closed-loop deployment in simulation (the paper's Table III protocol)",
        "",
        f"{n_terrains} test terrains x {args.trials} trials, budget {args.budget}, "
        f"B = ceil(n/20)-th largest of {args.b_samples} random scoops. Command: "
        f"`scoop_closed_loop {' '.join(sys.argv[1:])}`",
        "",
        "Brackets: bootstrap 95 % intervals over terrains and trials "
        f"({BOOTSTRAP_RESAMPLES} resamples, seed {args.bootstrap_seed}).",
        "",
        "| policy | trials | success rate | avg attempts | max attempts | paper avg | paper success |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for policy, s in summary.items():
        paper = PAPER_TABLE_III.get(policy, {})
        paper_avg = paper.get("avg_attempts", "-")
        paper_success = f"{100 * paper['success_rate']:.1f} %" if paper else "-"
        lines.append(
            f"| {policy} | {s['trials']} | {_with_ci(100 * s['success_rate'], s['success_rate_ci95'], 100, '.1f')} % | "
            f"{_with_ci(s['avg_attempts'], s['avg_attempts_ci95'], 1, '.2f')} | "
            f"{_with_ci(s['max_attempts'], s['max_attempts_ci95'], 1, '.0f')} | {paper_avg} | {paper_success} |"
        )
    if trials:
        lines += ["", "Per terrain (a failed trial counts the full budget):", ""]
        lines += per_terrain_lines(list(trials), args.budget)
    return "\n".join(lines) + "\n"


def _with_ci(value: float, ci: list[float] | None, scale: float, fmt: str) -> str:
    """'value [lo, hi]' (the interval scaled by ``scale``), or the value alone without one."""
    if ci is None:
        return format(value, fmt)
    return f"{format(value, fmt)} [{format(scale * ci[0], fmt)}, {format(scale * ci[1], fmt)}]"


def _plan_name(spec: dict) -> str:
    """'composition:Material+Material' of a terrain spec (trial rows, logs, the left-out list)."""
    return f"{spec['composition']}:{'+'.join(spec['materials'])}"


def _trial_log(out: Path, terrain: int) -> Path:
    return out.parent / f"{out.name}.trials" / f"terrain_{terrain:02d}.jsonl"


def _load_log(path: Path, b_samples: int, seeds: dict[str, int]) -> tuple[float | None, list[Trial]]:
    """B and the finished trials recorded for one terrain (a torn last line is ignored); a log
    of other seeds (``seeds``: plan_seed, trial_seed) or another --b-samples is refused."""
    b, trials = None, []
    if not path.exists():
        return b, trials
    for line in path.read_text().splitlines():
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            continue
        if "threshold_b" in row:
            if row["b_samples"] != b_samples:
                raise SystemExit(
                    f"{path} holds trials with B from {row['b_samples']} random scoops, not --b-samples "
                    f"{b_samples}: use another --out or the same --b-samples"
                )
            recorded = {k: row.get(k) for k in seeds}
            if recorded != seeds:
                raise SystemExit(
                    f"{path} holds trials of seeds {recorded}, not {seeds}: use another --out or the same seeds"
                )
            b = float(row["threshold_b"])
        else:
            trials.append(Trial(**row))
    return b, trials


def _append(path: Path, row: dict) -> None:
    """Append one JSON line and fsync it: a crashed or interrupted run resumes after it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    torn = path.exists() and path.stat().st_size > 0 and not path.read_bytes().endswith(b"\n")
    with path.open("a") as f:
        f.write(("\n" if torn else "") + json.dumps(row) + "\n")
        f.flush()
        os.fsync(f.fileno())


def run_terrain(ti: int, spec: dict, args: argparse.Namespace) -> list[Trial]:
    """All trials x policies of one terrain, resuming from and appending to its trial log.

    Every seed is ``task_seed(args.plan_seed, args.trial_seed, ti, trial, purpose)``: B from its
    own terrain and sampling generator, each trial's terrain (the same for every policy) and
    the random policy's order, so the result is a function of (ti, spec, args) alone.
    """
    import torch

    torch.set_num_threads(int(os.environ.get("SCOOP_CLOSED_LOOP_THREADS", "1")))
    log = _trial_log(Path(args.out), ti)
    seeds = {"plan_seed": args.plan_seed, "trial_seed": args.trial_seed}
    b, done = _load_log(log, args.b_samples, seeds)
    done_keys = {(t.trial, t.policy) for t in done}
    todo = [(k, p) for k in range(args.trials) for p in args.policies if (k, p) not in done_keys]
    if not todo:
        return [t for t in done if t.trial < args.trials and t.policy in args.policies]
    grid = deployment_grid()
    scorer, greedy_name = (None, "")
    if any(POLICIES[p].uses_model for _, p in todo):
        scorer, greedy_name = load_scorer(args.model, args.greedy_model)
    sim = ScoopSim()
    name = _plan_name(spec)
    if b is None:
        b = threshold_for(
            sim,
            spec,
            task_seed(args.plan_seed, args.trial_seed, ti, 0, SEED_B_TERRAIN),
            grid,
            args.b_samples,
            np.random.default_rng(task_seed(args.plan_seed, args.trial_seed, ti, 0, SEED_B_SAMPLES)),
        )
        _append(log, {"threshold_b": b, "b_samples": args.b_samples, **seeds})
    print(f"terrain {ti} {name}: B = {b * 1e6:.1f} cm^3", flush=True)
    if not b >= MIN_SCOOPABLE_B:
        # As the paper leaves out the unscoopable Cardboard Sheet: nothing to reach.
        print(
            f"terrain {ti} {name}: not scoopable (B below {MIN_SCOOPABLE_B * 1e6:.0f} cm^3), left out",
            flush=True,
        )
        return []
    trials = list(done)
    for trial, policy in todo:
        sim.reset(task_seed(args.plan_seed, args.trial_seed, ti, trial, SEED_TRIAL_TERRAIN), spec)
        model = greedy_name if policy == "greedy" else ""
        ports = SimPorts(sim, scorer, model)
        goal = validate_goal(b, args.budget, policy, -1.0, f"t{ti}-{trial}-{policy}")
        rng = np.random.default_rng(task_seed(args.plan_seed, args.trial_seed, ti, trial, SEED_RANDOM_POLICY))
        t0 = time.perf_counter()
        result = Mission(goal, grid, ports, lambda a, p: None, rng=rng).run()
        wall = time.perf_counter() - t0
        t = Trial(
            ti,
            name,
            trial,
            policy,
            b,
            result.success,
            result.executed,
            result.best_volume,
            result.code.name,
            wall,
        )
        _append(log, asdict(t))
        trials.append(t)
        vols = " ".join(f"{a.volume * 1e6:.0f}" for a in result.attempts)
        print(
            f"  terrain {ti} trial {trial} {policy:10s} {result.code.name:16s} attempts {result.executed:2d} "
            f"best {result.best_volume * 1e6:6.1f} cm^3 [{vols}] ({wall:.0f} s)",
            flush=True,
        )
    return [t for t in trials if t.trial < args.trials and t.policy in args.policies]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="scoop_closed_loop", description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--terrains", type=int_in(1, 15), default=15, help="how many of the 15 test terrains (first N)"
    )
    ap.add_argument("--trials", type=int_in(1, 1000), default=3)
    ap.add_argument("--budget", type=int_in(1, 10_000), default=20)
    ap.add_argument(
        "--b-samples",
        type=int_in(1, 10_000),
        default=100,
        help="random scoops that define B per terrain",
    )
    ap.add_argument("--policies", nargs="+", default=list(POLICIES), choices=list(POLICIES))
    ap.add_argument("--model", default="", help="CoDeGa model (.json); default: scoop_model's default model")
    ap.add_argument("--greedy-model", default="", help="non-adaptive mean model; default: the CoDeGa mean")
    ap.add_argument(
        "--plan-seed",
        type=int_in(0, 2**31 - 1),
        default=0,
        help="seed of the held-out terrain plan (materials and, with the trial seed, every terrain seed)",
    )
    ap.add_argument("--trial-seed", type=int_in(0, 2**31 - 1), default=0, help="seed of B and the trials")
    ap.add_argument(
        "--bootstrap-seed", type=int_in(0, 2**31 - 1), default=0, help="seed of the bootstrap intervals"
    )
    ap.add_argument("--jobs", type=int_in(1, 64), default=1, help="terrains run in parallel processes")
    ap.add_argument(
        "--out",
        default=str(RESULTS_DIR / "closed_loop"),
        help="results path without suffix; finished trials are kept in OUT.trials/ and a rerun resumes",
    )
    args = ap.parse_args(argv)

    specs = closed_loop_terrains(args.plan_seed)[: args.terrains]
    t_all = time.perf_counter()
    trials: list[Trial] = []
    if args.jobs == 1:
        for ti, spec in enumerate(specs):
            trials += run_terrain(ti, spec, args)
    else:
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=args.jobs, mp_context=context) as pool:
            futures = [pool.submit(run_terrain, ti, spec, args) for ti, spec in enumerate(specs)]
            for future in futures:
                trials += future.result()
    trials.sort(key=lambda t: (t.terrain, t.trial, list(args.policies).index(t.policy)))
    ran = {t.terrain for t in trials}
    left_out = [f"{ti} {_plan_name(s)}" for ti, s in enumerate(specs) if ti not in ran]
    summary = summarise(trials, args.budget, args.bootstrap_seed)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    payload = {
        "protocol": vars(args),
        "terrains": specs,
        "summary": summary,
        "paper_table_iii": PAPER_TABLE_III,
        "left_out_not_scoopable": left_out,
        "trials": [asdict(t) for t in trials],
        "wall_s": time.perf_counter() - t_all,
    }
    out.with_suffix(".json").write_text(json.dumps(payload, indent=1))
    text = markdown(summary, args, len(specs), trials)
    if left_out:
        text += (
            f"\nLeft out as not scoopable (B below {MIN_SCOOPABLE_B * 1e6:.0f} cm^3: fewer than "
            f"{math.ceil(args.b_samples / 20)} of {args.b_samples} random scoops held that much): "
            + ", ".join(left_out)
            + "\n"
        )
    out.with_suffix(".md").write_text(text)
    print(text)
    print(f"results: {out.with_suffix('.json')} and {out.with_suffix('.md')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
