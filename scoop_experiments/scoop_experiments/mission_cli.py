"""``scoop_mission``: run one sampling mission on the simulated graph and show what it did.

Starts the graph (default: scoop_bringup's ``sim_mission.yaml``) in an isolated ROS domain,
makes the terrain (default: one of the two terrains of the paper's Fig. 7, where the model's
first guess is wrong and a few scoops tell; ``--terrain test`` takes the held-out test terrain
``--seed``), sets B by the paper's rule (the 5th largest of 100 random scoops on that terrain,
computed once with the simulator and cached) unless ``--threshold`` gives it, sends one
CollectSample goal, prints each attempt as it is published on /scoop/outcomes (action,
predicted mean +- std, measured volume, and how the belief at the previous attempt's action and
its runner-up moved) and the result, then saves under ``--out``: ``attempts.png`` (as the
paper's Fig. 7: the attempts drawn on the terrain image, arrows coloured by volume, beside the
predicted and measured volume of each attempt), ``result.json`` and the mission's MCAP record.

    scoop_mission [--terrain peanuts-slate-shredded|gravel-cardboard|test] [--seed 2] [--threshold B]
                  [--budget 20] [--policy auto|codega-ucb|greedy|vol-max|random]
                  [--out runs/mission-...] [--no-graph] [--domain-id N] [--keep-terrain]
                  [--foxglove [PORT]] [--only NODE,... | --exclude NODE,...]
                  [--interface ADDR --peers ADDR,... [--max-participants N]]

With ``--keep-terrain`` it resets nothing and scoops the tray as it is: the real cell, where
no /scoop_sim/reset_terrain exists (``--no-graph`` against ``scoop_launch real_cell``).

Across computers (scoop_bringup's README, "Two computers"): ``--only``/``--exclude`` start
part of the graph here, and ``--interface``/``--peers`` put this command and its nodes on
unicast UDP to the other computers (a generated Fast DDS profile, saved as
``fastdds_peers.xml`` under ``--out``) in ``--domain-id`` (default $ROS_DOMAIN_ID or 42, as
``scoop_launch``, which the other computer runs).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import threading
import time
from pathlib import Path

import numpy as np
import yaml
from action_msgs.msg import GoalStatus

from scoop_bringup.dds_profile import profile_from_args, write_profile
from scoop_bringup.errors import BringupError
from scoop_bringup.graph_spec import load_graph
from scoop_bringup.launch_cli import (
    add_foxglove_argument,
    add_split_arguments,
    graph_part,
    resolve_graph,
    with_foxglove,
)
from scoop_bringup.supervisor import DEFAULT_DOMAIN_ID, MAX_DOMAIN_ID, Supervisor, graph_environment
from scoop_experiments.check_cell import expectation_from_graph, preflight
from scoop_experiments.preflight import checklist
from scoop_experiments.terrains import DEFAULT_MISSION_TERRAIN, TERRAIN_CHOICES, mission_terrain
from scoop_model.cli_args import finite_or_none, float_in, int_in
from scoop_msgs.action import CollectSample
from scoop_msgs.msg import ScoopOutcome
from scoop_msgs.srv import CaptureObservation, ResetTerrain
from scoop_node.goals import send_goal_once
from scoop_perception.conversions import observation_from_msg
from scoop_perception.tray_geometry import tray_to_pixel
from scoop_planner.conversions import stage_times_from_msg
from scoop_planner.decision import POLICIES
from scoop_planner.errors import PlannerError
from scoop_planner.mission import (
    MAX_GAMMA,
    MAX_THRESHOLD_VOLUME,
    MOTION_STAGES,
    STAGES,
    MissionCode,
    format_stage_times,
    overhead,
)
from scoop_planner.mission_record import new_mission_id, validate_mission_id

DEFAULT_THRESHOLD = 5e-5  # m^3 (50 cm^3): B with --keep-terrain (a real tray: no simulator to set it)
CANCEL_WAIT_S = 4.0  # after Ctrl-C: wait this long for the cancelled mission's result ...
STOP_GRAPH_S = 3.0  # ... then this long for the graph's nodes to end on SIGINT (then SIGTERM/SIGKILL)
SERVER_GONE_S = 1.0  # the mission's action server unseen this long = its node died
RESPAWN_WAIT_S = 60.0  # wait this long for a respawned mission node to serve again
PREFLIGHT_S = 2.0  # s the preflight samples the cell's topics before the goal
GOAL_ANSWER_S = 15.0  # a goal unanswered this long is sent again (same mission_id)
ONE_SHOT_TIMEOUT_S = 180.0  # the graph's one-shot steps (the controller switch) may take this long


def default_model_exists() -> bool:
    """Whether scoop_model's committed default model (header and weights) is installed."""
    # Imported here for start-up time, not for a cycle: these load torch and rclpy (about 4 s
    # and 300 MB), which a mission with another policy never needs in this process.
    from scoop_model.model_io import model_paths
    from scoop_model.scoring_node import default_model_path

    return all(p.is_file() for p in model_paths(default_model_path()))


