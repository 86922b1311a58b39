"""The execution layer on Ray: the same files at any scale, after a killed worker, and on resume.

Every Ray part runs in a network namespace of its own that has only loopback (``unshare -n``,
then loopback brought up with an ioctl): Ray binds the host's interface address
otherwise, and this project's tests keep all traffic on loopback. ``_in_loopback_namespace``
runs one function of this file as a script in such a namespace (``ray_exec.bring_up_loopback``); the references it is compared
with are computed in the test process, in-process (``--workers 1``, no Ray).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from scoop_experiments import ray_exec
from scoop_experiments.collect import CollectRunner, TerrainJob

pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("ray")]

COLLECT = ["--db", "test", "--scoops", "3", "--seed", "0", "--terrains", "0,5,13"]
COLLECT += ["--width", "64", "--height", "48"]
CLOSED_LOOP = ["--terrains", "2", "--trials", "1", "--budget", "2", "--b-samples", "3", "--plan-seed", "3"]
CLOSED_LOOP += ["--policies", "codega-ucb", "random"]


# ----------------------------------------------------------------------------- the namespace


def _unshare() -> list[str]:
    """``unshare -n`` (root with CAP_SYS_ADMIN), else ``unshare -rn`` (inside a user namespace,
    where containers allow one); the first that works here."""
    for cmd in (["unshare", "-n"], ["unshare", "-rn"]):
        if subprocess.run([*cmd, "true"], capture_output=True).returncode == 0:
            return cmd
    raise AssertionError("neither unshare -n nor unshare -rn works here: the Ray tests need one")


def _in_loopback_namespace(function: str, *args: str, timeout: float = 240) -> str:
    """Run ``function(*args)`` of this file in a new loopback-only network namespace; its stdout.

    Fails (never skips) where ``unshare -n`` is not permitted: the Ray tests need it.
    """
    cmd = [*_unshare(), sys.executable, __file__, function, *args]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, (
        f"{function} failed ({done.returncode}):\n{done.stdout}\n{done.stderr[-4000:]}"
    )
    return done.stdout


# ----------------------------------------------------------------------------- helpers


def _files(folder: Path, pattern: str) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob(pattern))}


def _rows(folder: Path) -> dict[str, list]:
    """Every Parquet file's columns as Python values (the bytes also hold the writer's version)."""
    import pyarrow.parquet as pq

    return {name: pq.read_table(folder / name).to_pylist() for name in _files(folder, "*.parquet")}


def _trials(out: Path) -> list[dict]:
    """The closed loop's trials without their wall times (those differ run to run)."""
    rows = json.loads(out.with_suffix(".json").read_text())["trials"]
    return [{k: v for k, v in row.items() if k != "wall_s"} for row in rows]


def _task_rows(out: Path) -> dict[str, dict]:
    folder = out.parent / f"{out.name}.trials"
    return {
        name: {k: v for k, v in json.loads(data).items() if k != "wall_s"}
        for name, data in _files(folder, "*.json").items()
    }


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> dict[str, Path]:
    """The in-process (no Ray) collection and closed loop every Ray run must reproduce."""
    from scoop_experiments import closed_loop, collect

    root = tmp_path_factory.mktemp("reference")
    assert collect.main([*COLLECT, "--out", str(root / "db"), "--workers", "1"]) == 0
    assert closed_loop.main([*CLOSED_LOOP, "--out", str(root / "cl" / "cl"), "--workers", "1"]) == 0
    return {"db": root / "db", "cl": root / "cl" / "cl"}


# ----------------------------------------------------------------------------- the bodies (in the namespace)


