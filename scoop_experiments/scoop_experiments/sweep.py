"""``scoop_sweep``: train methods x seeds (x a hyper-parameter grid) as tasks, then Tables I-II.

Replaces ``scoop_model/results/run_all.sh``. Every (method, seed, grid point) is one task of
``scoop_experiments.ray_exec`` that runs ``scoop_train`` on the offline database; its model is
``MODELS/STEM.{safetensors,json}`` with STEM = ``METHOD_sSEED`` (plus ``_NAME-VALUE`` per grid
entry), the weights moved into place first and the header last (renamed whole), so a model
whose header is there is finished and skipped on a rerun. Then ``scoop_evaluate`` runs once over
all the models on the test database and writes the tables to ``--out``, as the script did.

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
import itertools
import json
import os
import shutil
import sys
import uuid
from dataclasses import dataclass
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


def main(argv: list[str] | None = None) -> int:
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
    ap.add_argument("--draws", default="", help="scoop_evaluate --draws (default: its own)")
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
    try:
        report = run_tasks(
            tasks,
            RunnerSpec(TrainRunner),
            cluster,
            done=_model_done,
            unit="model",
            desc="training",
            cpus_per_task=args.threads,
        )
    except ExecError as exc:
        print(f"scoop_sweep: {exc}", file=sys.stderr)
        return 1
    print(report.summary())
    if not report.ok:
        print("scoop_sweep: not evaluating: some trainings failed", file=sys.stderr)
        return 1
    ev = ["--data", args.test, "--models", *(str(t.output) for t in tasks), "--out", args.out]
    ev += ["--threads", str(args.threads), "--no-progress"] + (["--draws", args.draws] if args.draws else [])
    return evaluate.main(ev)


if __name__ == "__main__":
    sys.exit(main())