def mission_threshold(args: argparse.Namespace) -> float | None:
    """B (m^3): ``--threshold``, else by the paper's rule on the mission's terrain (cached);
    DEFAULT_THRESHOLD with ``--keep-terrain``; None (and a printed reason) if the terrain
    holds no scoopable volume."""
    if args.threshold is not None:
        return args.threshold
    if args.keep_terrain:
        print(f"[mission] --keep-terrain without --threshold: B = {DEFAULT_THRESHOLD * 1e6:.0f} cm^3")
        return DEFAULT_THRESHOLD
    from scoop_experiments.threshold import cached_threshold
    from scoop_model.terrain_plans import MIN_SCOOPABLE_B

    k = math.ceil(args.b_samples / 20)
    t0 = time.monotonic()
    b, cached = cached_threshold(mission_terrain(args.terrain, args.seed), args.seed, args.b_samples)
    how = "cached" if cached else f"{time.monotonic() - t0:.0f} s"
    if not b >= MIN_SCOOPABLE_B:
        print(
            f"[mission] terrain {args.terrain} seed {args.seed}: the {k}th largest of {args.b_samples} random "
            f"scoops is {b * 1e6:.1f} cm^3, below {MIN_SCOOPABLE_B * 1e6:.0f} cm^3: nothing to collect; "
            "give --threshold or another --seed"
        )
        return None
    print(
        f"[mission] B = {b * 1e6:.1f} cm^3: the {k}th largest of {args.b_samples} random scoops on this "
        f"terrain ({how})"
    )
    return b


def prepare_terrain(args: argparse.Namespace, call) -> tuple[str, str, list[str]] | None:
    """The tray the mission scoops: (terrain id, composition, materials); None if the reset failed.

    Resets the simulator to the held-out test terrain ``args.seed`` through
    /scoop_sim/reset_terrain, or, with ``args.keep_terrain``, leaves the tray as it is and
    calls nothing (id and composition empty, no materials). ``call(srv_type, name, request)``
    calls a service and returns its response.
    """
    if args.keep_terrain:
        print("[mission] --keep-terrain: scooping the tray as it is (no terrain reset)")
        return "", "", []
    res = call(
        ResetTerrain,
        "/scoop_sim/reset_terrain",
        ResetTerrain.Request(
            seed=args.seed, spec_yaml=yaml.safe_dump(mission_terrain(args.terrain, args.seed))
        ),
    )
    if res.error_code != 0:
        print(f"[mission] terrain reset failed: {res.error_msg}")
        return None
    print(f"[mission] terrain {res.terrain_id}: {res.composition} of {', '.join(res.materials)}")
    return res.terrain_id, res.composition, list(res.materials)


