"""The execution layer of the experiments: keyed tasks run in this process or on Ray actors.

A job is a list of ``Task``: a unique key, a payload and the one file the task writes. A task
whose file is finished (``done(task)``, by default: the file exists) is skipped, so a rerun of a
finished job does nothing and an interrupted one resumes. The work itself is a *runner*: an
object built once per worker from ``RunnerSpec`` (a simulator, a renderer, a loaded model ...)
and reused for every task that worker gets; ``runner.run(payload, tmp)`` writes the task's
output to the temporary path ``tmp`` and the layer renames it into place (atomic on one file
system), so a task's file appears once, whole, or not at all.

Where it runs (``Cluster``):

- ``workers == 1`` and no address: in this process, one task after another; Ray is not
  started (tests, ``make`` targets and small jobs need no service and no network);
- ``workers > 1`` and no address, or ``address="local"``: Ray started embedded in this
  process with ``num_cpus=workers`` and no dashboard, shut down at the end;
- ``address="auto"`` or ``"ray://HOST:PORT"`` (or a GCS ``HOST:PORT``): an existing cluster is
  joined; one actor per CPU of the cluster. Every node must have this workspace installed at
  the same path (its environment, ``FORWARDED_ENV``, is passed to the workers) and see the
  output folder at the same path (a shared file system).

Faults: actors restart when their process or node dies (``max_restarts=-1``) and Ray re-runs
the task they were running (``max_task_retries``); a task that still dies (its actor
unreachable while Ray restarts it on another node: ``ActorUnavailableError``) is submitted
again up to ``RESUBMITS`` times, after a wait that doubles from 1 s to 16 s (about two
minutes in all), while the other actors go on. A lost node's actors need free CPUs elsewhere
(or a node that replaces it) to restart. An exception raised by a task is not retried (the simulator is
deterministic: it would fail again); it is recorded with the task key, the other tasks go on,
and ``Report.failed`` lists it (commands then exit 1).

Outputs never depend on the number of workers, the node a task lands on or retries, as long
as a task's result is a function of its payload alone (its seeds come from its key) and the
runner leaves no state behind that changes the next task.
"""

from __future__ import annotations

import fcntl
import os
import socket
import statistics
import struct
import sys
import time
import uuid
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from tqdm import tqdm

from scoop_sim.numeric_profile import REFERENCE_ENV

DEFAULT_WORKERS = max(1, (os.cpu_count() or 2) - 1)
TASK_RETRIES = 2  # Ray's re-runs of an actor task whose process died
RESUBMITS = 6  # then this layer's own submissions of it again, RESUBMIT_BACKOFF_S apart
RESUBMIT_BACKOFF_S = (1.0, 16.0)  # s, first and longest wait: a lost node's actor restarts elsewhere
# The workspace environment (tools/env.sh) a joined cluster's workers get from the driver, so
# nodes whose `ray start` did not source it still import the workspace (same paths assumed).
FORWARDED_ENV = (
    "PYTHONPATH",
    "LD_LIBRARY_PATH",
    "AMENT_PREFIX_PATH",
    "_ROS_WHEELS_BOOTSTRAP_COMPLETE",
    "SCOOP_ROOT",
    "MUJOCO_GL",
    "PYOPENGL_PLATFORM",
    "SCOOP_CLOSED_LOOP_THREADS",
    *REFERENCE_ENV,  # the numeric profile (scoop_sim.numeric_profile): outcomes equal on every host
)


class ExecError(Exception):
    """The base of the experiments' execution errors (bad cluster address, duplicate keys)."""


@dataclass(frozen=True)
class Task:
    """One unit of work: ``key`` names it (unique in a job), ``output`` is the file it writes,
    ``weight`` its size in the progress bar's unit (e.g. scoops), ``follow_weight`` the units
    its follow-up tasks are expected to add (``run_tasks``'s ``follow``)."""

    key: str
    payload: Any
    output: Path
    weight: int = 1
    follow_weight: int = 0


@dataclass(frozen=True)
class RunnerSpec:
    """How a worker builds its runner: ``factory(*args)`` (a module-level class or function)."""

    factory: Callable[..., Any]
    args: tuple = ()


class Runner(Protocol):
    def run(self, payload: Any, tmp: Path) -> Any:
        """Do one task: write its output to ``tmp``; return a small picklable result."""


