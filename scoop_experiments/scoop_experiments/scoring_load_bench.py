"""Load benchmark of ``/scoop_scorer``: a burst of concurrent full-grid ScoreActions requests.

Starts one ``scoring_node`` (the committed default model unless ``--model``) in its own ROS
domain, sends ``--requests`` full-grid requests at once (1,440 distinct 4x32x32 patches,
11,520 candidates, a 5-scoop support set: about 24 MB each, what the mission sends every
attempt) and prints how each was answered (scored or BUSY; none may go unanswered), the
latency from sending to the answer (min / median / max, per answer kind) and the scorer's
resident memory before and after the burst, and its peak.

    python -m scoop_experiments.scoring_load_bench [--requests 50] [--max-pending 16] [--domain-id 77]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import threading
import time

import numpy as np

from scoop_bringup.supervisor import MAX_DOMAIN_ID
from scoop_experiments.bench_graph import one_node_graph
from scoop_model.cli_args import float_in, int_in
from scoop_model.conversions import request_to_msg
from scoop_model.scoring import ScoreRequest
from scoop_msgs.srv import ScoreActions

N_PATCHES = 1440  # distinct (x, y, yaw) starts of the mission's action grid
PER_PATCH = 8  # 4 depths x 2 stiffnesses


def rss_mb(pid: int) -> tuple[float, float]:
    """(resident, peak resident) memory of a process in MB, from /proc."""
    fields = {}
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            key, _, value = line.partition(":")
            fields[key] = value.split()
    return int(fields["VmRSS"][0]) / 1024, int(fields["VmHWM"][0]) / 1024


def full_grid_score_request(seed: int) -> ScoreRequest:
    """One ScoreRequest the size of the mission's: all grid candidates, 5 support scoops; its
    patches look extracted (colour on the 1/255 levels), so they can also travel packed."""
    rng = np.random.default_rng(seed)
    colour = rng.integers(0, 256, (N_PATCHES, 3, 32, 32), dtype=np.uint8) * np.float32(1.0 / 255.0)
    depth = rng.normal(0.0, 0.01, (N_PATCHES, 1, 32, 32)).astype(np.float32)
    patches = np.concatenate([colour, depth], axis=1)
    n = N_PATCHES * PER_PATCH
    return ScoreRequest(
        np.repeat(np.arange(N_PATCHES), PER_PATCH),
        np.tile(np.repeat([0.03, 0.05, 0.065, 0.08], 2), N_PATCHES),
        np.tile([0, 1], n // 2),
        patches,
        support_patches=patches[:5],
        support_depth=np.full(5, 0.05),
        support_stiffness=np.zeros(5, dtype=np.uint8),
        support_volume=np.linspace(1e-5, 5e-5, 5),
    )


def full_grid_request(seed: int):
    """:func:`full_grid_score_request` as a ScoreActions request with float32 patches."""
    return request_to_msg(full_grid_score_request(seed))


def summary(values: list[float], digits: int = 2) -> str:
    """``min X s, median Y s, max Z s`` of latencies (s), ``digits`` decimals; ``-`` when empty."""
    if not values:
        return "-"
    lo, mid, hi = min(values), statistics.median(values), max(values)
    return f"min {lo:.{digits}f} s, median {mid:.{digits}f} s, max {hi:.{digits}f} s"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="scoring_load_bench", description=__doc__.split("\n\n")[0])
    ap.add_argument("--requests", type=int_in(1, 500), default=50, help="concurrent requests (default 50)")
    ap.add_argument("--max-pending", type=int_in(0, 64), default=16, help="the scorer's max_pending")
    ap.add_argument("--model", default="", help="model header (.json); default: the committed default model")
    ap.add_argument("--domain-id", type=int_in(0, MAX_DOMAIN_ID), default=77)
    ap.add_argument("--timeout", type=float_in(0.0, 3600.0, low_open=True), default=600.0, help="s")
    args = ap.parse_args(argv)

    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    spec = {
        "package": "scoop_model",
        "executable": "scoring_node",
        "name": "scoop_scorer",
        "parameters": [{"model_path": args.model, "max_pending": args.max_pending}],
    }
    with one_node_graph(spec, args.domain_id, "scoring_load_bench") as (node, sup):
        # The client's request history must hold the whole burst: with the default depth (10) a
        # reliable KEEP_LAST writer drops the oldest requests before they are sent in full.
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=args.requests, reliability=ReliabilityPolicy.RELIABLE
        )
        client = node.create_client(ScoreActions, "/scoop_scorer/score_actions", qos_profile=qos)
        if not client.wait_for_service(timeout_sec=120):
            print(
                "scoring_load_bench: /scoop_scorer/score_actions did not appear within 120 s", file=sys.stderr
            )
            return 1
        pid = sup.processes["scoop_scorer"].pid
        msg = full_grid_request(0)
        size_mb = len(msg.patches) * 4 / 1e6
        rss0, _ = rss_mb(pid)
        sent: list[float] = []
        answered: list[float | None] = [None] * args.requests
        done = threading.Semaphore(0)
        futures = []
        for i in range(args.requests):

            def on_done(_f, i=i) -> None:
                answered[i] = time.monotonic()
                done.release()

            sent.append(time.monotonic())
            fut = client.call_async(msg)
            fut.add_done_callback(on_done)
            futures.append(fut)
        end = time.monotonic() + args.timeout
        for _ in range(args.requests):
            if not done.acquire(timeout=max(0.0, end - time.monotonic())):
                break
        rss1, peak = rss_mb(pid)
        codes = [f.result().error_code if f.done() else None for f in futures]
        lost = codes.count(None)
        by_kind: dict[str, list[float]] = {}
        for code, t0, t1 in zip(codes, sent, answered, strict=True):
            if code is not None:
                kind = {ScoreActions.Response.SUCCESS: "scored", ScoreActions.Response.BUSY: "BUSY"}.get(
                    code, f"code {code}"
                )
                by_kind.setdefault(kind, []).append(t1 - t0)
        print(
            f"{args.requests} concurrent full-grid requests ({size_mb:.1f} MB of patches each, "
            f"{N_PATCHES * PER_PATCH} candidates), max_pending {args.max_pending}:"
        )
        for kind, lat in sorted(by_kind.items()):
            print(f"  {kind}: {len(lat)}; latency {summary(lat)}")
        print(f"  unanswered after {args.timeout:g} s: {lost}")
        print(f"  all answers: latency {summary([v for lat in by_kind.values() for v in lat])}")
        print(f"  scorer RSS: {rss0:.0f} MB before, {rss1:.0f} MB after, peak {peak:.0f} MB")
        return 0 if lost == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
