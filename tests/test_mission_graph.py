"""The whole simulated graph (scoop_bringup/config/sim_mission.yaml) running sampling missions.

- A mission with a small budget returns a result whose every attempt is both on
  /scoop/outcomes and in the mission's MCAP record, with its stage times; meanwhile
  /diagnostics carries a status of every node of the graph, and each decision publishes what
  the planner believed: the posterior images and the markers in the tray frame, the planned
  scoop as a JointTrajectory (base_link) whose points are the trajectory the arm driver
  executed (its /diagnostics names the executed joint path by digest) and its tool path.
- Killing the mission node mid-mission (SIGKILL) and restarting it loses no outcome: the
  same goal resumes the mission from its record.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Path
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from scoop_arm_driver.conversions import trajectory_digest
from scoop_bringup.testing import (
    controller_states,
    get_result,
    reset_test_terrain,
    send_goal,
    sim_mission_nodes,
    wait_for_action,
)
from scoop_msgs.action import CollectSample
from scoop_msgs.msg import ScoopOutcome
from scoop_planner.conversions import float_image_values
from scoop_planner.mission import STAGES
from scoop_planner.mission_record import read_record

pytestmark = [pytest.mark.graph, pytest.mark.slow]
ACTION = "/scoop_mission/collect_sample"
UNREACHABLE_B = 1.0  # m^3: no scoop reaches it, so a mission runs exactly its budget


def _graph_spec(tmp_path):
    return sim_mission_nodes(tmp_path / "records")


class Outcomes:
    def __init__(self, node):
        self.got: list[ScoopOutcome] = []
        self.lock = threading.Lock()
        node.create_subscription(ScoopOutcome, "/scoop/outcomes", self._on, 100)

    def _on(self, msg):
        with self.lock:
            self.got.append(msg)

    def wait(self, n, timeout):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            with self.lock:
                if len(self.got) >= n:
                    return list(self.got)
            time.sleep(0.1)
        raise TimeoutError(f"{len(self.got)} of {n} outcomes within {timeout} s")


class Topic:
    """Every message of one topic, received in the test's node (latched publishers are caught up)."""

    def __init__(self, node, msg_type, name: str, latched: bool = False) -> None:
        self.got: list = []
        self.lock = threading.Lock()
        qos = QoSProfile(
            depth=100,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
        )
        node.create_subscription(msg_type, name, self._on, qos)

    def _on(self, msg) -> None:
        with self.lock:
            self.got.append(msg)

    def all(self) -> list:
        with self.lock:
            return list(self.got)


def _graph_node_names(nodes) -> set[str]:
    """The ROS node names of the graph's long-running entries, with the simulator's compliance controller."""
    names = {n.get("name", n["executable"]) for n in nodes if not n.get("one_shot")}
    return names | {"cartesian_compliance_controller"}


def _prepare(ros_node, seed):
    reset_test_terrain(ros_node, seed)  # the mission node calibrates the empty scoop itself


def _policy():
    """codega-ucb with scoop_model's committed default model; vol-max (no model) until it exists."""
    from scoop_model.model_io import model_paths
    from scoop_model.scoring_node import default_model_path

    return "codega-ucb" if all(p.is_file() for p in model_paths(default_model_path())) else "vol-max"


def _goal(mission_id, budget):
    g = CollectSample.Goal()
    g.threshold_volume, g.max_attempts, g.policy, g.gamma = UNREACHABLE_B, budget, _policy(), -1.0
    g.mission_id = mission_id
    return g


