"""An attempt's overhead outside arm motion in the sim graph, and the whole-grid ScoreActions round
trip, each with float32 patches (the former transport) against packed ones (issue 15, item 5).

1. **Round trip**: one ``scoring_node`` (the committed default model) in its own ROS domain;
   ``--rounds`` sequential full-grid requests (1,440 distinct 4x32x32 extracted-style patches,
   11,520 candidates, a 5-scoop support set, no feature cache: a new observation each time, as
   in a mission), once with float32 ``patches`` and once packed (``patch_rgb`` + ``patch_depth``).
   Prints the median and range of each, their ratio, and the 0.25 s target.
2. **Mission**: ``scoop_mission`` on the sim graph with an unreachable B (1 m^3), so every one of
   ``--attempts`` attempts runs; per-stage medians from the mission's record, and the median
   overhead outside arm motion (every stage but ``move`` and ``execute``) against the 1.0 s
   target, and how much of observe..plan ran during the move (early capture). ``--baseline``
   runs the same mission first as it was before: float32 patches both ways and the capture
   after the move's end (``patches.packed: false``, ``observe.early_capture: false``), then
   packed patches with the capture after the move, for the before / after of each change;
   ``--camera-rates 2 6`` runs it once per simulated camera rate (each capture waits for a
   frame newer than its request).

    python -m scoop_experiments.overhead_bench [--rounds 8] [--attempts 10] [--baseline] [--skip-mission]

Figures depend on the machine's load: run it on a quiet machine, both variants in one run.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import yaml

from scoop_bringup.launch_cli import resolve_graph
from scoop_bringup.supervisor import MAX_DOMAIN_ID
from scoop_experiments.bench_graph import one_node_graph
from scoop_experiments.scoring_load_bench import N_PATCHES, PER_PATCH, full_grid_score_request, summary
from scoop_model.cli_args import float_in, int_in
from scoop_model.conversions import request_to_msg
from scoop_msgs.srv import ScoreActions
from scoop_planner.mission import MOTION_STAGES, OVERLAP, STAGES, overhead
from scoop_planner.mission_record import read_record

ROUND_TRIP_TARGET_S = 0.25
OVERHEAD_TARGET_S = 1.0


def round_trips(rounds: int, domain_id: int) -> dict[str, list[float]]:
    """Seconds from sending to the answer of each full-grid request, per transport."""
    spec = {
        "package": "scoop_model",
        "executable": "scoring_node",
        "name": "scoop_scorer",
        "parameters": [{}],
    }
    req = full_grid_score_request(0)
    messages = {"float32": request_to_msg(req), "packed": request_to_msg(req, packed=True)}
    with one_node_graph(spec, domain_id, "overhead_bench") as (node, _sup):
        client = node.create_client(ScoreActions, "/scoop_scorer/score_actions")
        if not client.wait_for_service(timeout_sec=120):
            raise SystemExit("overhead_bench: /scoop_scorer/score_actions did not appear within 120 s")

        def call(msg) -> float:
            t = time.monotonic()
            future = client.call_async(msg)
            while not future.done():
                time.sleep(0.001)
            res = future.result()
            if res.error_code != ScoreActions.Response.SUCCESS:
                raise SystemExit(f"overhead_bench: scoring failed ({res.error_code}): {res.error_msg}")
            return time.monotonic() - t

        for msg in messages.values():  # warm-up: the model's first call, the transport's buffers
            call(msg)
        times: dict[str, list[float]] = {k: [] for k in messages}
        for _ in range(rounds):  # interleaved, so a load change hits both alike
            for kind, msg in messages.items():
                times[kind].append(call(msg))
        sizes = {
            k: (len(m.patches) * 4 + len(m.patch_rgb) + len(m.patch_depth) * 4) / 1e6
            for k, m in messages.items()
        }
    print(
        f"ScoreActions round trip, full grid ({N_PATCHES} patches, {N_PATCHES * PER_PATCH} candidates), {rounds} rounds:"
    )
    for kind, values in times.items():
        print(f"  {kind:8s} {sizes[kind]:5.1f} MB of patches: {summary(values, 3)}")
    ratio = statistics.median(times["float32"]) / statistics.median(times["packed"])
    best = statistics.median(times["packed"])
    verdict = "meets" if best <= ROUND_TRIP_TARGET_S else "misses"
    print(f"  packed is {ratio:.2f}x faster; {best:.3f} s {verdict} the {ROUND_TRIP_TARGET_S} s target")
    return times


@dataclass(frozen=True)
class Variant:
    """One mission run of the bench: the mission node's transport and capture timing."""

    packed: bool = True  # patches.packed
    early_capture: bool = True  # observe.early_capture
    camera_rate: float | None = None  # the simulator's camera_rate, Hz (None: the graph's)

    @property
    def key(self) -> str:
        return f"packed_{self.packed}_early_{self.early_capture}_camera_{self.camera_rate}".lower()

    @property
    def label(self) -> str:
        label = "packed patches" if self.packed else "float32 patches"
        label += ", early capture" if self.early_capture else ", capture after the move"
        return label + (f", camera {self.camera_rate:g} Hz" if self.camera_rate is not None else "")