def embedded(root: str) -> None:
    """Embedded Ray, 2 CPUs: collection started by the command itself, then the closed loop and
    a collection whose worker is killed mid-task on a Ray started here."""
    import ray

    from scoop_experiments import closed_loop, collect

    root_ = Path(root)
    assert collect.main([*COLLECT, "--out", str(root_ / "db2"), "--workers", "2"]) == 0
    assert not ray.is_initialized()  # the command shut down the Ray it started

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    assert closed_loop.main([*CLOSED_LOOP, "--out", str(root_ / "cl2" / "cl"), "--workers", "2"]) == 0
    assert ray.is_initialized()  # a Ray it found is left running
    plans = collect.plans_for("test", 0)
    plans = [plans[i] for i in (0, 5, 13)]
    out = root_ / "killed"
    tasks = collect.collection_tasks(plans, 3, 0, out)
    spec = ray_exec.RunnerSpec(KilledOnce, (64, 48, str(root_ / "kill_marks")))
    cluster = ray_exec.Cluster(workers=2)
    report = ray_exec.run_tasks(tasks, spec, cluster, done=collect.terrain_done, quiet=True)
    marks = sorted((root_ / "kill_marks").iterdir())
    assert len(marks) == 1, marks  # one worker process was killed mid-task ...
    killed_pid = int(marks[0].read_text())
    assert report.ok and report.writes == {t.key: 1 for t in tasks}, report  # ... its task ran again
    assert killed_pid not in report.pids.values()
    assert not list(out.glob(".*")), list(out.glob(".*"))  # the killed attempt's leftovers cleared
    # A rerun of the finished job runs nothing (and makes no actor).
    stamps = {p: p.stat().st_mtime_ns for p in out.iterdir()}
    again = ray_exec.run_tasks(tasks, spec, cluster, done=collect.terrain_done, quiet=True)
    assert not again.wall_s and sorted(again.skipped) == sorted(t.key for t in tasks)
    assert {p: p.stat().st_mtime_ns for p in out.iterdir()} == stamps
    ray.shutdown()


class KilledOnce(CollectRunner):
    """The collection runner of the kill test: the first task any worker of the job gets kills
    that worker's process halfway through writing its output (the mark holds the pid); the
    retry, on the restarted worker, runs normally."""

    def __init__(self, width: int, height: int, marks: str) -> None:
        super().__init__(width, height)
        self.marks = Path(marks)

    def run(self, job: TerrainJob, tmp: Path) -> int:
        self.marks.mkdir(parents=True, exist_ok=True)
        try:
            fd = os.open(self.marks / "killed", os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            return super().run(job, tmp)
        os.write(fd, str(os.getpid()).encode())
        os.close(fd)
        tmp.write_bytes(b"PAR1 half a file")
        os.kill(os.getpid(), signal.SIGKILL)
        raise AssertionError("not reached")


def two_nodes(root: str) -> None:
    """A local 2-node cluster of 1 CPU each, joined with --address; then a collection during which
    the second node is killed (its raylet and workers, no grace) and a new node joins, as a
    cluster's autoscaler replaces a lost machine."""
    import time

    import ray
    from ray.cluster_utils import Cluster

    from scoop_experiments import closed_loop, collect

    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False})
    second = cluster.add_node(num_cpus=1)
    cluster.wait_for_nodes()
    try:
        ray.init(address=cluster.address)
        nodes = [n for n in ray.nodes() if n["Alive"]]
        assert len(nodes) == 2 and ray.cluster_resources()["CPU"] == 2, nodes
        addresses = {n["NodeManagerAddress"] for n in nodes}
        assert addresses == {"127.0.0.1"}, addresses  # loopback only
        ray.shutdown()
        assert collect.main([*COLLECT, "--out", f"{root}/db", "--address", cluster.address]) == 0
        assert closed_loop.main([*CLOSED_LOOP, "--out", f"{root}/cl/cl", "--address", cluster.address]) == 0

        # scoop_collect in a process of its own joins the cluster; this (main) thread kills the
        # second node once the first of the 3 terrains is written (both nodes run an actor, so
        # the second's is then on its first or on the last terrain) and adds a new one.
        out = Path(root) / "node_lost"
        cmd = [sys.executable, "-m", "scoop_experiments.collect", *COLLECT, "--out", str(out)]
        job = subprocess.Popen([*cmd, "--address", cluster.address], stdout=subprocess.PIPE, text=True)
        started, lost = time.monotonic(), None
        while job.poll() is None and time.monotonic() < started + 180:
            if lost is None and list(out.glob("terrain_*.parquet")):
                cluster.remove_node(second, allow_graceful=False)
                lost = time.monotonic() - started
                cluster.add_node(num_cpus=1)
            time.sleep(0.05)
        stdout = job.communicate(timeout=120)[0]
        assert job.returncode == 0, stdout
        assert lost is not None, "no terrain was written before the collection ended"
        assert "3 run, 0 already done, 0 failed" in stdout, stdout
        print(f"node lost at {lost:.1f} s of the collection")
    finally:
        cluster.shutdown()