def test_mission_outcomes_are_on_the_topic_and_in_the_record(graph, ros_node, tmp_path):
    nodes, base_dir = _graph_spec(tmp_path)
    outcomes = Outcomes(ros_node)
    diagnostics = Topic(ros_node, DiagnosticArray, "/diagnostics")
    views = {
        name: Topic(ros_node, msg_type, f"/scoop_mission/{name}", latched=True)
        for name, msg_type in (
            ("posterior/ucb", Image),
            ("posterior/mean/raw", Image),
            ("posterior/std/raw", Image),
            ("decision_markers", MarkerArray),
            ("planned_trajectory", JointTrajectory),
            ("planned_path", Path),
        )
    }
    g = graph.start(nodes, base_dir=base_dir)
    _prepare(ros_node, seed=11)
    # the graph's one-shot switched the compliance controller on, as the real cell's operator does
    g.wait_one_shots()
    assert "Successfully switched controllers!" in g.output("scoop_switch_controllers")
    states = controller_states(ros_node)
    assert states["cartesian_compliance_controller"] == "active", states
    assert states["scaled_joint_trajectory_controller"] == "inactive", states
    assert states["force_torque_sensor_broadcaster"] == "active", states
    client = wait_for_action(ros_node, CollectSample, ACTION, timeout=120)
    handle = send_goal(client, _goal("graph-small", 2), timeout=30)
    assert handle.accepted
    res = get_result(handle, timeout=600).result
    assert res.error_code == CollectSample.Result.BUDGET_EXHAUSTED, res.error_msg
    assert res.attempts == 2 and [o.attempt for o in res.outcomes] == [1, 2]
    # Every attempt is an executed, measured scoop (SUCCESS, or EXECUTION_FAILED = aborted and retracted,
    # then measured at the measuring pose).
    executed = (ScoopOutcome.SUCCESS, ScoopOutcome.EXECUTION_FAILED)
    assert all(o.error_code in executed and o.volume >= 0 for o in res.outcomes), [
        o.error_msg for o in res.outcomes
    ]
    got = outcomes.wait(2, timeout=30)
    rec = read_record(res.record_path)
    assert [o.attempt for o in got] == [o.attempt for o in rec.outcomes] == [1, 2]
    assert [o.volume for o in got] == [o.volume for o in rec.outcomes] == [o.volume for o in res.outcomes]
    # each scoop that reached the terrain is a support sample and its patch is recorded; one the
    # driver stopped before the blade reached the terrain is not (CI: attempt 2 on Rock + Sand,
    # a tracking error in the approach, "not a support sample")
    supports = [o.attempt for o in res.outcomes if "not a support sample" not in o.error_msg]
    assert supports and sorted(rec.patches) == supports, (
        sorted(rec.patches),
        [o.error_msg for o in res.outcomes],
    )
    for attempt in (1, 2):  # each scoop replays with the cell's tf tree (scoop_tf) and the arm's /tf
        topics = [v.topic for v in rec.views[attempt]]
        assert topics.count("/tf_static") == 1 and "/tf" in topics, sorted(set(topics))
        static = next(v for v in rec.views[attempt] if v.topic == "/tf_static").decode()
        assert {t.child_frame_id for t in static.transforms} >= {
            "tray",
            "camera_color_optical_frame",
            "scoop_tip",
        }
    # Stage times: every stage of every executed attempt in the result, all but the record time
    # on the topic (it ends after the outcome is published) and in the record (noted after it).
    for o, published, recorded in zip(res.outcomes, got, rec.outcomes, strict=True):
        times = [getattr(o.stage_times, s) for s in STAGES]
        assert all(math.isfinite(t) and t >= 0 for t in times), times
        assert (
            math.isnan(published.stage_times.record)
            and published.stage_times.execute == o.stage_times.execute
        )
        assert recorded.stage_times == o.stage_times
    _check_diagnostics(diagnostics, _graph_node_names(nodes))
    _check_views(views, diagnostics, policy=_policy())


def _check_diagnostics(diagnostics: Topic, names: set[str]) -> None:
    """/diagnostics carried a status of every node, each with its node's name and values."""
    end = time.monotonic() + 10
    while time.monotonic() < end:
        seen = {s.name for a in diagnostics.all() for s in a.status}
        if names <= seen:
            break
        time.sleep(0.2)
    seen = {s.name: s for a in diagnostics.all() for s in a.status}
    assert names <= set(seen), f"no /diagnostics status from {sorted(names - set(seen))}"
    for name in names:
        status = seen[name]
        keys = {kv.key for kv in status.values}
        assert status.hardware_id.endswith(name) and status.message and {"state", "last error"} <= keys, (
            status
        )
    scorer = {kv.key: kv.value for kv in seen["scoop_scorer"].values}
    assert scorer["default model id"] and int(scorer["~/score_actions requests"]) >= 2
    driver = {kv.key: kv.value for kv in seen["scoop_arm_driver"].values}
    assert (
        float(driver["default force limit (N)"]) > 0
        and "/force_torque_sensor_broadcaster/wrench age (s)" in driver
    )
    capture = {kv.key for kv in seen["scoop_capture"].values}
    assert "/camera/camera/color/image_raw age (s)" in capture


