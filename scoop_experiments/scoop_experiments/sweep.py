"""``scoop_sweep``: train methods x seeds (x a hyper-parameter grid) as tasks, then Tables I-II.

Replaces ``scoop_model/results/run_all.sh``. Every (method, seed, grid point) is one task of
``scoop_experiments.ray_exec`` that runs ``scoop_train`` on the offline database; its model is
``MODELS/STEM.{safetensors,json}`` with STEM = ``METHOD_sSEED`` (plus ``_NAME-VALUE`` per grid
entry), the weights moved into place first and the header last (renamed whole), so a model
whose header is there is finished and skipped on a rerun. Then each model is evaluated on the
test database as a task of its own (``scoop_model.evaluate.evaluate_model``: its row of Tables
I-II, written to ``OUT/per_model/STEM.json`` with the model's sha256, the test database, draws,
seed and threads, so that a rerun evaluates only what changed), and the tables are written to
``--out`` from the rows, as ``scoop_evaluate`` writes them over the same models.

Tasks run in this process with ``--workers 1``, on an embedded Ray with ``--workers N`` (each
task takes ``--threads`` of its CPUs), or on a cluster with ``--address`` (every node sees
MODELS and the databases at the same path). A model depends on its method, seed, grid point,
extra flags and ``--threads`` (torch's reductions depend on the thread count), never on the
workers. Flags after ``--`` go to every ``scoop_train``.

    scoop_sweep --data runs/db/offline --test runs/db/test --models runs/models \\
                --out scoop_model/results --seeds 0 1 2 --workers 3
    scoop_sweep ... --methods codega --grid lr-mean=5e-3,1e-2 --grid gamma=1,2 -- --max-epochs-mean 50
"""

from __future__ import annotations

import argparse
import hashlib
import itertools
import json
import os
import shutil
import sys
import uuid
from dataclasses import asdict, dataclass
from pathlib import Path

from scoop_experiments.ray_exec import ExecError, RunnerSpec, Task, add_arguments, cluster_of, run_tasks
from scoop_model import evaluate, train
from scoop_model.cli_args import int_in
from scoop_model.model_io import METHODS

ALL_METHODS = ("codega", "dkmt", "cnp", "mean")


class SweepError(ExecError):
    """A training of the sweep failed (scoop_train's exit code and the model's stem)."""


@dataclass(frozen=True)
class TrainJob:
    """One scoop_train run: ``argv`` (without --out), writing the model ``models/stem``."""

    stem: str
    argv: tuple[str, ...]
    models: str


class TrainRunner:
    """Runs scoop_train in the worker's process (torch and the model code imported once)."""

    def run(self, job: TrainJob, tmp: Path) -> str:
        """Train into a private folder, move the weights into place, write the header to ``tmp``."""
        models = Path(job.models)
        work = models / f".train-{job.stem}-{uuid.uuid4().hex}"
        try:
            code = train.main([*job.argv, "--out", str(work / job.stem)])
            if code != 0:
                raise SweepError(f"scoop_train exited {code} for {job.stem}")
            os.replace(work / f"{job.stem}.safetensors", models / f"{job.stem}.safetensors")
            header = json.loads((work / f"{job.stem}.json").read_text())
            # The header names the command as if it had written MODELS/STEM itself.
            command = header["training"]["command"]
            header["training"]["command"] = command.replace(str(work / job.stem), str(models / job.stem))
            tmp.write_text(json.dumps(header, indent=2, sort_keys=True) + "\n")
        finally:
            shutil.rmtree(work, ignore_errors=True)
        return job.stem


@dataclass(frozen=True)
class EvalJob:
    """One model's evaluation: its row of Tables I-II on the test database ``test``."""

    stem: str
    model: str  # the model's header (.json)
    test: str
    draws: int
    seed: int
    threads: int

    def fingerprint(self) -> dict:
        """What the row depends on: the model's bytes and the evaluation's inputs."""
        digest = hashlib.sha256()
        for part in (Path(self.model), Path(self.model).with_suffix(".safetensors")):
            digest.update(part.read_bytes())
        return {"model_sha256": digest.hexdigest(), **{k: v for k, v in asdict(self).items() if k != "model"}}


class EvalRunner:
    """Evaluates models in the worker's process; the test database is loaded once per patch spec."""

    def __init__(self) -> None:
        self._tasks: dict[tuple[str, str], list] = {}

    def run(self, job: EvalJob, tmp: Path) -> str:
        import torch

        from scoop_model.dataset import load_tasks, spec_from_json
        from scoop_model.model_files import load_one_model

        torch.set_num_threads(job.threads)
        model = load_one_model(job.model)
        spec = json.dumps(model.header["patch"]["spec"], sort_keys=True)
        if (job.test, spec) not in self._tasks:
            self._tasks[(job.test, spec)] = load_tasks(
                job.test, spec_from_json(json.loads(spec)), progress=False
            )
        tasks = self._tasks[(job.test, spec)]
        row = evaluate.evaluate_model(model, tasks, job.draws, job.seed)
        excluded = [t.name for t in tasks if evaluate.deployment_excluded(t)]
        out = {"fingerprint": job.fingerprint(), "excluded": excluded, "row": row}
        tmp.write_text(json.dumps(out, indent=1, allow_nan=True) + "\n")
        return job.stem


def _row_done(task: Task) -> bool:
    """A row is finished when it was computed from this model and these evaluation inputs."""
    try:
        return json.loads(task.output.read_text())["fingerprint"] == task.payload.fingerprint()
    except (OSError, ValueError, KeyError):
        return False


def row_from_json(row: dict) -> dict:
    """A model's row as evaluate_model returns it (JSON turned the SHOTS keys into strings)."""
    terrains = [
        {k: ({int(n): v for n, v in t[k].items()} if isinstance(t[k], dict) else t[k]) for k in t}
        for t in row["terrains"]
    ]
    return {**row, "terrains": terrains}