@dataclass(frozen=True)
class Cluster:
    """Where tasks run: ``workers`` CPUs of an embedded Ray (1: in this process, no Ray) or the
    cluster at ``address`` ("local": embedded Ray even with one worker; "auto", "ray://H:P")."""

    workers: int = DEFAULT_WORKERS
    address: str | None = None

    @property
    def uses_ray(self) -> bool:
        return self.address is not None or self.workers > 1

    def describe(self) -> str:
        if not self.uses_ray:
            return "in this process"
        if self.address in (None, "local"):
            return f"embedded Ray, {self.workers} CPUs"
        return f"Ray cluster at {self.address}"


@dataclass
class Report:
    """What a job did: per key the result (``results``), the wall time of its last attempt in
    s (``wall_s``), the error of every failed task (``failed``), the keys skipped as already
    done (``skipped``), how many times each key's output was renamed into place (``writes``)
    the process id that ran each key (``pids``), on Ray the time from submission to result in s
    (``latency_s``: the task's wall time plus Ray's overhead; ``cold``: the keys that were a new
    worker's first task, whose latency includes the worker's start) and the job's wall time in
    s (``elapsed_s``)."""

    results: dict[str, Any] = field(default_factory=dict)
    wall_s: dict[str, float] = field(default_factory=dict)
    failed: dict[str, str] = field(default_factory=dict)
    skipped: list[str] = field(default_factory=list)
    writes: dict[str, int] = field(default_factory=dict)
    pids: dict[str, int] = field(default_factory=dict)
    latency_s: dict[str, float] = field(default_factory=dict)
    cold: set[str] = field(default_factory=set)
    elapsed_s: float = 0.0

    @property
    def ok(self) -> bool:
        return not self.failed

    def summary(self) -> str:
        """A few lines: tasks run / skipped / failed, median and max wall time per task (s),
        and each failure with its key."""
        lines = [
            f"tasks: {len(self.wall_s)} run, {len(self.skipped)} already done, {len(self.failed)} failed "
            f"in {self.elapsed_s:.1f} s"
        ]
        if self.wall_s:
            slowest = max(self.wall_s, key=self.wall_s.__getitem__)
            lines.append(
                f"wall time per task: median {statistics.median(self.wall_s.values()):.2f} s, "
                f"max {self.wall_s[slowest]:.2f} s ({slowest})"
            )
        for key, error in sorted(self.failed.items()):
            lines.append(f"FAILED {key}: {error}")
        return "\n".join(lines)


def output_exists(task: Task) -> bool:
    """The default ``done``: the task's file is there (it only ever appears whole)."""
    return task.output.is_file()


def _tmp_glob(output: Path) -> str:
    return f".{output.name}.*.tmp"


def _clear_stale(tasks: Iterable[Task]) -> None:
    """Remove the temporary files killed attempts left next to the tasks' outputs."""
    for folder, names in _by_folder(tasks).items():
        for name in names:
            for stale in folder.glob(_tmp_glob(Path(name))):
                stale.unlink(missing_ok=True)


def _by_folder(tasks: Iterable[Task]) -> dict[Path, set[str]]:
    out: dict[Path, set[str]] = {}
    for t in tasks:
        out.setdefault(t.output.parent, set()).add(t.output.name)
    return out


def run_one(runner: Runner, task: Task, done: Callable[[Task], bool]) -> tuple[str, Any, float, int, bool]:
    """Run one task with ``runner`` unless it is done: (key, result, wall s, pid, wrote)."""
    t0 = time.perf_counter()
    if done(task):
        return task.key, None, 0.0, os.getpid(), False
    task.output.parent.mkdir(parents=True, exist_ok=True)
    tmp = task.output.with_name(f".{task.output.name}.{uuid.uuid4().hex}.tmp")
    try:
        result = runner.run(task.payload, tmp)
        with open(tmp, "rb") as f:  # on disk before its name says it is finished
            os.fsync(f.fileno())
        os.replace(tmp, task.output)
    finally:
        tmp.unlink(missing_ok=True)
    return task.key, result, time.perf_counter() - t0, os.getpid(), True


class _Worker:
    """A Ray actor: one runner, built once, reused for every task it is given."""

    def __init__(self, spec: RunnerSpec) -> None:
        self.runner = spec.factory(*spec.args)

    def run(self, task: Task, done: Callable[[Task], bool]) -> tuple[str, Any, float, int, bool]:
        return run_one(self.runner, task, done)

    def pid(self) -> int:
        return os.getpid()