def _graph_file(variant: Variant, directory: Path) -> Path:
    """sim_mission.yaml with the mission node's patches.packed and observe.early_capture set (and
    the sim's camera_rate)."""
    graph = yaml.safe_load(Path(resolve_graph("sim_mission")).read_text())
    for entry in graph["nodes"]:
        if entry.get("name") == "scoop_mission":
            entry.setdefault("parameters", []).append(
                {"patches.packed": variant.packed, "observe.early_capture": variant.early_capture}
            )
        if entry.get("name") == "scoop_sim" and variant.camera_rate is not None:
            entry.setdefault("parameters", []).append({"camera_rate": variant.camera_rate})
    path = directory / f"sim_mission_{variant.key}.yaml"
    path.write_text(yaml.safe_dump(graph, sort_keys=False))
    return path


def mission_stage_times(
    variant: Variant, attempts: int, seed: int, directory: Path
) -> list[dict[str, float]]:
    """Run scoop_mission on the sim graph (B unreachable) and read each attempt's stage times (s)."""
    out = directory / f"mission_{variant.key}"
    cmd = [
        "scoop_mission", "--graph", str(_graph_file(variant, directory)), "--threshold", "1.0",
        "--budget", str(attempts), "--seed", str(seed), "--mission-id", "overhead", "--out", str(out),
    ]  # fmt: skip
    print(f"[overhead_bench] {' '.join(cmd)}", flush=True)
    proc = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    record = out / "records" / "overhead.mcap"
    if not record.exists():
        sys.stdout.write(proc.stdout[-4000:])
        raise SystemExit(f"overhead_bench: scoop_mission left no record (exit {proc.returncode})")
    from scoop_planner.conversions import stage_times_from_msg

    return [stage_times_from_msg(o.stage_times) for o in read_record(record, "overhead").outcomes]


def print_stage_table(label: str, rows: list[dict[str, float]]) -> float:
    """Per-stage medians of ``rows``; returns the median overhead outside arm motion (s)."""
    medians = {
        s: statistics.median([r[s] for r in rows if s in r]) for s in STAGES if any(s in r for r in rows)
    }
    print(f"{label}: {len(rows)} attempts, per-stage medians (s):")
    print("  " + " ".join(f"{s:>8}" for s in STAGES))
    print("  " + " ".join(f"{medians[s]:8.3f}" if s in medians else f"{'-':>8}" for s in STAGES))
    during = [r.get(OVERLAP, 0.0) for r in rows]
    print(f"  of observe..plan during the move (early capture): {summary(during, 3)}")
    values = [overhead(r) for r in rows]
    print(f"  overhead outside arm motion ({', '.join(MOTION_STAGES)}, less the above): {summary(values, 3)}")
    return statistics.median(values)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="overhead_bench", description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int_in(1, 100), default=8, help="round trips per transport (default 8)")
    ap.add_argument(
        "--attempts", type=int_in(1, 100), default=10, help="mission attempts per variant (default 10)"
    )
    ap.add_argument("--seed", type=int_in(0, 2**31 - 1), default=2, help="terrain seed of the mission")
    ap.add_argument(
        "--baseline",
        action="store_true",
        help="first run the mission as before: float32 patches and capture after the move, then packed "
        "patches with capture after the move",
    )
    ap.add_argument("--skip-mission", action="store_true", help="only the round trip")
    ap.add_argument("--skip-round-trip", action="store_true", help="only the mission")
    ap.add_argument(
        "--camera-rates",
        type=float_in(0.5, 30.0),
        nargs="+",
        default=None,
        help="run the packed mission once per simulated camera rate (Hz; default: the graph's)",
    )
    ap.add_argument("--domain-id", type=int_in(0, MAX_DOMAIN_ID), default=79)
    args = ap.parse_args(argv)
    if not args.skip_round_trip:
        round_trips(args.rounds, args.domain_id)
    if args.skip_mission:
        return 0
    runs = [Variant(packed=False, early_capture=False), Variant(early_capture=False)] if args.baseline else []
    runs += [Variant(camera_rate=rate) for rate in (args.camera_rates or [None])]
    medians = {}
    with tempfile.TemporaryDirectory(prefix="overhead_bench-") as tmp:
        for variant in runs:
            rows = mission_stage_times(variant, args.attempts, args.seed, Path(tmp))
            medians[variant.label] = print_stage_table(variant.label, rows)
    for label, value in medians.items():
        verdict = "meets" if value <= OVERHEAD_TARGET_S else "misses"
        print(f"median overhead {value:.2f} s ({label}) {verdict} the {OVERHEAD_TARGET_S} s target")
    return 0


if __name__ == "__main__":
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    sys.exit(main())