def draw_attempts(
    rgb: np.ndarray,
    K: np.ndarray,
    T: np.ndarray,
    outcomes: list,
    path: Path,
    title: str,
    threshold: float | None = None,
) -> None:
    """Save the paper's Fig. 7 for one mission: the terrain image with one arrow per attempt
    (start -> end of the drag, coloured by volume) and, beside it, each attempt's predicted
    mean +- 2 std against its measured volume and B."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import cm, colors

    fig, (ax, ax_v) = plt.subplots(1, 2, figsize=(13, 5.6), gridspec_kw={"width_ratios": [1.45, 1]})
    ax.imshow(rgb)
    vols = np.array([o.volume for o in outcomes]) * 1e6
    norm = colors.Normalize(vmin=0.0, vmax=max(float(vols.max()) if vols.size else 0.0, 1.0))  # cm^3
    cmap = matplotlib.colormaps["viridis"]
    labels: dict[tuple[int, int], list[str]] = {}  # attempts that start at the same pixel share a label
    for o, v in zip(outcomes, vols, strict=True):
        a = o.action
        length = a.depth + 0.06  # penetration run at 135 deg + drag
        start = np.array([a.x, a.y, o.surface_z])
        end = start + length * np.array([math.cos(a.yaw), math.sin(a.yaw), 0.0])
        uv, _ = tray_to_pixel(np.stack([start, end]), K, T)
        ax.annotate(
            "",
            xy=uv[1],
            xytext=uv[0],
            arrowprops={"arrowstyle": "-|>", "color": cmap(norm(v)), "lw": 2.5 if a.stiffness else 1.5},
        )
        labels.setdefault((round(float(uv[0][0])), round(float(uv[0][1]))), []).append(str(o.attempt))
    for (u, v_px), names in labels.items():
        ax.text(
            u, v_px, ",".join(names), color="white", fontsize=9, ha="right", va="bottom",
            bbox={"facecolor": "black", "alpha": 0.5, "pad": 1, "edgecolor": "none"},
        )  # fmt: skip
    ax.text(
        0.01, 0.01, "arrow: start -> end of the drag; thick = hard, thin = soft; label = attempt",
        transform=ax.transAxes, color="white", fontsize=8, va="bottom",
        bbox={"facecolor": "black", "alpha": 0.5, "pad": 2, "edgecolor": "none"},
    )  # fmt: skip
    fig.colorbar(cm.ScalarMappable(norm=norm, cmap=cmap), ax=ax, label="scooped volume (cm$^3$)")
    ax.set_axis_off()
    n = np.array([o.attempt for o in outcomes])
    mean = np.array([o.predicted_mean for o in outcomes]) * 1e6
    std = np.array([o.predicted_std for o in outcomes]) * 1e6
    has_model = np.isfinite(mean) & (std > 0)
    if has_model.any():
        ax_v.errorbar(
            n[has_model], mean[has_model], yerr=2 * std[has_model], fmt="o", color="tab:blue",
            capsize=3, label="predicted mean $\\pm$ 2 std (before the scoop)",
        )  # fmt: skip
    ax_v.scatter(
        n, vols, c=[cmap(norm(v)) for v in vols], edgecolors="black", zorder=3, s=60, label="measured"
    )
    if threshold is not None:
        ax_v.axhline(threshold * 1e6, color="tab:red", ls="--", label=f"B = {threshold * 1e6:.1f} cm$^3$")
    ax_v.set_xlabel("attempt")
    ax_v.set_ylabel("volume (cm$^3$)")
    ax_v.set_xticks(n if n.size <= 20 else n[:: int(np.ceil(n.size / 20))])
    ax_v.grid(alpha=0.3)
    ax_v.legend(fontsize=8, loc="upper left")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _mean_std(mean: float, std: float) -> str:
    return f"{mean * 1e6:.1f} +- {std * 1e6:.1f}"


def format_belief(o, previous) -> str:
    """How the belief moved from the previous attempt's decision to this one ('' if it has no model).

    ``previous``: the previous attempt's outcome (its means before), or None."""
    if previous is None or not (o.previous_std > 0 and previous.predicted_std > 0):
        return ""
    line = (
        f"  belief after attempt {previous.attempt} ({previous.volume * 1e6:.1f} cm^3): its action "
        f"{_mean_std(previous.predicted_mean, previous.predicted_std)} -> {_mean_std(o.previous_mean, o.previous_std)}"
    )
    if previous.runner_up_std > 0 and o.previous_runner_up_std > 0:
        line += (
            f"; its next best {_mean_std(previous.runner_up_mean, previous.runner_up_std)} -> "
            f"{_mean_std(o.previous_runner_up_mean, o.previous_runner_up_std)}"
        )
    return line + " cm^3"


def format_attempt(o) -> str:
    a = o.action
    status = "" if o.error_code == 0 else f"  [code {o.error_code}: {o.error_msg}]"
    return (
        f"attempt {o.attempt:2d}: x {a.x:+.3f} y {a.y:+.3f} m, yaw {math.degrees(a.yaw):5.1f} deg, "
        f"depth {a.depth * 100:.1f} cm, {'hard' if a.stiffness else 'soft'} (rank {o.rank}) | "
        f"predicted {o.predicted_mean * 1e6:6.1f} +- {o.predicted_std * 1e6:5.1f} cm^3 | "
        f"measured {o.volume * 1e6:6.1f} cm^3{' >= B' if o.reached_threshold else ''}{status}"
    )


def format_stages(o) -> str:
    """The stage-time line printed under an attempt (stages the outcome lacks are left out)."""
    return "             stages: " + format_stage_times(stage_times_from_msg(o.stage_times))


