"""Hostile inputs against the whole simulated graph (sim_mission.yaml).

Type-valid nonsense (``scoop_bringup.hostile``: NaN, +-inf, huge and limit values, empty,
huge or path-like strings, empty and oversized arrays, nested messages alike) to every
service and action of the graph, to the topics its nodes subscribe to, and to the numeric
parameters of every node. Asserted: no node dies, every request is answered, none holding a
nonsense value is answered with success, and the graph then completes a mission.
"""

from __future__ import annotations

import math
import random
import time

import pytest
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import ListParameters, SetParameters
from sensor_msgs.msg import CameraInfo, Image, JointState

from scoop_bringup.hostile import hostile_message, is_nonsense
from scoop_bringup.testing import (
    call,
    get_result,
    reset_test_terrain,
    send_goal,
    sim_mission_nodes,
    wait_for_action,
    wait_for_service,
    wait_future,
)
from scoop_msgs.action import CollectSample, ExecuteScoop
from scoop_msgs.srv import (
    CalibrateEmpty,
    CaptureObservation,
    ExtractPatches,
    MeasureVolume,
    PlanScoopTrajectory,
    ResetTerrain,
    ScoreActions,
)

pytestmark = [pytest.mark.graph, pytest.mark.slow]

SERVICES = [
    (ResetTerrain, "/scoop_sim/reset_terrain"),
    (CaptureObservation, "/scoop_capture/capture"),
    (ExtractPatches, "/scoop_patches/extract_patches"),
    (CalibrateEmpty, "/scoop_volume/calibrate_empty"),
    (MeasureVolume, "/scoop_volume/measure"),
    (ScoreActions, "/scoop_scorer/score_actions"),
    (PlanScoopTrajectory, "/scoop_trajectory/plan"),
]
ACTIONS = [
    (ExecuteScoop, "/scoop_arm_driver/execute_scoop"),
    (CollectSample, "/scoop_mission/collect_sample"),
]
TOPICS = [  # what the graph's nodes subscribe to
    (JointState, "/joint_states"),
    (PoseStamped, "/cartesian_compliance_controller/target_frame"),
    (PoseStamped, "/cartesian_compliance_controller/current_pose"),
    (WrenchStamped, "/force_torque_sensor_broadcaster/wrench"),
    (Image, "/camera/camera/color/image_raw"),
    (Image, "/camera/camera/aligned_depth_to_color/image_raw"),
    (CameraInfo, "/camera/camera/color/camera_info"),
]
PER_SERVICE = 100
PER_ACTION = 30
PER_TOPIC = 50
HOSTILE_PARAMETER_VALUES = [math.nan, math.inf, -math.inf, 1e308, -1e308]


class Tally:
    def __init__(self) -> None:
        self.sent = self.answered = self.nonsense = 0
        self.accepted: list[str] = []  # nonsense answered with success: defects
        self.lost: list[str] = []  # requests that got no answer at the first sending

    def answer(self, what: str, nonsense: bool, success: bool, detail: str = "") -> None:
        self.answered += 1
        self.nonsense += nonsense
        if nonsense and success:
            self.accepted.append(f"{what}: {detail}"[:300])


def _hostile_services(ros_node, tally: Tally, rng: random.Random) -> None:
    for srv_type, name in SERVICES:
        client = wait_for_service(ros_node, srv_type, name, timeout=120)
        for _ in range(PER_SERVICE):
            req = hostile_message(srv_type.Request(), rng)
            tally.sent += 1
            res = call(client, req, timeout=60)  # an unanswered request raises TimeoutError
            tally.answer(name, is_nonsense(req), res.error_code == 0, res.error_msg)


def _hostile_goals(ros_node, tally: Tally, rng: random.Random) -> None:
    for action_type, name in ACTIONS:
        client = wait_for_action(ros_node, action_type, name, timeout=120)
        for _ in range(PER_ACTION):
            goal = hostile_message(action_type.Goal(), rng)
            tally.sent += 1
            try:
                handle = send_goal(client, goal, timeout=30)
            except TimeoutError:  # the goal request or its answer was lost: counted, then sent again
                tally.lost.append(f"{name} goal")
                handle = send_goal(client, goal, timeout=60)
            if not handle.accepted:
                tally.answer(name, is_nonsense(goal), False)
                continue
            try:
                res = get_result(handle, timeout=30).result
            except TimeoutError:
                wait_future(handle.cancel_goal_async(), 10, "cancel")
                res = get_result(handle, timeout=60).result
            tally.answer(name, is_nonsense(goal), res.error_code == 0, res.error_msg)


