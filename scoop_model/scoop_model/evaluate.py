"""``scoop_evaluate``: the paper's offline evaluation on a static test database.

Table I (prediction accuracy): per test terrain, 80 random samples form the query set and the
support set is drawn from the other 20; MAE on the query set given 0/5/10-shot support, and
the MAE on the 5 largest query samples (*), averaged over terrains, draws and seeds.
Table II (simulated deployment): only the terrain's recorded actions can be chosen and the
recorded volume is the reward; adaptive models pick by UCB (mean + 2 std) given the scoops so
far, the non-adaptive mean greedily; a trial ends when the reward reaches B, the terrain's
5th-largest volume. Average and maximum attempts over terrains (Single Cardboard Sheet and
any terrain whose 5th-largest volume is below 1 cm^3 excluded as not scoopable) and seeds.
Calibration (same draws as Table I): mean squared standardised error z^2 = ((y - mean) / std)^2
over the query set (1 when the std is right), and the share of the 5 largest query samples
within mean +- 2 std, at 0/5/10 shots. Also the distribution of the per-terrain MAE reduction
from 0 to 10 shots (PNG). Volumes are reported in cm^3.

Example: ``scoop_evaluate --data runs/test --models runs/models/codega_s0 runs/models/codega_s1 ...
--out scoop_model/results``; models are grouped by the method in their header.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from collections import defaultdict
from collections.abc import Iterator
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch
from tqdm import tqdm

from scoop_model.cli_args import finite_or_none, int_in
from scoop_model.dataset import load_tasks, spec_from_json
from scoop_model.errors import ModelError
from scoop_model.model_files import load_one_model
from scoop_model.model_io import LoadedModel
from scoop_model.tasks import Task
from scoop_model.terrain_plans import MIN_SCOOPABLE_B, left_out_by_paper

SHOTS = (0, 5, 10)
QUERY = 80
TOP = 5
GAMMA = 2.0
CM3 = 1e6
LABELS = {"codega": "CoDeGa", "dkmt": "DKMT", "cnp": "CNP", "mean": "Non-adaptive"}


class Predictor(Protocol):
    """What the deployment protocol needs of a model (``LoadedModel`` is one; so are
    ``scoop_diagnose``'s reference kernels): features of a task's scoops and a posterior."""

    @property
    def adaptive(self) -> bool: ...

    def encode(self, patches: np.ndarray) -> Any: ...

    def predict(
        self,
        features_q: Any,
        depth_q: np.ndarray,
        stiffness_q: np.ndarray,
        features_s: Any,
        depth_s: np.ndarray,
        stiffness_s: np.ndarray,
        volume_s: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]: ...


def deployment_excluded(task: Task) -> bool:
    """Left out of Table II: Single Cardboard Sheet (the paper), or any terrain that is not
    scoopable (its B, the 5th-largest recorded volume, is below 1 cm^3: any scoop would reach it)."""
    return left_out_by_paper(task.composition, task.materials) or deployment_threshold(task) < MIN_SCOOPABLE_B


def prediction_errors(model: LoadedModel, task: Task, draws: int, seed: int) -> dict[int, np.ndarray]:
    """Per shot count: (draws, 4) of [MAE on query (m^3), MAE on the 5 largest query samples
    (m^3), mean z^2 on query, share of the 5 largest query samples within mean +- 2 std]."""
    rng = np.random.default_rng(seed + 104729 * task.terrain_id)
    feats = model.encode(task.patches)
    out = {k: np.zeros((draws, 4)) for k in SHOTS}
    n = len(task)
    n_query = min(QUERY, n - max(SHOTS))
    if n_query < TOP:
        raise ModelError(f"terrain {task.name} has {n} samples; Table I needs at least {max(SHOTS) + TOP}")
    for d in range(draws):
        perm = rng.permutation(n)
        query, pool = perm[:n_query], perm[n_query:]
        top = query[np.argsort(task.volume[query])[-TOP:]]
        for k in SHOTS:
            s = pool[:k]
            mean, std = model.predict(
                feats[query],
                task.depth[query],
                task.stiffness[query],
                feats[s],
                task.depth[s],
                task.stiffness[s],
                task.volume[s],
            )
            err = np.abs(mean - task.volume[query])
            z = err / np.maximum(std, 1e-12)
            is_top = np.isin(query, top)
            out[k][d] = [err.mean(), err[is_top].mean(), np.mean(z**2), np.mean(z[is_top] <= 2.0)]
    return out


def deployment_threshold(task: Task) -> float:
    """B of Table II: the terrain's 5th-largest recorded volume (m^3)."""
    return float(np.sort(task.volume)[-TOP])


def deployment_steps(
    model: Predictor, task: Task, gamma: float = GAMMA
) -> Iterator[tuple[np.ndarray, np.ndarray, int]]:
    """The Table II trial step by step: (candidates (C,), their acquisition (C,), the pick).

    Adaptive models pick by UCB (mean + gamma std) given the scoops so far, others greedily on
    the mean; the trial ends after the first pick whose recorded volume reaches B.
    """
    threshold = deployment_threshold(task)
    feats = model.encode(task.patches)
    tried: list[int] = []
    remaining = np.ones(len(task), dtype=bool)
    g = gamma if model.adaptive else 0.0
    while remaining.any():
        s = np.asarray(tried, dtype=np.int64)
        cand = np.flatnonzero(remaining)
        mean, std = model.predict(
            feats[cand],
            task.depth[cand],
            task.stiffness[cand],
            feats[s],
            task.depth[s],
            task.stiffness[s],
            task.volume[s],
        )
        acq = mean + g * std
        pick = int(cand[np.argmax(acq)])
        yield cand, acq, pick
        tried.append(pick)
        remaining[pick] = False
        if task.volume[pick] >= threshold:
            break


def deployment_attempts(model: Predictor, task: Task, gamma: float = GAMMA) -> int:
    """Attempts until a recorded reward >= the terrain's 5th-largest (UCB or greedy)."""
    return sum(1 for _ in deployment_steps(model, task, gamma))


DRAWS = 10  # random query/support draws per terrain (--draws)


def evaluate_model(
    m: LoadedModel, tasks: list[Task], draws: int = DRAWS, seed: int = 0, progress: bool = False
) -> dict:
    """One model's row: per test terrain its MAE, top-5 MAE, z^2 and coverage at SHOTS and its
    Table II attempts (None where left out). Depends only on the model, tasks, draws and seed,
    never on the other models (scoop_sweep evaluates each model as a task of its own)."""
    row: dict = {"name": m.name, "method": m.method, "terrains": []}
    for t in tqdm(tasks, desc=m.name, disable=not progress, leave=False):
        errs = prediction_errors(m, t, draws, seed)
        mae = {k: float(errs[k][:, 0].mean()) for k in SHOTS}
        top = {k: float(errs[k][:, 1].mean()) for k in SHOTS}
        z2 = {k: float(errs[k][:, 2].mean()) for k in SHOTS}
        cover = {k: float(errs[k][:, 3].mean()) for k in SHOTS}
        attempts = None if deployment_excluded(t) else deployment_attempts(m, t)
        row["terrains"].append(
            {"terrain": t.name, "mae": mae, "top": top, "z2": z2, "cover": cover, "attempts": attempts}
        )
    return row


def evaluate(
    models: list[LoadedModel], tasks: list[Task], draws: int = DRAWS, seed: int = 0, progress: bool = True
) -> dict:
    """Every number of Tables I and II and the per-terrain reductions."""
    per_model = [
        evaluate_model(m, tasks, draws, seed, progress)
        for m in tqdm(models, desc="models", disable=not progress)
    ]
    return tables(per_model, [t.name for t in tasks if deployment_excluded(t)])


def tables(per_model: list[dict], excluded: list[str]) -> dict:
    """Tables I-II, calibration and reductions from the models' rows (``evaluate_model``), in
    their order; ``excluded``: the terrains left out of Table II."""
    by_method: dict[str, list] = defaultdict(list)
    for r in per_model:
        by_method[r["method"]].append(r)
    table1, table2, calibration, reductions = [], [], [], {}
    for method, rows in by_method.items():
        ter = [t for r in rows for t in r["terrains"]]
        table1.append(
            {
                "method": LABELS.get(method, method),
                "seeds": len(rows),
                **{f"{k}-shot": CM3 * float(np.mean([t["mae"][k] for t in ter])) for k in SHOTS},
                **{f"{k}-shot*": CM3 * float(np.mean([t["top"][k] for t in ter])) for k in SHOTS},
            }
        )
        calibration.append(
            {
                "method": LABELS.get(method, method),
                "seeds": len(rows),
                **{f"z2 {k}-shot": float(np.mean([t["z2"][k] for t in ter])) for k in SHOTS},
                **{f"cover {k}-shot*": 100.0 * float(np.mean([t["cover"][k] for t in ter])) for k in SHOTS},
            }
        )
        att = [t["attempts"] for t in ter if t["attempts"] is not None]
        table2.append(
            {
                "method": LABELS.get(method, method),
                "seeds": len(rows),
                "avg_attempts": float(np.mean(att)),
                "max_attempts": int(np.max(att)),
            }
        )
        reductions[LABELS.get(method, method)] = [
            100.0 * (t["mae"][0] - t["mae"][10]) / max(t["mae"][0], 1e-12) for t in ter
        ]
    return {
        "per_model": per_model,
        "table1": table1,
        "table2": table2,
        "calibration": calibration,
        "reductions": reductions,
        "table2_excluded": excluded,
    }


def markdown(rows: list[dict], columns: list[str], fmt: dict[str, str]) -> str:
    head = "| " + " | ".join(columns) + " |\n|" + "|".join(" --- " for _ in columns) + "|\n"
    body = "".join("| " + " | ".join(format(r[c], fmt.get(c, "")) for c in columns) + " |\n" for r in rows)
    return head + body


def write_outputs(result: dict, out: Path, command: str) -> str:
    out.mkdir(parents=True, exist_ok=True)
    c1 = ["method", "seeds", *[f"{k}-shot" for k in SHOTS], *[f"{k}-shot*" for k in SHOTS]]
    c2 = ["method", "seeds", "avg_attempts", "max_attempts"]
    c3 = ["method", "seeds", *[f"z2 {k}-shot" for k in SHOTS], *[f"cover {k}-shot*" for k in SHOTS]]
    f1 = {c: ".1f" for c in c1[2:]}
    md = (
        "## Table I: prediction MAE (cm^3); * = MAE on the 5 largest query samples\n\n"
        + markdown(result["table1"], c1, f1)
        + "\n## Table II: simulated deployment, attempts to reach the 5th-largest volume\n\n"
        + markdown(result["table2"], c2, {"avg_attempts": ".1f"})
        + "\n## Calibration: mean z^2 on the query set (1 = right std); % of the 5 largest within "
        "mean +- 2 std (*)\n\n"
        + markdown(result["calibration"], c3, {**{c: ".2f" for c in c3[2:5]}, **{c: ".0f" for c in c3[5:]}})
    )
    if result.get("table2_excluded"):
        md += "\nLeft out of Table II (not scoopable): " + ", ".join(result["table2_excluded"]) + "\n"
    (out / "tables.md").write_text(f"Command: `{command}`\n\n" + md)
    for name, rows, cols in (
        ("table1.csv", result["table1"], c1),
        ("table2.csv", result["table2"], c2),
        ("calibration.csv", result["calibration"], c3),
    ):
        with open(out / name, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=cols)
            w.writeheader()
            w.writerows(rows)
    with open(out / "per_terrain.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(
            [
                "model",
                "method",
                "terrain",
                *[f"mae_{k}" for k in SHOTS],
                *[f"top_{k}" for k in SHOTS],
                *[f"z2_{k}" for k in SHOTS],
                *[f"cover_{k}" for k in SHOTS],
                "attempts",
            ]
        )
        for r in result["per_model"]:
            for t in r["terrains"]:
                w.writerow(
                    [
                        r["name"],
                        r["method"],
                        t["terrain"],
                        *[CM3 * t["mae"][k] for k in SHOTS],
                        *[CM3 * t["top"][k] for k in SHOTS],
                        *[t["z2"][k] for k in SHOTS],
                        *[t["cover"][k] for k in SHOTS],
                        t["attempts"],
                    ]
                )
    results = json.loads(json.dumps({"command": command, **result}, default=float))
    (out / "results.json").write_text(json.dumps(finite_or_none(results), indent=1, allow_nan=False))
    plot_reductions(result["reductions"], out / "mae_reduction.png")
    return md


def plot_reductions(reductions: dict[str, list[float]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5))
    all_vals = [v for vals in reductions.values() for v in vals]
    lo, hi = min([*all_vals, -50.0]), max([*all_vals, 100.0])
    bins = np.linspace(lo, hi, 25)
    for label, vals in reductions.items():
        ax.hist(vals, bins=bins, alpha=0.5, label=f"{label} (median {np.median(vals):.0f} %)")
    ax.axvline(0, color="k", lw=0.8)
    ax.set_xlabel("MAE reduction from 0-shot to 10-shot (%)")
    ax.set_ylabel("terrains x seeds")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="scoop_evaluate", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--data", required=True, help="test database (Parquet file/directory or Arrow directory)")
    ap.add_argument("--models", nargs="+", required=True, help="model paths (header .json or stem)")
    ap.add_argument(
        "--out",
        required=True,
        help="directory for tables.md, table1/table2/calibration/per_terrain CSVs, results.json, mae_reduction.png",
    )
    ap.add_argument(
        "--draws", type=int_in(1, 10_000), default=DRAWS, help="random query/support draws per terrain"
    )
    ap.add_argument("--seed", type=int_in(0, 2**31 - 1), default=0)
    ap.add_argument("--threads", type=int_in(1, 256), default=2, help="torch CPU threads")
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    try:
        models = [load_one_model(p) for p in args.models]
        specs = {json.dumps(m.header["patch"]["spec"], sort_keys=True) for m in models}
        if len(specs) != 1:
            raise ModelError(f"the models use different patch specs ({len(specs)}); evaluate them separately")
        tasks = load_tasks(
            args.data, spec_from_json(models[0].header["patch"]["spec"]), progress=not args.no_progress
        )
        result = evaluate(models, tasks, args.draws, args.seed, progress=not args.no_progress)
    except ModelError as exc:
        print(f"scoop_evaluate: {exc}", file=sys.stderr)
        return 2
    command = "scoop_evaluate " + " ".join(argv if argv is not None else sys.argv[1:])
    print(write_outputs(result, Path(args.out), command))
    return 0


if __name__ == "__main__":
    sys.exit(main())