def stage_table(outcomes: list) -> str:
    """Every attempt's stage times (s) as a table, one row per attempt and a median row."""
    rows = [stage_times_from_msg(o.stage_times) for o in outcomes]
    lines = ["attempt " + " ".join(f"{s:>8}" for s in STAGES)]
    for o, times in zip(outcomes, rows, strict=True):
        lines.append(
            f"{o.attempt:7d} " + " ".join(f"{times[s]:8.2f}" if s in times else f"{'-':>8}" for s in STAGES)
        )
    medians = {
        s: float(np.median([t[s] for t in rows if s in t])) for s in STAGES if any(s in t for t in rows)
    }
    lines.append(" median " + " ".join(f"{medians[s]:8.2f}" if s in medians else f"{'-':>8}" for s in STAGES))
    if rows:
        lines.append(
            f"overhead outside arm motion ({', '.join(MOTION_STAGES)}): median "
            f"{float(np.median([overhead(t) for t in rows])):.2f} s over {len(rows)} attempts"
        )
    return "\n".join(lines)


def mission_id_arg(text: str) -> str:
    """argparse type of ``--mission-id``: empty (a new id) or a valid record name."""

    if not text:
        return text
    try:
        return validate_mission_id(text)
    except PlannerError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def parser() -> argparse.ArgumentParser:
    """scoop_mission's flags; every value is checked here, before anything is started or written."""

    ap = argparse.ArgumentParser(prog="scoop_mission", description=__doc__.split("\n\n")[0])
    ap.add_argument("--graph", default="sim_mission", help="graph file or scoop_bringup graph name")
    ap.add_argument("--no-graph", action="store_true", help="use a graph that is already running")
    add_foxglove_argument(ap)
    add_split_arguments(ap)
    ap.add_argument(
        "--keep-terrain",
        action="store_true",
        help="reset no terrain: scoop the tray as it is (the real cell; --seed is then unused)",
    )
    ap.add_argument(
        "--domain-id",
        type=int_in(0, MAX_DOMAIN_ID),
        default=None,
        help=f"ROS_DOMAIN_ID (default: a free-ish one; with --no-graph or --peers $ROS_DOMAIN_ID or "
        f"{DEFAULT_DOMAIN_ID}, as scoop_launch)",
    )
    ap.add_argument(
        "--terrain",
        default=DEFAULT_MISSION_TERRAIN,
        choices=TERRAIN_CHOICES,
        help="a terrain of the paper's Fig. 7, or 'test': the held-out test terrain --seed (mod 15)",
    )
    ap.add_argument(
        "--seed",
        type=int_in(0, 2**32 - 1),
        default=2,  # the default terrain with seed 2: the first guess is on the sheet, the second on gravel
        help="terrain seed (topography, grains; with --terrain test also which of the 15)",
    )
    ap.add_argument(
        "--threshold",
        type=float_in(0.0, MAX_THRESHOLD_VOLUME, low_open=True),
        default=None,
        help=f"required volume B, m^3, in (0, {MAX_THRESHOLD_VOLUME:g}]; default: the paper's rule "
        "(5th largest of --b-samples random scoops on the terrain, computed once and cached)",
    )
    ap.add_argument(
        "--b-samples",
        type=int_in(20, 2000),
        default=100,
        help="random scoops of the paper's rule for B (the ceil(n/20)-th largest), 20..2000",
    )
    ap.add_argument(
        "--budget", type=int_in(0, 2**16 - 1), default=20, help="attempt budget, 0..65535 (0 = 20)"
    )
    ap.add_argument(
        "--policy",
        default="auto",
        choices=["auto", *POLICIES],
        help="auto = codega-ucb with scoop_model's default model, vol-max while there is none",
    )
    ap.add_argument(
        "--gamma",
        type=float_in(None, MAX_GAMMA),
        default=-1.0,
        help=f"UCB weight, <= {MAX_GAMMA:g}; negative = 2.0",
    )
    ap.add_argument(
        "--mission-id", type=mission_id_arg, default="", help="resume this mission id (or name a new one)"
    )
    ap.add_argument("--out", default="", help="output folder (default runs/mission-<time>)")
    ap.add_argument(
        "--skip-preflight",
        action="store_true",
        help="send the goal even if the cell's preflight (scoop_check_cell) fails",
    )
    ap.add_argument(
        "--timeout",
        type=float_in(0.0, 7 * 86400.0, low_open=True),
        default=1800.0,
        help="s to wait for the mission",
    )
    return ap


