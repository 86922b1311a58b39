"""``scoop_check_cell``: the preflight an operator runs before a mission (and scoop_mission runs first).

    scoop_check_cell [--graph real_cell] [--duration 3] [--zero-ft] [--json FILE]

Samples the running cell for ``--duration`` s, up to three times that while a topic has given
fewer than three messages (every topic the graph reads, the controller manager, the F/T zeroing
service, the arm driver's lifecycle state), prints the checklist of
:mod:`scoop_experiments.preflight`, one ``[PASS]`` / ``[FAIL]`` line a check, and exits 0 when
every check passes, 1 when one fails, 2 on bad arguments. What it expects (topic names, frames,
the controller, the image size) comes from the graph file's parameters over the nodes' defaults,
so it checks what the graph will really use. It only reads, except with ``--zero-ft``, which
zeroes the F/T sensor first (only with the scoop in free space).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
import yaml
from lifecycle_msgs.srv import GetState
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSCompatibility,
    QoSProfile,
    ReliabilityPolicy,
    qos_check_compatible,
)
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

from controller_manager_msgs.srv import ListControllers
from scoop_arm_driver.arm_driver_node import PARAMETERS as DRIVER
from scoop_bringup.graph_spec import NodeSpec, load_graph
from scoop_bringup.launch_cli import resolve_graph
from scoop_bringup.supervisor import DEFAULT_DOMAIN_ID, MAX_DOMAIN_ID, domain_id_arg, graph_environment
from scoop_bringup.tf_node import PARAMETERS as TF
from scoop_description import CELL, UR5E
from scoop_experiments.preflight import (
    CAMERA_INFO,
    IMAGE,
    JOINT_STATE,
    WRENCH_STAMPED,
    CameraInfoSummary,
    CellExpectation,
    CellSnapshot,
    Check,
    ImageSummary,
    TopicStats,
    checklist,
    evaluate,
    rate_from_arrivals,
)
from scoop_node.ros2msg import message_class
from scoop_perception.capture_node import PARAMETERS as CAPTURE
from scoop_planner.trajectory import ScoopTrajectoryPlanner
from scoop_planner.trajectory_node import PARAMETERS as TRAJECTORY

DEFAULT_GRAPH = "real_cell"
DEFAULT_CONTROLLER_MANAGER = "/controller_manager"
CALL_TIMEOUT_S = 10.0  # s for a service to appear, and again to answer (a loaded machine)
# A topic with fewer than RATE_MESSAGES arrivals after the sampling time is sampled on, up to
# SAMPLE_PATIENCE times that time in all: a subscription made for the preflight is matched with
# a publisher on another computer only after discovery crosses the link, which on a loaded
# machine took most of the mission's 2 s (CI, two namespaces: one camera image, then the rate
# was called short). A healthy cell is not sampled longer; a dead topic costs the extra time.
RATE_MESSAGES = 3
SAMPLE_PATIENCE = 3.0


def _file_parameters(path: str, spec: NodeSpec) -> dict[str, Any]:
    data = yaml.safe_load(Path(path).read_text()) or {}
    out: dict[str, Any] = {}
    for key in ("/**", spec.name, f"/{spec.name}"):
        out.update((data.get(key) or {}).get("ros__parameters", {}))
    return out


def effective_parameters(spec: NodeSpec | None, declared) -> dict[str, Any]:
    """A node's parameters as it will run: its declared defaults, then its files, then inline ones."""
    values = {p.name: p.default for p in declared}
    if spec is not None:
        for path in spec.parameter_files:
            values.update({k: v for k, v in _file_parameters(path, spec).items() if k in values})
        values.update({k: v for k, v in spec.parameters.items() if k in values})
    return values