def run_tasks(
    tasks: list[Task],
    spec: RunnerSpec,
    cluster: Cluster,
    *,
    done: Callable[[Task], bool] = output_exists,
    follow: Callable[[Task, Any], list[Task]] | None = None,
    unit: str = "task",
    desc: str = "tasks",
    on_result: Callable[[Task, Any], None] | None = None,
    quiet: bool = False,
    cpus_per_task: int = 1,
) -> Report:
    """Run every task not yet ``done`` on ``cluster`` with runners built from ``spec``.

    ``follow(task, result)`` (optional, called in this process) returns the tasks a finished
    task makes possible (e.g. the trials that need a terrain's threshold); ``on_result`` sees
    every finished task's result. One tqdm bar counts ``weight`` units (throughput and ETA in
    ``unit``/s). On Ray each worker reserves ``cpus_per_task`` CPUs (a task using several
    threads). A failed task is listed in the report; the others still run.
    """
    report = Report()
    seen: set[str] = set()
    all_tasks: list[Task] = []
    queue: deque[Task] = deque()
    t0 = time.perf_counter()
    bar = tqdm(total=0, desc=desc, unit=unit, disable=quiet, file=sys.stderr, dynamic_ncols=True)

    def add(new: Iterable[Task]) -> None:
        new = list(new)
        for task in new:
            if task.key in seen:
                raise ExecError(f"task key {task.key!r} given twice")
            seen.add(task.key)
            all_tasks.append(task)
            if done(task):
                report.skipped.append(task.key)
                bar.total += task.weight + task.follow_weight
                bar.update(task.weight)
                finished(task, None, skipped=True)
            else:
                bar.total += task.weight + task.follow_weight
                queue.append(task)
        bar.refresh()

    def finished(task: Task, result: Any, skipped: bool = False) -> None:
        if on_result is not None and not skipped:
            on_result(task, result)
        if follow is not None:
            more = follow(task, result)
            bar.total -= task.follow_weight
            add(more)

    def record(task: Task, outcome: tuple[str, Any, float, int, bool]) -> None:
        key, result, wall, pid, wrote = outcome
        if not wrote:  # finished meanwhile (an earlier attempt of this task got there first)
            report.skipped.append(key)
        else:
            report.results[key], report.wall_s[key], report.pids[key] = result, wall, pid
            report.writes[key] = report.writes.get(key, 0) + 1
        bar.update(task.weight)
        bar.set_postfix_str(key, refresh=False)
        finished(task, result, skipped=not wrote)

    def fail(task: Task, error: BaseException) -> None:
        report.failed[task.key] = _one_line(error)
        bar.total -= task.follow_weight
        bar.update(task.weight)

    try:
        add(tasks)
        _clear_stale(queue)
        if not cluster.uses_ray:
            runner = None
            while queue:
                task = queue.popleft()
                if runner is None:  # built for the first task to run, kept for the others
                    runner = spec.factory(*spec.args)
                try:
                    outcome = run_one(runner, task, done)
                except Exception as exc:
                    fail(task, exc)
                    continue
                record(task, outcome)
        else:
            _run_on_ray(
                queue, spec, cluster, done, record, fail, report.latency_s, report.cold, cpus_per_task
            )
        _clear_stale(all_tasks)  # what attempts killed during this job left
    finally:
        bar.close()
        report.elapsed_s = time.perf_counter() - t0
    return report


def _one_line(error: BaseException) -> str:
    text = str(error).strip().splitlines()
    return f"{type(error).__name__}: {text[-1] if text else ''}"