def mission_domain(args: argparse.Namespace, environ: dict[str, str] | None = None) -> int:
    """The ROS domain: --domain-id; with --no-graph the running graph's, with --peers the other
    computers' ($ROS_DOMAIN_ID, as scoop_launch); else one picked from the pid for the graph this
    command starts."""

    env = os.environ if environ is None else environ
    if args.domain_id is not None:
        return args.domain_id
    if args.no_graph or getattr(args, "peers", None) is not None:
        return int(env.get("ROS_DOMAIN_ID", DEFAULT_DOMAIN_ID))
    return 100 + os.getpid() % 100


def main(argv: list[str] | None = None) -> int:
    ap = parser()
    args = ap.parse_args(argv)
    if args.no_graph and args.foxglove is not None:
        ap.error(
            "--foxglove starts the bridge with the graph; beside a running one: scoop_launch foxglove_bridge"
        )
    if args.no_graph and (args.only is not None or args.exclude is not None):
        ap.error("--only/--exclude choose which nodes of the graph to start; --no-graph starts none")
    try:
        profile_xml = profile_from_args(args)
        specs = [] if args.no_graph else graph_part(load_graph(resolve_graph(args.graph)), args)
    except BringupError as exc:
        ap.error(str(exc))

    try:
        domain = mission_domain(args)
    except ValueError:
        domain = -1
    if not 0 <= domain <= MAX_DOMAIN_ID:
        ap.error(
            f"$ROS_DOMAIN_ID is {os.environ.get('ROS_DOMAIN_ID')!r}, not in 0..{MAX_DOMAIN_ID}; give --domain-id"
        )
    try:
        out = Path(args.out or f"runs/mission-{time.strftime('%Y%m%d-%H%M%S')}").resolve()
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        ap.error(f"--out {args.out}: cannot create the folder ({exc.strerror})")
    if args.policy == "auto":
        args.policy = "codega-ucb" if default_model_exists() else "vol-max"
        if args.policy == "vol-max":
            print("[mission] scoop_model has no default model yet: running the vol-max policy")
    threshold = mission_threshold(args)
    if threshold is None:
        return 1
    args.threshold = threshold

    profile = None if profile_xml is None else write_profile(profile_xml, out / "fastdds_peers.xml")
    supervisor = None
    if not args.no_graph:
        specs = with_foxglove(specs, args.foxglove)
        for spec in specs:
            if spec.executable == "mission_node":
                spec.parameters["record_dir"] = str(out / "records")
        logfile = open(out / "graph.log", "w")
        supervisor = Supervisor(
            specs,
            graph_environment(domain, profile=profile),
            log=lambda line: (logfile.write(line + "\n"), logfile.flush()),
        )
        supervisor.start()
        supervisor.watch()  # reports exits, respawns the nodes the graph file says to
        print(
            f"[mission] graph {args.graph}: {len(specs)} nodes in ROS_DOMAIN_ID={domain}; log {out / 'graph.log'}"
        )
        if args.foxglove is not None:
            print(
                f"[mission] Foxglove: open ws://127.0.0.1:{args.foxglove} in the app "
                "(layout: scoop_bringup/config/foxglove_layout.json)"
            )
    if profile is not None:
        print(
            f"[mission] across computers: unicast UDP on {args.interface} to peers {','.join(args.peers)} "
            f"(Fast DDS profile {profile})"
        )
    for k, v in graph_environment(domain, profile=profile).items():  # the graph's domain and discovery
        if k.startswith(("ROS_", "FASTRTPS_", "FASTDDS_", "RMW_")):
            os.environ[k] = v
    if not args.mission_id:  # named here, so the mission can be resumed if its node dies
        args.mission_id = new_mission_id()
    try:
        return _run(args, out, domain, supervisor)
    finally:
        if supervisor is not None:
            t0 = time.monotonic()
            supervisor.stop(timeout=STOP_GRAPH_S, escalate=1.0)
            print(f"[mission] graph stopped ({time.monotonic() - t0:.1f} s)", flush=True)


def run_preflight(node, args: argparse.Namespace) -> bool:
    """The cell's preflight (scoop_check_cell) on the graph of ``--graph``; False: do not start.

    The F/T sensor is zeroed first: the arm is at rest in free space before a mission, as the
    arm driver zeroes it before every scoop that starts in free space. A failed check stops the
    mission unless ``--skip-preflight``.
    """
    t0 = time.monotonic()
    checks, _ = preflight(expectation_from_graph(args.graph), PREFLIGHT_S, True, context=node.context)
    failed = [c for c in checks if not c.passed]
    if failed:
        print(checklist(checks), flush=True)
        if not args.skip_preflight:
            print(
                "[mission] the preflight failed: not starting (--skip-preflight to start anyway)", flush=True
            )
            return False
        print("[mission] the preflight failed; starting anyway (--skip-preflight)", flush=True)
    else:
        print(
            f"[mission] preflight: all {len(checks)} checks pass ({time.monotonic() - t0:.1f} s)", flush=True
        )
    return True