def eval_tasks(args: argparse.Namespace, trained: list[Task]) -> list[Task]:
    """One evaluation task per trained model, writing ``OUT/per_model/STEM.json``."""
    rows = Path(args.out) / "per_model"
    return [
        Task(
            t.key,
            EvalJob(t.key, str(t.output), args.test, args.draws, 0, args.threads),
            rows / f"{t.key}.json",
        )
        for t in trained
    ]


def patch_specs(trained: list[Task]) -> set[str]:
    """The distinct patch specs of the trained models' headers."""
    return {json.dumps(json.loads(t.output.read_text())["patch"]["spec"], sort_keys=True) for t in trained}


def grid_points(entries: list[str]) -> list[tuple[tuple[str, str], ...]]:
    """``["lr-mean=1e-3,1e-2", "gamma=1,2"]`` -> every combination as ((name, value), ...)."""
    axes = []
    for entry in entries:
        name, eq, values = entry.partition("=")
        if not eq or not name or not values or "" in values.split(","):
            raise argparse.ArgumentTypeError(f"--grid {entry!r}: write NAME=V1,V2 (a scoop_train flag name)")
        axes.append([(name.strip().removeprefix("--"), v.strip()) for v in values.split(",")])
    return list(itertools.product(*axes)) if axes else [()]


def sweep_tasks(args: argparse.Namespace, extra: list[str]) -> list[Task]:
    """One task per (seed, method, grid point): key and model stem ``METHOD_sSEED[_NAME-VALUE...]``."""
    models = Path(args.models)
    tasks = []
    for seed, method, point in itertools.product(args.seeds, args.methods, grid_points(args.grid)):
        stem = f"{method}_s{seed}" + "".join(f"_{n}-{v}" for n, v in point)
        argv = ["--method", method, "--data", args.data, "--seed", str(seed)]
        argv += ["--threads", str(args.threads), "--no-progress", *extra]
        argv += [a for n, v in point for a in (f"--{n}", v)]
        tasks.append(Task(stem, TrainJob(stem, tuple(argv), str(models)), models / f"{stem}.json"))
    return tasks


def _model_done(task: Task) -> bool:
    """A model is finished when its header and weights are both there (the header comes last)."""
    return task.output.is_file() and task.output.with_suffix(".safetensors").is_file()


def _stage(tasks: list[Task], spec: RunnerSpec, cluster, done, desc: str, threads: int) -> bool:
    """Run one stage's tasks (a model each) and print its summary; False if any failed.

    Raises:
        ExecError: the cluster could not run them.
    """
    report = run_tasks(tasks, spec, cluster, done=done, unit="model", desc=desc, cpus_per_task=threads)
    print(report.summary())
    return report.ok


def main(argv: list[str] | None = None) -> int:
    try:
        return _main(argv)
    except ExecError as exc:
        print(f"scoop_sweep: {exc}", file=sys.stderr)
        return 1


def _main(argv: list[str] | None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    extra = argv[argv.index("--") + 1 :] if "--" in argv else []
    own = argv[: argv.index("--")] if "--" in argv else argv
    ap = argparse.ArgumentParser(
        prog="scoop_sweep", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--data", required=True, help="offline database (training)")
    ap.add_argument("--test", required=True, help="test database (Tables I-II)")
    ap.add_argument("--models", required=True, help="folder of the trained models")
    ap.add_argument("--out", required=True, help="folder of the tables (scoop_evaluate --out)")
    ap.add_argument("--methods", nargs="+", default=list(ALL_METHODS), choices=sorted(METHODS))
    ap.add_argument("--seeds", nargs="+", type=int_in(0, 2**31 - 1), default=[0, 1, 2])
    ap.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="NAME=V1,V2",
        help="a scoop_train flag and its values; several --grid make every combination",
    )
    ap.add_argument("--threads", type=int_in(1, 256), default=1, help="torch threads (and CPUs) a task")
    ap.add_argument(
        "--draws",
        type=int_in(1, 10_000),
        default=evaluate.DRAWS,
        help=f"random query/support draws per test terrain (default {evaluate.DRAWS}, as scoop_evaluate)",
    )
    add_arguments(ap, "the trainings")
    args = ap.parse_args(own)
    try:
        grid_points(args.grid)
    except argparse.ArgumentTypeError as exc:
        ap.error(str(exc))
    Path(args.models).mkdir(parents=True, exist_ok=True)
    tasks = sweep_tasks(args, extra)
    cluster = cluster_of(args)
    print(f"scoop_sweep: {len(tasks)} trainings ({cluster.describe()})", flush=True)
    if not _stage(tasks, RunnerSpec(TrainRunner), cluster, _model_done, "training", args.threads):
        print("scoop_sweep: not evaluating: some trainings failed", file=sys.stderr)
        return 1
    if len(patch_specs(tasks)) != 1:
        print("scoop_sweep: the models use different patch specs: evaluate them separately", file=sys.stderr)
        return 1
    evals = eval_tasks(args, tasks)
    Path(args.out, "per_model").mkdir(parents=True, exist_ok=True)
    if not _stage(evals, RunnerSpec(EvalRunner), cluster, _row_done, "evaluation", args.threads):
        print("scoop_sweep: no tables: some evaluations failed", file=sys.stderr)
        return 1
    rows = [json.loads(t.output.read_text()) for t in evals]
    result = evaluate.tables([row_from_json(r["row"]) for r in rows], rows[0]["excluded"])
    command = "scoop_sweep " + " ".join(argv)
    print(evaluate.write_outputs(result, Path(args.out), command))
    return 0


if __name__ == "__main__":
    sys.exit(main())