def expectation_from_graph(
    graph: str, controller_manager: str = DEFAULT_CONTROLLER_MANAGER
) -> CellExpectation:
    """What the graph ``graph`` (a file, or a scoop_bringup graph name) expects of the cell."""

    specs = load_graph(resolve_graph(graph))

    def node(executable: str) -> NodeSpec | None:
        return next((s for s in specs if s.executable == executable), None)

    capture = effective_parameters(node("capture_node"), CAPTURE)
    driver_spec = node("arm_driver_node")
    driver = effective_parameters(driver_spec, DRIVER)
    trajectory = effective_parameters(node("trajectory_node"), TRAJECTORY)
    tf = effective_parameters(node("tf_node"), TF)
    controller = "/" + str(driver["controller"]).strip("/")
    driver_node = ""
    if driver_spec is not None:
        driver_node = "/" + "/".join(p for p in (driver_spec.namespace.strip("/"), driver_spec.label) if p)
    return CellExpectation(
        color_topic=capture["color_topic"],
        depth_topic=capture["depth_topic"],
        info_topic=capture["camera_info_topic"],
        joint_states_topic=trajectory["joint_states_topic"],
        current_pose_topic=f"{controller}/current_pose",
        target_topic=f"{controller}/target_frame",
        wrench_topic=driver["wrench_topic"],
        zero_ft_service=driver["zero_ft_service"],
        camera_frame=capture["frame_id"] or tf["camera_frame"],
        base_frame=driver["base_frame"],
        width=CELL.camera_width,
        height=CELL.camera_height,
        joint_names=tuple(UR5E.joint_names),
        controller=controller.rsplit("/", 1)[-1],
        controller_manager="/" + controller_manager.strip("/"),
        driver_node=driver_node,
    )


def branch_check() -> Callable[[np.ndarray], str]:
    """``on_branch(q)`` of :func:`scoop_experiments.preflight.evaluate`, by the planner's own rules.

    The planner never changes the elbow (sign of q3) or the wrist (sign of sin q5) within a
    mission, and prefers its ``branch_reference``'s; the shoulder's facing it turns freely (the
    observing pose, where the simulator parks, faces away from the reference's).
    """
    planner = ScoopTrajectoryPlanner()
    ref = np.asarray(planner.config.branch_reference, dtype=float)

    def on_branch(q: np.ndarray) -> str:
        if not planner.kinematics.within_limits(q):
            return "outside the joint limits (scoop_description/config/ur5e.yaml)"
        wrong = []
        if np.sign(q[2]) != np.sign(ref[2]):
            wrong.append(f"elbow q3 {q[2]:+.2f} rad, the planner's is {'<' if ref[2] < 0 else '>'} 0")
        if np.sign(np.sin(q[4])) != np.sign(np.sin(ref[4])):
            wrong.append(
                f"wrist sin q5 {np.sin(q[4]):+.2f}, the planner's is {'>' if np.sin(ref[4]) > 0 else '<'} 0"
            )
        return ("not on the planner's IK branch: " + "; ".join(wrong)) if wrong else ""

    return on_branch