class MissionWatch:
    """Whether the mission node that took the goal is still there.

    With a graph this command started, its supervisor knows at once (the process exited or
    was respawned: another pid); with ``--no-graph``, the action server stays unseen for
    ``SERVER_GONE_S`` (discovery drops a dead node within the graph profile's 4 s lease).
    """

    def __init__(self, client, supervisor=None) -> None:
        self.client = client
        self.supervisor = supervisor
        self.label = ""
        if supervisor is not None:
            self.label = next(
                (p.label for p in supervisor.processes.values() if p.spec.executable == "mission_node"), ""
            )
        self.pid = self._pid()
        self._unseen_since: float | None = None

    def _pid(self) -> int | None:
        if not self.label:
            return None
        proc = self.supervisor.processes[self.label]
        return proc.pid if proc.alive() else None

    def rearm(self) -> None:
        self.pid, self._unseen_since = self._pid(), None

    def died(self) -> bool:
        if self.label:
            return self._pid() != self.pid
        if self.client.server_is_ready():
            self._unseen_since = None
            return False
        now = time.monotonic()
        self._unseen_since = self._unseen_since or now
        return now - self._unseen_since >= SERVER_GONE_S


def _run(args: argparse.Namespace, out: Path, domain: int, supervisor=None) -> int:
    import signal

    import rclpy
    from rclpy.action import ActionClient
    from rclpy.executors import MultiThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    interrupted = threading.Event()  # Ctrl-C / SIGTERM: cancel the mission, wait for it, stop the graph

    def on_signal(signum, _frame) -> None:
        if not interrupted.is_set():
            print(f"\n[mission] {signal.Signals(signum).name}: cancelling the mission", flush=True)
        interrupted.set()

    old_handlers = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)  # ours: rclpy's would kill the spin thread
    node = rclpy.create_node("scoop_mission_cli")
    executor = MultiThreadedExecutor(num_threads=2)
    executor.add_node(node)
    stop = threading.Event()
    spinner = threading.Thread(
        target=lambda: [executor.spin_once(timeout_sec=0.1) for _ in iter(stop.is_set, True)]
    )
    spinner.start()

    def call(srv_type, name, request, timeout=60.0):
        client = node.create_client(srv_type, name)
        if not client.wait_for_service(timeout_sec=60.0):
            raise RuntimeError(f"service {name} did not appear within 60 s in ROS_DOMAIN_ID={domain}")
        done = threading.Event()
        future = client.call_async(request)
        future.add_done_callback(lambda _f: done.set())
        end = time.monotonic() + timeout
        while not done.wait(0.1):
            if interrupted.is_set():
                raise RuntimeError(f"interrupted while waiting for {name}")
            if time.monotonic() > end:
                raise RuntimeError(f"{name} gave no answer within {timeout} s")
        return future.result()

    try:
        terrain = prepare_terrain(args, call)
        if terrain is None:
            return 1
        terrain_id, composition, materials = terrain
        if supervisor is not None:  # the graph's one-shot steps (sim_mission: the controller switch)
            problems = supervisor.wait_one_shots(ONE_SHOT_TIMEOUT_S, interrupted)
            if problems:
                print(f"[mission] the graph's set-up failed: {'; '.join(problems)} (see {out / 'graph.log'})")
                return 1
        if not run_preflight(
            node, args
        ):  # before the first capture: a misconfigured camera gets its checklist
            return 1
        # The mission node calibrates the empty scoop at the measuring pose before the first scoop.
        deadline = time.monotonic() + 60.0
        while True:  # the first frames of a new terrain may take a while on a loaded machine
            cap = call(CaptureObservation, "/scoop_capture/capture", CaptureObservation.Request())
            if cap.error_code != CaptureObservation.Response.TIMEOUT or time.monotonic() > deadline:
                break
        if cap.error_code != 0:
            print(f"[mission] capture failed: {cap.error_msg}")
            return 1
        first = observation_from_msg(cap.observation)
        rgb, K, T = first.rgb, first.K, first.T_tray_camera

        printed: set[tuple[int, int, float]] = set()
        seen: dict[int, ScoopOutcome] = {}  # attempt -> outcome, for how the belief moved
        lock = threading.Lock()

        def on_outcome(msg: ScoopOutcome) -> None:
            with lock:
                key = (int(msg.attempt), int(msg.error_code), float(msg.volume))
                if key in printed:
                    return
                printed.add(key)
                seen[int(msg.attempt)] = msg
                belief = format_belief(msg, seen.get(int(msg.attempt) - 1))
                print(format_attempt(msg) + (f"\n{belief}" if belief else ""), flush=True)
                print(format_stages(msg), flush=True)

        node.create_subscription(ScoopOutcome, "/scoop/outcomes", on_outcome, 100)
        client = ActionClient(node, CollectSample, "/scoop_mission/collect_sample")
        if not client.wait_for_server(timeout_sec=60.0):
            print(
                f"[mission] /scoop_mission/collect_sample did not appear within 60 s in ROS_DOMAIN_ID={domain}"
            )
            return 1
        goal = CollectSample.Goal(
            threshold_volume=args.threshold, max_attempts=args.budget, policy=args.policy, gamma=args.gamma,
            mission_id=args.mission_id,
        )  # fmt: skip
        print(
            f"[mission] goal: B = {args.threshold * 1e6:.1f} cm^3 within {args.budget} attempts, policy {args.policy}"
        )
        t_goal = time.monotonic()
        watch = MissionWatch(client, supervisor)
        handle = _send_goal(client, goal, interrupted)
        if handle is None:
            print("[mission] the goal was not accepted")
            return 1
        result_future = handle.get_result_async()
        deadline = time.monotonic() + args.timeout
        while not result_future.done():
            time.sleep(0.1)
            if interrupted.is_set():
                return _cancel(handle, result_future, args.mission_id, "Ctrl-C")
            if time.monotonic() > deadline:
                _cancel(handle, result_future, args.mission_id, f"no result within {args.timeout:g} s")
                return 1
            if supervisor is not None and supervisor.ended_by:
                print(
                    f"[mission] {supervisor.ended_by}: the graph is stopping; see {out / 'graph.log'}",
                    flush=True,
                )
                return 1
            if watch.died():
                print(
                    f"[mission] the mission node died; mission {args.mission_id} resumes from its record "
                    "when the node is back",
                    flush=True,
                )
                handle = _resend(client, goal, watch, interrupted)
                if handle is None:
                    print(
                        f"[mission] mission {args.mission_id}: the mission node did not come back", flush=True
                    )
                    return 1
                result_future = handle.get_result_async()
        if result_future.result().status == GoalStatus.STATUS_UNKNOWN:  # followed by id: never taken
            print("[mission] the goal was not accepted (the mission node holds another mission)", flush=True)
            return 1
        r = result_future.result().result
        wall = time.monotonic() - t_goal
        time.sleep(0.3)
        for o in r.outcomes:  # anything the topic did not deliver
            on_outcome(o)
        print(
            f"[mission] {'SUCCESS' if r.success else MissionCode(r.error_code).name}: {r.error_msg}\n"
            f"[mission] mission {r.mission_id}: {r.attempts} attempts, best {r.best_volume * 1e6:.1f} cm^3; "
            f"record {r.record_path}\n"
            f"[mission] wall time {wall:.0f} s from goal to result"
            f"{f' ({wall / r.attempts:.0f} s per attempt)' if r.attempts else ''}"
        )
        if r.outcomes:
            print(f"[mission] stage times, s:\n{stage_table(list(r.outcomes))}", flush=True)
        title = (
            f"{f'{composition}: ' + ', '.join(materials) if materials else 'the tray as it was'} | "
            f"{args.policy}, B = {args.threshold * 1e6:.0f} cm$^3$ | "
            f"{'success' if r.success else MissionCode(r.error_code).name} after {r.attempts}"
        )
        if r.error_code != MissionCode.INVALID_GOAL:  # a refused goal scooped nothing to draw
            draw_attempts(rgb, K, T, list(r.outcomes), out / "attempts.png", title, args.threshold)
        summary = {
            "terrain": {
                "id": terrain_id, "name": "" if args.keep_terrain else args.terrain, "seed": args.seed,
                "composition": composition, "materials": materials,
            },
            "goal": {"threshold_volume": args.threshold, "budget": args.budget, "policy": args.policy},
            "result": {
                "success": r.success, "code": MissionCode(r.error_code).name, "message": r.error_msg,
                "mission_id": r.mission_id, "attempts": r.attempts, "best_volume": r.best_volume,
                "record_path": r.record_path, "wall_time_s": wall,
            },
            "outcomes": [
                {"attempt": o.attempt, "x": o.action.x, "y": o.action.y, "yaw": o.action.yaw,
                 "depth": o.action.depth, "stiffness": o.action.stiffness, "predicted_mean": o.predicted_mean,
                 "predicted_std": o.predicted_std, "volume": o.volume, "error_code": o.error_code,
                 "runner_up_mean": o.runner_up_mean, "runner_up_std": o.runner_up_std,
                 "previous_mean": o.previous_mean, "previous_std": o.previous_std,
                 "stage_times": stage_times_from_msg(o.stage_times)}
                for o in r.outcomes
            ],
        }  # fmt: skip
        (out / "result.json").write_text(json.dumps(finite_or_none(summary), indent=1, allow_nan=False))
        figure = f"figure {out / 'attempts.png'}; " if r.error_code != MissionCode.INVALID_GOAL else ""
        print(f"[mission] {figure}summary {out / 'result.json'}")
        return 0 if r.success or r.error_code == MissionCode.BUDGET_EXHAUSTED else 1
    except (RuntimeError, KeyboardInterrupt) as err:
        print(f"[mission] stopped: {err}")
        return 130 if interrupted.is_set() else 1
    finally:
        stop.set()
        spinner.join(timeout=5)
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in old_handlers.items():
            signal.signal(sig, handler)