# ----------------------------------------------------------------------------- the tests


def test_embedded_ray_gives_the_same_files_and_survives_a_killed_worker(reference, tmp_path) -> None:
    _in_loopback_namespace("embedded", str(tmp_path))
    assert _rows(tmp_path / "db2") == _rows(reference["db"])
    digest = json.loads((reference["db"] / "digest.json").read_text())
    assert json.loads((tmp_path / "db2" / "digest.json").read_text()) == digest  # what a user compares
    assert len(digest["terrains"]) == 3
    assert _rows(tmp_path / "killed") == _rows(reference["db"])
    assert _trials(tmp_path / "cl2" / "cl") == _trials(reference["cl"])
    assert _task_rows(tmp_path / "cl2" / "cl") == _task_rows(reference["cl"])
    assert {t["policy"] for t in _trials(reference["cl"])} == {"codega-ucb", "random"}


def test_a_two_node_cluster_gives_the_same_files_and_survives_a_lost_node(reference, tmp_path) -> None:
    _in_loopback_namespace("two_nodes", str(tmp_path), timeout=420)
    assert _rows(tmp_path / "db") == _rows(reference["db"])
    assert _trials(tmp_path / "cl" / "cl") == _trials(reference["cl"])
    assert _rows(tmp_path / "node_lost") == _rows(reference["db"])


def test_a_finished_collection_reruns_nothing_and_an_interrupted_one_resumes(reference, tmp_path) -> None:
    """In this process (the same layer without Ray): a rerun touches no file; a lost one is remade."""
    import shutil

    from scoop_experiments import collect

    out = tmp_path / "db"
    shutil.copytree(reference["db"], out)
    argv = [*COLLECT, "--out", str(out), "--workers", "1"]
    stamps = {p: p.stat().st_mtime_ns for p in out.glob("*.parquet")}
    assert collect.main(argv) == 0
    assert {p: p.stat().st_mtime_ns for p in out.glob("*.parquet")} == stamps
    lost = sorted(stamps)[0]
    lost.unlink()
    (out / f".{lost.name}.dead.tmp").write_bytes(b"PAR1")  # what a killed attempt leaves
    assert collect.main(argv) == 0
    assert {p for p in stamps if p.stat().st_mtime_ns == stamps[p]} == set(stamps) - {lost}
    assert _rows(out) == _rows(reference["db"]) and not list(out.glob(".*"))


def test_a_failing_task_is_listed_and_the_others_finish(tmp_path, capsys) -> None:

    tasks = [ray_exec.Task(f"t{i}", i, tmp_path / f"t{i}.txt") for i in range(4)]
    report = ray_exec.run_tasks(
        tasks, ray_exec.RunnerSpec(_FailsOnTwo), ray_exec.Cluster(workers=1), quiet=True
    )
    assert not report.ok and list(report.failed) == ["t2"] and "ValueError: no 2" in report.failed["t2"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t0.txt", "t1.txt", "t3.txt"]
    assert "FAILED t2: ValueError: no 2" in report.summary() and "3 run" in report.summary()
    with pytest.raises(ray_exec.ExecError, match="given twice"):
        ray_exec.run_tasks([tasks[0], tasks[0]], ray_exec.RunnerSpec(_FailsOnTwo), ray_exec.Cluster(1))


class _FailsOnTwo:
    def run(self, payload: int, tmp: Path) -> int:
        if payload == 2:
            raise ValueError("no 2")
        tmp.write_text(str(payload))
        return payload


if __name__ == "__main__":
    ray_exec.bring_up_loopback()
    globals()[sys.argv[1]](*sys.argv[2:])