def _check_views(views: dict[str, Topic], diagnostics: Topic, policy: str) -> None:
    """Each decision's posterior images and markers in the tray frame; each planned scoop as a
    JointTrajectory in base_link whose joint path is the one the arm driver executed."""
    trajectories = views["planned_trajectory"].all()
    assert len(trajectories) >= 2, len(trajectories)  # one per attempt
    for name in ("posterior/ucb", "posterior/mean/raw", "posterior/std/raw", "decision_markers"):
        msgs = views[name].all()
        assert msgs, f"nothing on /scoop_mission/{name}"
        frames = (
            {m.header.frame_id for m in msgs}
            if name != "decision_markers"
            else {mk.header.frame_id for m in msgs for mk in m.markers}
        )
        assert frames == {"tray"}, (name, frames)
    ucb = views["posterior/ucb"].all()[-1]
    assert ucb.encoding == "rgb8" and ucb.width > ucb.height > 0
    mean = float_image_values(views["posterior/mean/raw"].all()[-1])
    assert mean.shape == (12, 15) and np.isfinite(mean).any()
    if policy == "codega-ucb":
        assert np.nanmax(float_image_values(views["posterior/std/raw"].all()[-1])) > 0
    markers = views["decision_markers"].all()[-1].markers
    assert {"chosen", "candidates", "attempts"} <= {m.ns for m in markers}  # the 2nd decision shows attempt 1
    executed = {
        kv.value
        for a in diagnostics.all()
        for s in a.status
        if s.name == "scoop_arm_driver"
        for kv in s.values
        if kv.key == "last trajectory joints sha256"
    }
    paths = views["planned_path"].all()
    for jt, path in zip(trajectories, paths, strict=True):
        assert jt.header.frame_id == "base_link" and path.header.frame_id == "base_link"
        assert len(jt.joint_names) == 6 and len(jt.points) == len(path.poses) > 10
        assert trajectory_digest([p.positions for p in jt.points]) in executed
        times = [p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec for p in jt.points]
        assert times == sorted(times) and times[0] == 0.0


def test_killed_mission_node_loses_no_outcome(graph, ros_node, tmp_path):
    nodes, base_dir = _graph_spec(tmp_path)
    outcomes = Outcomes(ros_node)
    g = graph.start(nodes, base_dir=base_dir)
    _prepare(ros_node, seed=12)
    client = wait_for_action(ros_node, CollectSample, ACTION, timeout=120)
    assert send_goal(client, _goal("graph-crash", 3), timeout=30).accepted
    outcomes.wait(1, timeout=600)
    g.kill("scoop_mission")
    seen = {o.attempt for o in outcomes.got}
    before = [o.attempt for o in read_record(tmp_path / "records" / "graph-crash.mcap").outcomes]
    assert seen <= set(before)
    g.restart("scoop_mission")
    end = time.monotonic() + 60
    while "ready:" not in g.output("scoop_mission") and time.monotonic() < end:
        time.sleep(0.2)
    client = wait_for_action(ros_node, CollectSample, ACTION, timeout=60)
    handle = None
    deadline = time.monotonic() + 600
    while (handle is None or not handle.accepted) and time.monotonic() < deadline:
        # A just-restarted server may miss a request until discovery settles, or accept it and
        # lose the answer (CI: "failed to send response"): the resend is then refused while that
        # goal runs, and accepted once it ended; it resumes from the record with every attempt.
        try:
            handle = send_goal(client, _goal("graph-crash", 3), timeout=5)
        except TimeoutError:
            continue
        if not handle.accepted:
            time.sleep(2.0)
    assert handle is not None and handle.accepted
    res = get_result(handle, timeout=600).result
    if res.error_code != CollectSample.Result.BUDGET_EXHAUSTED:
        # A resumed attempt may end the mission by the world, recorded: after a force abort the
        # simulated arm was once left on the other elbow branch (CI 2026-12-25: joints
        # [-1.302, -3.784, 1.261, ...]), where no free move reaches the measuring pose. The live
        # simulator now guards the arm's branch (scoop_sim/impedance.py, branch_guard); this
        # stays accepted until CI runs show that no branch change is left.
        assert res.error_code == CollectSample.Result.EXECUTION_FAILED, res.error_msg
        assert "could not be brought to the measuring pose" in res.error_msg, res.error_msg
    attempts = [o.attempt for o in res.outcomes]
    n = 3 if res.error_code == CollectSample.Result.BUDGET_EXHAUSTED else len(attempts)
    assert len(attempts) > len(before), res.error_msg  # it resumed and scooped again
    assert attempts == list(range(1, n + 1)) and attempts[: len(before)] == before, res.error_msg
    assert [o.attempt for o in read_record(res.record_path).outcomes] == attempts
    assert seen <= set(attempts)