class _Sampler:
    """Subscribes to the expected topics with QoS that matches their publishers; records what comes."""

    def __init__(self, node, expect: CellExpectation) -> None:

        self.node = node
        self.expect = expect
        self.lock = threading.Lock()
        self.arrivals: dict[str, list[float]] = {}
        self.frames: dict[str, set[str]] = {}
        self.snap = CellSnapshot()
        self.subs = []
        self.clock: list[tuple[float, float]] = []  # (wall, graph) s of each /clock message
        if node.get_publishers_info_by_topic("/clock"):  # a simulated cell: rates in its time
            self.subs.append(node.create_subscription(Clock, "/clock", self._on_clock, 10))
        for req in expect.topics():
            pubs = node.get_publishers_info_by_topic(req.name)
            reliable = bool(pubs) and all(
                p.qos_profile.reliability == ReliabilityPolicy.RELIABLE for p in pubs
            )
            qos = QoSProfile(
                history=HistoryPolicy.KEEP_LAST,
                depth=10,
                reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                durability=DurabilityPolicy.VOLATILE,
            )
            self.arrivals[req.name], self.frames[req.name] = [], set()
            self.subs.append(
                node.create_subscription(
                    message_class(req.type), req.name, lambda msg, r=req: self._on(r.name, r.type, msg), qos
                )
            )

    def _on_clock(self, msg: Clock) -> None:
        with self.lock:
            self.clock.append((time.monotonic(), msg.clock.sec + 1e-9 * msg.clock.nanosec))

    def graph_seconds_per_second(self) -> float:
        """How fast the graph's clock runs against the wall (1 without /clock)."""
        if len(self.clock) < 2:
            return 1.0
        (w0, g0), (w1, g1) = self.clock[0], self.clock[-1]
        return (g1 - g0) / (w1 - w0) if w1 > w0 and g1 > g0 else 1.0

    def _on(self, topic: str, kind: str, msg) -> None:
        with self.lock:
            self.arrivals[topic].append(time.monotonic())
            frame = getattr(getattr(msg, "header", None), "frame_id", None)
            if frame is not None and kind != JOINT_STATE:
                self.frames[topic].add(frame)
            e, s = self.expect, self.snap
            if kind == IMAGE:
                summary = ImageSummary(int(msg.width), int(msg.height), str(msg.encoding))
                if topic == e.color_topic:
                    s.color = summary
                elif topic == e.depth_topic:
                    s.depth = summary
            elif kind == CAMERA_INFO:
                s.camera_info = CameraInfoSummary(
                    int(msg.width), int(msg.height), str(msg.distortion_model), tuple(float(x) for x in msg.d)
                )
            elif kind == JOINT_STATE:
                s.joints = {str(n): float(p) for n, p in zip(msg.name, msg.position, strict=False)}
            elif kind == WRENCH_STAMPED:
                f = msg.wrench.force
                s.forces_n.append(float(np.linalg.norm([f.x, f.y, f.z])))

    def fewest_arrivals(self) -> int:
        """The fewest messages any expected topic has given so far."""
        with self.lock:
            return min((len(t) for t in self.arrivals.values()), default=0)

    def finish(self) -> CellSnapshot:

        own = self.node.get_name()
        now = time.monotonic()
        for sub in self.subs:
            self.node.destroy_subscription(sub)
        names = [r.name for r in self.expect.topics()] + [self.expect.target_topic]
        with self.lock:
            scale = self.graph_seconds_per_second()
            self.snap.clock_rate = scale
            for name in names:
                pubs = self.node.get_publishers_info_by_topic(name)
                subs = [s for s in self.node.get_subscriptions_info_by_topic(name) if s.node_name != own]
                times = self.arrivals.get(name, [])
                problems = []
                for p in pubs:
                    for s in subs:
                        compatible, reason = qos_check_compatible(p.qos_profile, s.qos_profile)
                        if compatible == QoSCompatibility.ERROR:
                            problems.append(f"{p.node_name} -> {s.node_name}: {reason}")
                self.snap.topics[name] = TopicStats(
                    types=sorted({p.topic_type for p in pubs}),
                    publishers=len(pubs),
                    received=len(times),
                    rate_hz=None if (r := rate_from_arrivals(times)) is None else r / scale,
                    frame_ids=set(self.frames.get(name, set())),
                    age_s=now - times[-1] if times else None,
                    qos_problems=problems,
                    subscribers=len(subs),
                    subscriber_nodes=tuple(sorted({s.node_name for s in subs})),
                )
        return self.snap


def _call(node, srv_type, name: str, request, wait: Callable[[float], None], timeout: float = CALL_TIMEOUT_S):
    """One service call; (response, "") or (None, why not)."""
    client = node.create_client(srv_type, name)
    try:
        end = time.monotonic() + timeout
        while not client.service_is_ready():
            if time.monotonic() > end:
                return None, f"no such service within {timeout:g} s"
            wait(0.05)
        future = client.call_async(request)
        while not future.done():
            if time.monotonic() > end + timeout:
                return None, f"no answer within {timeout:g} s"
            wait(0.05)
        return future.result(), ""
    finally:
        node.destroy_client(client)


def sample_cell(
    node, expect: CellExpectation, duration: float, zero_ft: bool, wait: Callable[[float], None]
) -> CellSnapshot:
    """Sample the running cell through ``node`` for ``duration`` s (up to ``SAMPLE_PATIENCE`` x
    ``duration`` while an expected topic has given fewer than ``RATE_MESSAGES`` messages).

    ``wait(dt)`` lets ``dt`` s pass while ``node``'s callbacks run: it spins the node, or only
    sleeps where another thread spins it.
    """

    zero_error, zeroed = "", False
    if expect.zero_ft_service:
        if zero_ft:
            reply, why = _call(node, Trigger, expect.zero_ft_service, Trigger.Request(), wait)
            zeroed = reply is not None and bool(reply.success)
            zero_error = why or ("" if zeroed else f"refused: {reply.message}")
        else:
            client = node.create_client(Trigger, expect.zero_ft_service)
            end = time.monotonic() + CALL_TIMEOUT_S
            while not client.service_is_ready() and time.monotonic() < end:
                wait(0.05)
            zero_error = "" if client.service_is_ready() else f"no such service within {CALL_TIMEOUT_S:g} s"
            node.destroy_client(client)
    else:
        zero_error = "none configured (the arm driver's zero_ft_service is empty)"
    sampler = _Sampler(node, expect)
    start = time.monotonic()
    while (elapsed := time.monotonic() - start) < duration or (
        elapsed < SAMPLE_PATIENCE * duration and sampler.fewest_arrivals() < RATE_MESSAGES
    ):
        wait(0.05)
    snap = sampler.finish()
    snap.zero_ft, snap.zeroed = zero_error, zeroed
    reply, why = _call(
        node,
        ListControllers,
        f"{expect.controller_manager}/list_controllers",
        ListControllers.Request(),
        wait,
    )
    if reply is not None:
        snap.controllers = {str(c.name): str(c.state) for c in reply.controller}
    snap.controller_error = why
    if expect.driver_node:
        reply, why = _call(node, GetState, f"{expect.driver_node}/get_state", GetState.Request(), wait)
        snap.driver_state = str(reply.current_state.label) if reply is not None else None
        snap.driver_error = f"{expect.driver_node}/get_state: {why}" if why else ""
    return snap


