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
across tasks, so results do not depend on the order, on ``--workers`` / ``--address`` or on
resuming, and every terrain, Single ones included, changes with ``--plan-seed``. Torch runs one
thread per task (``SCOOP_CLOSED_LOOP_THREADS`` overrides it; other thread counts may round
differently).

Tasks of ``scoop_experiments.ray_exec``: a terrain's B, then each (terrain, trial, policy)
mission; in this process with ``--workers 1``, on an embedded Ray with ``--workers N``, on a
running cluster with ``--address``; each worker keeps its simulator and model across tasks.
Every finished task is one file written atomically, ``OUT.trials/terrain_XX/b.json`` (B and
its seeds) and ``OUT.trials/terrain_XX/trial_K_POLICY.json``; a rerun with the same OUT
resumes from there (a log ``OUT.trials/terrain_XX.jsonl`` of the former process pool is
imported first).

Each mission is the mission loop of the mission node (scoop_planner.mission) with in-process
ports (scoop_experiments.sim_ports). Writes ``scoop_experiments/results/closed_loop.{json,md}``.

    scoop_closed_loop [--terrains 15] [--trials 3] [--budget 20] [--b-samples 100]
                      [--policies codega-ucb greedy vol-max random] [--model PATH]
                      [--greedy-model PATH] [--plan-seed 0] [--trial-seed 0] [--workers 2]
                      [--address ADDR] [--out PATH]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from scoop_experiments.ray_exec import ExecError, RunnerSpec, Task, add_arguments, cluster_of, run_tasks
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
from scoop_planner.mission import Attempt, Mission, validate_goal
from scoop_sim import numeric_profile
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
    # Every attempt in order: the action (tray frame, m / rad, stiffness 0 soft / 1 hard), the
    # policy's predicted mean / std (m^3), its acquisition value and rank, the volume
    # measured (m^3) and the outcome code. Empty in trial files written before they were kept.
    scoops: list[dict] = field(default_factory=list)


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
    """The trial log of the former process pool (one JSON line per trial), read to resume."""
    return out.parent / f"{out.name}.trials" / f"terrain_{terrain:02d}.jsonl"


def _terrain_dir(out: Path, terrain: int) -> Path:
    """The folder of one terrain's task files: ``b.json`` and ``trial_K_POLICY.json``."""
    return out.parent / f"{out.name}.trials" / f"terrain_{terrain:02d}"


def _load_log(path: Path, b_samples: int, seeds: dict[str, int]) -> tuple[float | None, list[Trial]]:
    """B and the finished trials recorded in a former trial log (a torn last line is ignored);
    a log of other seeds (``seeds``: plan_seed, trial_seed) or another --b-samples is refused."""
    b, trials = None, []
    if not path.exists():
        return b, trials
    for line in path.read_text().splitlines():
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            continue
        if "threshold_b" in row:
            _check_b(path, row, b_samples, seeds)
            b = float(row["threshold_b"])
        else:
            trials.append(Trial(**row))
    return b, trials


def _check_b(path: Path, row: dict, b_samples: int, seeds: dict[str, int]) -> None:
    """Refuse (SystemExit with a sentence) a recorded B of another --b-samples or other seeds."""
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


def _write_json(path: Path, row: dict) -> None:
    """Write one task file atomically (temporary file + rename) and fsync it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.import.tmp")
    with tmp.open("w") as f:
        f.write(json.dumps(row) + "\n")
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _import_log(out: Path, terrain: int, b_samples: int, seeds: dict[str, int]) -> None:
    """Turn a former ``terrain_XX.jsonl`` log into task files (those not there yet), so a run
    started before the execution layer resumes."""
    b, trials = _load_log(_trial_log(out, terrain), b_samples, seeds)
    folder = _terrain_dir(out, terrain)
    if b is not None and not (folder / "b.json").exists():
        _write_json(folder / "b.json", {"threshold_b": b, "b_samples": b_samples, **seeds})
    for t in trials:
        if not (folder / _trial_name(t.trial, t.policy)).exists():
            _write_json(folder / _trial_name(t.trial, t.policy), asdict(t))


def _trial_name(trial: int, policy: str) -> str:
    return f"trial_{trial}_{policy}.json"


@dataclass(frozen=True)
class ThresholdJob:
    """The payload of a terrain's B task."""

    terrain: int
    spec: dict
    plan_seed: int
    trial_seed: int
    b_samples: int