class _Interrupted(Exception):
    """Ctrl-C while waiting for a goal's answer."""


class _PrintLog:
    """The logger send_goal_once reports a re-sent goal to: a [mission] line."""

    @staticmethod
    def warning(message: str) -> None:
        print(f"[mission] {message}", flush=True)


def _send_goal(client, goal, interrupted: threading.Event, timeout: float = 60.0):
    """Send the goal; the accepted goal handle, or None (refused, no answer, interrupted).

    A goal left unanswered for GOAL_ANSWER_S is sent again with the same goal id
    (``scoop_node.goals.send_goal_once``): DDS drops an answer sent before the server has matched
    this new client, which a loaded machine can delay past the server's wait. A copy refused
    after a lost answer is refused because the first copy runs (a mission node takes one goal
    at a time, an action server an id once): the goal is then followed by its id, and a server
    that never took it answers the result request with STATUS_UNKNOWN (see ``run``)."""

    def wait(future, seconds: float) -> bool:
        end = time.monotonic() + seconds
        while not future.done() and time.monotonic() < end:
            if interrupted.is_set():
                raise _Interrupted
            time.sleep(0.05)
        return future.done()

    try:
        handle = send_goal_once(
            client, CollectSample, goal, None, wait, _PrintLog(), resend_s=GOAL_ANSWER_S, total_s=timeout
        )
    except _Interrupted:
        return None
    return handle if handle is not None and handle.accepted else None


