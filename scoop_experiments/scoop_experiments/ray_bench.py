"""``scoop_ray_bench``: collection throughput through the execution layer, and what it means at scale.

One small collection (``--terrains`` test terrains x ``--scoops`` scoops, ``--width`` x
``--height`` px) is run four ways in the same process: the in-process loop (no Ray), an
embedded Ray with 1 and with 2 workers, and a local 2-node Ray cluster (``ray.cluster_utils``,
1 CPU a node). It prints scoops/s of each, Ray's start-up time, Ray's overhead per task in ms
(time from submission to result minus the task's own wall time, median over tasks; and the
1-worker job's wall time against the in-process loop's, per task), checks that all four wrote
the same rows, and extrapolates the paper-size databases (51 x 100 + 16 x 100 scoops) and a 10x
database to 8 / 32 / 128 cores from the measured time per task.

Ray binds the host's interface address unless it is alone with loopback: on this project's
machines run it in a loopback-only network namespace, ``--netns`` re-executes the command
under ``unshare -n`` (root, or a user namespace) and brings loopback up. Example:

    nice scoop_ray_bench --netns --terrains 4 --scoops 3
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pyarrow.parquet as pq

from scoop_experiments.collect import CollectRunner, collection_tasks, plans_for, terrain_done
from scoop_experiments.ray_exec import Cluster, Report, RunnerSpec, bring_up_loopback, run_tasks
from scoop_model.cli_args import int_in

PAPER_TASKS = (51 + 16, 100)  # terrains, scoops a terrain
CORES = (8, 32, 128)
_IN_NETNS = "SCOOP_RAY_BENCH_NETNS"


def _rows(folder: Path) -> list:
    return [pq.read_table(p).to_pylist() for p in sorted(folder.glob("*.parquet"))]


def _overhead_ms(report: Report) -> float:
    """Median over the tasks of running workers (a worker's first task also waits for its start)
    of (submission to result) - (the task's wall time), ms; NaN without such a task."""
    warm = [report.latency_s[k] - report.wall_s[k] for k in report.latency_s if k not in report.cold]
    return 1e3 * statistics.median(warm) if warm else float("nan")


def extrapolate(seconds_per_scoop: float, overhead_s: float, start_s: float) -> list[str]:
    """A markdown table: hours for the paper-size and a 10x database on 8 / 32 / 128 cores.

    One task = one terrain (its scoops run in order: each changes the terrain); ``cores``
    workers take ceil(tasks / cores) rounds of (scoops x ``seconds_per_scoop`` + ``overhead_s``),
    plus ``start_s`` once; perfect scaling of the per-core speed is assumed.
    """
    lines = ["| database | scoops | " + " | ".join(f"{c} cores (h)" for c in CORES) + " |"]
    lines.append("| --- | --- | " + " | ".join("---" for _ in CORES) + " |")
    for name, scale in (("paper size (51 + 16 terrains)", 1), ("10x (670 terrains)", 10)):
        terrains, scoops = PAPER_TASKS[0] * scale, PAPER_TASKS[1]
        task_s = scoops * seconds_per_scoop + overhead_s
        hours = [(math.ceil(terrains / c) * task_s + start_s) / 3600 for c in CORES]
        lines.append(f"| {name} | {terrains * scoops:,} | " + " | ".join(f"{h:.2f}" for h in hours) + " |")
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="scoop_ray_bench", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--terrains", type=int_in(2, 16), default=4, help="test terrains (tasks)")
    ap.add_argument("--scoops", type=int_in(1, 100), default=3, help="scoops a terrain")
    ap.add_argument("--width", type=int_in(64, 640), default=640, help="px (the databases': 640)")
    ap.add_argument("--height", type=int_in(48, 480), default=480, help="px (the databases': 480)")
    ap.add_argument("--netns", action="store_true", help="re-run under unshare -n with loopback only")
    args = ap.parse_args(argv)
    argv = sys.argv[1:] if argv is None else argv
    if args.netns and os.environ.get(_IN_NETNS) != "1":
        rest = [a for a in argv if a != "--netns"]
        root = subprocess.run(["unshare", "-n", "true"], capture_output=True).returncode == 0
        unshare = ["unshare", "-n"] if root else ["unshare", "-rn"]  # else in a user namespace
        cmd = [*unshare, sys.executable, "-m", "scoop_experiments.ray_bench", "--netns", *rest]
        return subprocess.run(cmd, env={**os.environ, _IN_NETNS: "1"}).returncode
    if args.netns:
        bring_up_loopback()

    import ray
    from ray.cluster_utils import Cluster as LocalCluster

    plans = plans_for("test", 0)[: args.terrains]
    spec = RunnerSpec(CollectRunner, (args.width, args.height))
    scoops = args.terrains * args.scoops
    results: dict[str, tuple[Report, float]] = {}
    with tempfile.TemporaryDirectory(prefix="scoop_ray_bench_") as tmp:

        def job(name: str, cluster: Cluster) -> Report:
            out = Path(tmp) / name
            tasks = collection_tasks(plans, args.scoops, 0, out)
            report = run_tasks(tasks, spec, cluster, done=terrain_done, unit="scoop", desc=name)
            if not report.ok:
                raise SystemExit(f"scoop_ray_bench: {name} failed:\n{report.summary()}")
            return report

        results["in-process loop"] = (job("in-process", Cluster(workers=1)), 0.0)
        for workers in (1, 2):
            t0 = time.perf_counter()
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
            start = time.perf_counter() - t0
            results[f"embedded Ray, {workers} worker{'s' * (workers > 1)}"] = (
                job(f"ray{workers}", Cluster(workers=workers, address="local")),
                start,
            )
            ray.shutdown()
        t0 = time.perf_counter()
        nodes = LocalCluster(initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False})
        nodes.add_node(num_cpus=1)
        nodes.wait_for_nodes()
        ray.init(address=nodes.address, log_to_driver=False)
        start = time.perf_counter() - t0
        try:
            results["2-node local cluster (1 CPU each)"] = (
                job("cluster", Cluster(address=nodes.address)),
                start,
            )
        finally:
            ray.shutdown()
            nodes.shutdown()
        same = all(
            _rows(Path(tmp) / n) == _rows(Path(tmp) / "in-process") for n in ("ray1", "ray2", "cluster")
        )

    local = results["in-process loop"][0]
    ray1 = results["embedded Ray, 1 worker"][0]
    print(
        f"\nscoop_ray_bench: {args.terrains} test terrains x {args.scoops} scoops, {args.width}x{args.height} px"
    )
    print(f"{os.cpu_count()} cores; load average {os.getloadavg()[0]:.2f} at the end\n")
    print("| run | scoops/s | job wall (s) | Ray start (s) | Ray overhead per task (ms) |")
    print("| --- | --- | --- | --- | --- |")
    for name, (report, start) in results.items():
        over = f"{_overhead_ms(report):.1f}" if report.latency_s else "-"
        print(f"| {name} | {scoops / report.elapsed_s:.3f} | {report.elapsed_s:.1f} | {start:.1f} | {over} |")
    per_task_ms = 1e3 * (ray1.elapsed_s - local.elapsed_s) / args.terrains
    print(
        f"\nRay, 1 worker against the in-process loop: {per_task_ms:+.0f} ms a task "
        f"(job wall {ray1.elapsed_s:.1f} vs {local.elapsed_s:.1f} s, worker start-up included); "
        f"rows identical in all four runs: {same}"
    )
    s_per_scoop = statistics.median(local.wall_s.values()) / args.scoops
    overhead_s = _overhead_ms(ray1) / 1e3
    print(
        f"\nExtrapolation from the in-process time per scoop ({s_per_scoop:.2f} s at "
        f"{args.width}x{args.height} px) and Ray's overhead per task "
        f"({1e3 * overhead_s:.0f} ms), one terrain a task:\n"
    )
    print("\n".join(extrapolate(s_per_scoop, overhead_s, results["embedded Ray, 1 worker"][1])))
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