def _run_on_ray(
    queue: deque[Task],
    spec: RunnerSpec,
    cluster: Cluster,
    done: Callable[[Task], bool],
    record: Callable[[Task, tuple], None],
    fail: Callable[[Task, BaseException], None],
    latency: dict[str, float],
    cold: set[str],
    cpus_per_task: int = 1,
) -> None:
    """Dispatch the queue over one actor per ``cpus_per_task`` cluster CPUs, one task in flight each."""
    import ray
    from ray.exceptions import RayActorError, RayTaskError

    if not queue:  # nothing to run: no cluster to start or join
        return
    started = connect(cluster)
    try:
        total = int(ray.cluster_resources().get("CPU", 0))
        if total < cpus_per_task:
            raise ExecError(f"a task needs {cpus_per_task} CPUs; the Ray cluster has {total}")
        cpus = total // cpus_per_task  # actors
        worker = ray.remote(num_cpus=cpus_per_task, max_restarts=-1, max_task_retries=TASK_RETRIES)(_Worker)
        actors: list[Any] = []  # made on demand, up to one per CPU
        idle: deque[Any] = deque()
        inflight: dict[Any, tuple[Any, Task, int]] = {}
        later: list[tuple[float, Any, Task, int]] = []  # (when, actor, task, attempt): resubmissions
        submitted: dict[str, float] = {}
        fresh: set[Any] = set()  # actors that have not returned a task yet
        while queue or inflight or later:
            now = time.monotonic()
            for item in [i for i in later if i[0] <= now]:
                later.remove(item)
                _, actor, task, attempt = item
                inflight[actor.run.remote(task, done)] = (actor, task, attempt)
            while queue and (idle or len(actors) < cpus):
                if not idle:
                    actors.append(worker.remote(spec))
                    idle.append(actors[-1])
                    fresh.add(actors[-1])
                actor, task = idle.popleft(), queue.popleft()
                submitted[task.key] = time.perf_counter()
                inflight[actor.run.remote(task, done)] = (actor, task, 0)
            if not inflight:  # only resubmissions wait
                time.sleep(max(0.0, min(i[0] for i in later) - time.monotonic()))
                continue
            wait_s = None if not later else max(0.0, min(i[0] for i in later) - time.monotonic())
            ready, _ = ray.wait(list(inflight), num_returns=1, timeout=wait_s)
            for ref in ready:
                actor, task, attempt = inflight.pop(ref)
                try:
                    outcome = ray.get(ref)
                except RayTaskError as exc:  # the task raised: deterministic, not retried
                    fail(task, exc.cause if exc.cause is not None else exc)
                except RayActorError as exc:  # its process or node died past Ray's own retries
                    if attempt < RESUBMITS:
                        first, longest = RESUBMIT_BACKOFF_S
                        wait = min(longest, first * 2**attempt)
                        later.append((time.monotonic() + wait, actor, task, attempt + 1))
                        continue
                    fail(task, exc)
                else:
                    latency[task.key] = time.perf_counter() - submitted[task.key]
                    if actor in fresh:
                        cold.add(task.key)
                    record(task, outcome)
                fresh.discard(actor)
                idle.append(actor)
            # Follow-up tasks may have joined the queue: loop submits them.
        for actor in actors:
            ray.kill(actor)
    finally:
        if started:
            ray.shutdown()


def connect(cluster: Cluster) -> bool:
    """Start or join Ray for ``cluster``; True when this call started or joined it (and so the
    caller shuts it down), False when Ray was already initialised in this process."""
    import ray

    if ray.is_initialized():
        return False
    quiet = {"include_dashboard": False, "log_to_driver": False, "logging_level": "ERROR"}
    if cluster.address in (None, "local"):
        ray.init(num_cpus=cluster.workers, **quiet)
    else:
        env = {k: os.environ[k] for k in FORWARDED_ENV if k in os.environ}
        try:
            ray.init(
                address=cluster.address,
                runtime_env={"env_vars": env},
                log_to_driver=False,
                logging_level="ERROR",
            )
        except (ConnectionError, ValueError, RuntimeError) as exc:
            raise ExecError(f"cannot join the Ray cluster at {cluster.address}: {exc}") from exc
    return True


def bring_up_loopback() -> None:
    """In a new network namespace (``unshare -n``): bring ``lo`` up and check it is the only
    interface, so Ray started afterwards binds 127.0.0.1 (tests and benchmarks here keep all
    traffic on loopback). Raises ``ExecError`` where another interface is present."""
    siocgifflags, siocsifflags, iff_up = 0x8913, 0x8914, 0x1
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        flags = struct.unpack("16sh", fcntl.ioctl(s, siocgifflags, struct.pack("16sh", b"lo", 0)))[1]
        fcntl.ioctl(s, siocsifflags, struct.pack("16sh", b"lo", flags | iff_up))
    names = [name for _, name in socket.if_nameindex()]
    if names != ["lo"]:
        raise ExecError(f"not in a loopback-only network namespace (interfaces: {', '.join(names)})")


def add_arguments(ap: Any, what: str) -> None:
    """The ``--workers`` and ``--address`` options of a command (``ap``: an ArgumentParser)."""
    from scoop_model.cli_args import int_in

    ap.add_argument(
        "--workers",
        type=int_in(1, 4096),
        default=DEFAULT_WORKERS,
        help=f"CPUs of the embedded Ray that runs {what} (default: cores - 1 = {DEFAULT_WORKERS}); "
        "1 runs them in this process without Ray",
    )
    ap.add_argument(
        "--address",
        default=None,
        help="join a running Ray cluster instead: 'auto' (this machine's), 'ray://HOST:PORT' "
        "(Ray Client) or 'HOST:PORT'; 'local' starts an embedded Ray even with --workers 1",
    )


def cluster_of(args: Any) -> Cluster:
    """The ``Cluster`` of parsed ``--workers`` / ``--address``."""
    return Cluster(workers=args.workers, address=args.address)