@dataclass(frozen=True)
class TrialJob:
    """The payload of one (terrain, trial, policy) mission."""

    terrain: int
    spec: dict
    plan_seed: int
    trial_seed: int
    trial: int
    policy: str
    threshold: float
    budget: int


class ClosedLoopRunner:
    """A worker's simulator, action grid and (loaded on first need) scorer, kept for all its tasks.

    Every seed is ``task_seed(plan seed, trial seed, terrain, trial, purpose)``: B from its own
    terrain and sampling generator, each trial's terrain (the same for every policy) and the
    random policy's order; ``sim.reset`` rebuilds the terrain, so a task's file is a function of
    its payload alone, whichever worker ran what before.
    """

    def __init__(self, model: str, greedy_model: str) -> None:
        import torch

        torch.set_num_threads(int(os.environ.get("SCOOP_CLOSED_LOOP_THREADS", "1")))
        self.model, self.greedy_model = model, greedy_model
        self.sim = ScoopSim()
        self.grid = deployment_grid()
        self._scorer: tuple | None = None

    def scorer(self) -> tuple:
        if self._scorer is None:
            self._scorer = load_scorer(self.model, self.greedy_model)
        return self._scorer

    def run(self, job: ThresholdJob | TrialJob, tmp: Path) -> dict:
        """Run one task and write its JSON file to ``tmp``; returns the row plus a log line."""
        row = self._threshold(job) if isinstance(job, ThresholdJob) else self._trial(job)
        volumes = row.pop("_volumes", "")
        tmp.write_text(json.dumps(row) + "\n")
        name = _plan_name(job.spec)
        if isinstance(job, ThresholdJob):
            line = f"terrain {job.terrain} {name}: B = {row['threshold_b'] * 1e6:.1f} cm^3"
        else:
            line = (
                f"  terrain {job.terrain} trial {job.trial} {job.policy:10s} {row['code']:16s} attempts "
                f"{row['attempts']:2d} best {row['best_volume'] * 1e6:6.1f} cm^3 [{volumes}] "
                f"({row['wall_s']:.0f} s)"
            )
        return {**row, "line": line}

    def _threshold(self, job: ThresholdJob) -> dict:
        b = threshold_for(
            self.sim,
            job.spec,
            task_seed(job.plan_seed, job.trial_seed, job.terrain, 0, SEED_B_TERRAIN),
            self.grid,
            job.b_samples,
            np.random.default_rng(task_seed(job.plan_seed, job.trial_seed, job.terrain, 0, SEED_B_SAMPLES)),
        )
        return {
            "threshold_b": b,
            "b_samples": job.b_samples,
            "plan_seed": job.plan_seed,
            "trial_seed": job.trial_seed,
        }

    def _trial(self, job: TrialJob) -> dict:
        seed = partial(task_seed, job.plan_seed, job.trial_seed, job.terrain, job.trial)
        scorer, greedy_name = self.scorer() if POLICIES[job.policy].uses_model else (None, "")
        self.sim.reset(seed(SEED_TRIAL_TERRAIN), job.spec)
        ports = SimPorts(self.sim, scorer, greedy_name if job.policy == "greedy" else "")
        goal = validate_goal(
            job.threshold, job.budget, job.policy, -1.0, f"t{job.terrain}-{job.trial}-{job.policy}"
        )
        rng = np.random.default_rng(seed(SEED_RANDOM_POLICY))
        t0 = time.perf_counter()
        result = Mission(goal, self.grid, ports, lambda a, p: None, rng=rng).run()
        trial = Trial(
            job.terrain,
            _plan_name(job.spec),
            job.trial,
            job.policy,
            job.threshold,
            result.success,
            result.executed,
            result.best_volume,
            result.code.name,
            time.perf_counter() - t0,
            [scoop_row(a) for a in result.attempts],
        )
        volumes = " ".join(f"{a.volume * 1e6:.0f}" for a in result.attempts)
        # '_volumes' only feeds the log line; the file holds the Trial.
        return {**asdict(trial), "_volumes": volumes}


def scoop_row(a: Attempt) -> dict:
    """One attempt of a trial as its file keeps it (``Trial.scoops``); no prediction is None."""

    def number(v: float) -> float | None:
        return None if math.isnan(v) else float(v)

    act = a.action
    return {
        "attempt": int(a.attempt),
        "x": float(act.x),
        "y": float(act.y),
        "yaw": float(act.yaw),
        "depth": float(act.depth),
        "stiffness": int(act.stiffness),
        "predicted_mean": number(a.predicted_mean),
        "predicted_std": number(a.predicted_std),
        "acquisition": number(a.acquisition),
        "rank": int(a.rank),
        "volume": float(a.volume),
        "code": a.error_code.name,
    }