def _resend(client, goal, watch: MissionWatch, interrupted: threading.Event):
    """After the mission node died: wait for its respawn, send the same goal (it resumes)."""
    end = time.monotonic() + RESPAWN_WAIT_S
    while time.monotonic() < end and not interrupted.is_set():
        if (watch.label and watch.supervisor.processes[watch.label].alive()) or not watch.label:
            if client.wait_for_server(timeout_sec=1.0):
                watch.rearm()
                handle = _send_goal(client, goal, interrupted, timeout=5.0)
                if handle is not None:
                    return handle
        time.sleep(0.2)
    return None


def _cancel(handle, result_future, mission_id: str, why: str) -> int:
    """Cancel the mission and wait (CANCEL_WAIT_S) for its result; exit status 130."""
    t0 = time.monotonic()
    handle.cancel_goal_async()
    while not result_future.done() and time.monotonic() - t0 < CANCEL_WAIT_S:
        time.sleep(0.05)
    if result_future.done():
        r = result_future.result().result
        print(
            f"[mission] {why}: mission {mission_id} ended {MissionCode(r.error_code).name} after "
            f"{r.attempts} attempts ({time.monotonic() - t0:.1f} s); record {r.record_path}",
            flush=True,
        )
    else:
        print(
            f"[mission] {why}: mission {mission_id} sent no result within {CANCEL_WAIT_S:g} s of the cancel; "
            "its record holds every finished attempt",
            flush=True,
        )
    return 130


if __name__ == "__main__":
    sys.exit(main())