def preflight(
    expect: CellExpectation, duration: float, zero_ft: bool, context=None, discovery_s: float = 0.0
) -> tuple[list[Check], CellSnapshot]:
    """Sample the cell and evaluate it: (checks, snapshot).

    Runs on a node and executor of its own (in ``context``, default rclpy's), spun by this thread
    alone: the sampler creates and destroys subscriptions and clients, which must not happen
    while another thread's executor waits on them (rclpy then raises InvalidHandle there).
    ``discovery_s`` s are spun first, for the graph's endpoints to appear.
    """
    node = rclpy.create_node(f"scoop_check_cell_{os.getpid()}", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)

    def wait(dt: float) -> None:
        end = time.monotonic() + dt
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=max(0.0, end - time.monotonic()))

    try:
        wait(discovery_s)
        snap = sample_cell(node, expect, duration, zero_ft, wait)
    finally:
        executor.remove_node(node)
        executor.shutdown()
        node.destroy_node()
    return evaluate(expect, snap, branch_check()), snap


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="scoop_check_cell", description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--graph", default=DEFAULT_GRAPH, help="graph file or scoop_bringup graph name (default real_cell)"
    )
    ap.add_argument(
        "--duration",
        type=float,
        default=3.0,
        help="s to sample the topics (up to 3x while one has given < 3 messages), 0.5..60 (default 3)",
    )
    ap.add_argument("--zero-ft", action="store_true", help="zero the F/T sensor first (scoop in free space!)")
    ap.add_argument(
        "--controller-manager",
        default=DEFAULT_CONTROLLER_MANAGER,
        help="its node (default /controller_manager)",
    )
    ap.add_argument(
        "--domain-id",
        type=domain_id_arg,
        default=None,
        help=f"ROS_DOMAIN_ID, 0..{MAX_DOMAIN_ID} (default $ROS_DOMAIN_ID or {DEFAULT_DOMAIN_ID})",
    )
    ap.add_argument("--json", default="", help="also write the checklist to this JSON file")
    return ap


def main(argv: list[str] | None = None) -> int:
    ap = parser()
    args = ap.parse_args(argv)
    if not 0.5 <= args.duration <= 60.0:
        ap.error(f"--duration {args.duration:g} is outside 0.5..60 s")
    try:
        expect = expectation_from_graph(args.graph, args.controller_manager)
    except Exception as exc:  # a missing or malformed graph file: say which, exit 2
        print(f"scoop_check_cell: --graph {args.graph}: {exc}", file=sys.stderr)
        return 2
    domain = args.domain_id
    if domain is None:
        try:
            domain = domain_id_arg(os.environ.get("ROS_DOMAIN_ID", str(DEFAULT_DOMAIN_ID)))
        except argparse.ArgumentTypeError as exc:
            ap.error(f"$ROS_DOMAIN_ID: {exc}; give --domain-id")
    for k, v in graph_environment(domain).items():
        if k.startswith(("ROS_", "FASTRTPS_", "RMW_")):
            os.environ[k] = v

    rclpy.init()
    try:
        checks, _ = preflight(expect, args.duration, args.zero_ft, discovery_s=1.0)
    except KeyboardInterrupt:
        return 130
    finally:
        rclpy.try_shutdown()
    print(checklist(checks))
    if args.json:
        Path(args.json).write_text(json.dumps([asdict(c) for c in checks], indent=2) + "\n")
    return 0 if all(c.passed for c in checks) else 1


if __name__ == "__main__":
    sys.exit(main())