def _read(path: Path) -> dict:
    return json.loads(path.read_text())


def closed_loop_tasks(specs: list[dict], args: argparse.Namespace) -> tuple[list[Task], Callable]:
    """The B task of every terrain and the ``follow`` that adds its trial tasks once B is known
    (none for a terrain that is not scoopable)."""
    out = Path(args.out)
    n_trials = args.trials * len(args.policies)

    def b_task(ti: int, spec: dict) -> Task:
        job = ThresholdJob(ti, spec, args.plan_seed, args.trial_seed, args.b_samples)
        return Task(f"terrain_{ti:02d}/B", job, _terrain_dir(out, ti) / "b.json", follow_weight=n_trials)

    def follow(task: Task, result: Any) -> list[Task]:
        job = task.payload
        if not isinstance(job, ThresholdJob):
            return []
        b = float(_read(task.output)["threshold_b"])
        name = _plan_name(job.spec)
        if not b >= MIN_SCOOPABLE_B:
            # As the paper leaves out the unscoopable Cardboard Sheet: nothing to reach.
            tqdm.write(
                f"terrain {job.terrain} {name}: not scoopable (B below {MIN_SCOOPABLE_B * 1e6:.0f} cm^3), left out"
            )
            return []
        return [
            Task(
                f"terrain_{job.terrain:02d}/trial_{k}/{p}",
                TrialJob(job.terrain, job.spec, args.plan_seed, args.trial_seed, k, p, b, args.budget),
                _terrain_dir(out, job.terrain) / _trial_name(k, p),
            )
            for k in range(args.trials)
            for p in args.policies
        ]

    return [b_task(ti, spec) for ti, spec in enumerate(specs)], follow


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
    add_arguments(ap, "the terrains' B and trial tasks")
    ap.add_argument(
        "--out",
        default=str(RESULTS_DIR / "closed_loop"),
        help="results path without suffix; finished trials are kept in OUT.trials/ and a rerun resumes",
    )
    args = ap.parse_args(argv)

    t_all = time.perf_counter()
    specs = closed_loop_terrains(args.plan_seed)[: args.terrains]
    out = Path(args.out)
    seeds = {"plan_seed": args.plan_seed, "trial_seed": args.trial_seed}
    for ti in range(len(specs)):
        _import_log(out, ti, args.b_samples, seeds)
        b_file = _terrain_dir(out, ti) / "b.json"
        if b_file.exists():
            _check_b(b_file, _read(b_file), args.b_samples, seeds)
    cluster = cluster_of(args)
    print(
        f"scoop_closed_loop: {len(specs)} terrains x {args.trials} trials x {len(args.policies)} policies ({cluster.describe()})",
        flush=True,
    )
    warning = numeric_profile.warning_text()
    if warning:
        print(f"scoop_closed_loop: warning: {warning}", file=sys.stderr, flush=True)
    tasks, follow = closed_loop_tasks(specs, args)
    try:
        report = run_tasks(
            tasks,
            RunnerSpec(ClosedLoopRunner, (args.model, args.greedy_model)),
            cluster,
            follow=follow,
            on_result=lambda task, row: tqdm.write(row["line"]),
            unit="task",
            desc="closed loop",
        )
    except ExecError as exc:
        print(f"scoop_closed_loop: {exc}", file=sys.stderr)
        return 1
    print(report.summary())
    trials: list[Trial] = []
    left_out = []
    for ti, spec in enumerate(specs):
        folder = _terrain_dir(out, ti)
        if (folder / "b.json").exists() and not _read(folder / "b.json")["threshold_b"] >= MIN_SCOOPABLE_B:
            left_out.append(f"{ti} {_plan_name(spec)}")
            continue
        for k in range(args.trials):
            for p in args.policies:
                if (folder / _trial_name(k, p)).exists():
                    trials.append(Trial(**_read(folder / _trial_name(k, p))))
    summary = summarise(trials, args.budget, args.bootstrap_seed)
    out.parent.mkdir(parents=True, exist_ok=True)
    payload = {
        "protocol": vars(args),
        "terrains": specs,
        "summary": summary,
        "paper_table_iii": PAPER_TABLE_III,
        "left_out_not_scoopable": left_out,
        "trials": [asdict(t) for t in trials],
        "wall_s": time.perf_counter() - t_all,
        "numeric_profile": numeric_profile.profile(),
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
    return 0 if report.ok else 1


if __name__ == "__main__":
    sys.exit(main())