def _hostile_topics(ros_node, tally: Tally, rng: random.Random) -> None:
    for msg_type, topic in TOPICS:
        pub = ros_node.create_publisher(msg_type, topic, 10)
        for _ in range(PER_TOPIC):
            pub.publish(hostile_message(msg_type(), rng))
            tally.sent += 1
            time.sleep(0.01)
        ros_node.destroy_publisher(pub)


def _hostile_parameters(ros_node, graph, tally: Tally) -> None:
    """Every float parameter of every node set to NaN, +-inf and +-1e308: each must be refused."""
    for label in graph.long_running:  # the one-shot controller switch has exited
        node_name = "/" + label
        listing = call(
            wait_for_service(ros_node, ListParameters, f"{node_name}/list_parameters"),
            ListParameters.Request(),
        )
        setter = wait_for_service(ros_node, SetParameters, f"{node_name}/set_parameters")
        from rcl_interfaces.srv import GetParameters

        getter = wait_for_service(ros_node, GetParameters, f"{node_name}/get_parameters")
        names = [n for n in listing.result.names if n != "use_sim_time"]
        values = call(getter, GetParameters.Request(names=names)).values
        for name, value in zip(names, values, strict=True):
            if value.type != ParameterType.PARAMETER_DOUBLE:
                continue
            for bad in HOSTILE_PARAMETER_VALUES:
                p = Parameter(
                    name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=bad)
                )
                tally.sent += 1
                out = call(setter, SetParameters.Request(parameters=[p])).results[0]
                tally.answer(f"{node_name} {name}={bad}", True, out.successful)


def test_hostile_inputs_kill_no_node_and_the_graph_then_completes_a_mission(graph, ros_node, tmp_path):
    nodes, base_dir = sim_mission_nodes(tmp_path / "records")
    g = graph.start(nodes, base_dir=base_dir)
    reset_test_terrain(ros_node, 13)
    rng = random.Random(12)
    tally = Tally()
    t0 = time.monotonic()
    _hostile_services(ros_node, tally, rng)
    _hostile_goals(ros_node, tally, rng)
    _hostile_topics(ros_node, tally, rng)
    _hostile_parameters(ros_node, g, tally)
    g.wait_one_shots()
    dead = [name for name in g.long_running if not g.alive(name)]
    print(
        f"\n[hostile] {tally.sent} requests/messages in {time.monotonic() - t0:.0f} s: "
        f"{tally.answered} answered ({tally.nonsense} with nonsense), {len(tally.accepted)} nonsense accepted, "
        f"{len(dead)} dead nodes {dead}, {len(tally.lost)} unanswered at the first sending {tally.lost}"
    )
    for line in tally.accepted:
        print("[hostile] accepted:", line)
    assert tally.sent >= 1000 and not dead and not tally.accepted, (dead, tally.accepted[:20])
    # The graph still completes a mission.
    reset_test_terrain(ros_node, 13)
    client = wait_for_action(ros_node, CollectSample, "/scoop_mission/collect_sample", timeout=60)
    goal = CollectSample.Goal(
        threshold_volume=1.0, max_attempts=1, policy="vol-max", gamma=-1.0, mission_id="after"
    )
    handle = send_goal(client, goal, timeout=30, resend=2)  # same mission_id: a duplicate resumes it
    deadline = time.monotonic() + 120
    while not handle.accepted and time.monotonic() < deadline:  # a goal whose answer was lost still runs
        time.sleep(2.0)
        handle = send_goal(client, goal, timeout=30, resend=2)
    res = get_result(handle, timeout=600).result
    assert res.error_code == CollectSample.Result.BUDGET_EXHAUSTED and res.attempts == 1, res.error_msg
    assert all(g.alive(name) for name in g.long_running)
