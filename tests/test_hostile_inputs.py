"""Hostile inputs against the whole simulated graph (sim_mission.yaml).

Type-valid nonsense (``scoop_bringup.hostile``: NaN, +-inf, huge and limit values, empty,
huge or path-like strings, empty and oversized arrays, nested messages alike) to every
service and action of the graph, to the topics its nodes subscribe to, and to the numeric
parameters of every node. The services are the ones the running graph advertises (the
project's own, the controller manager's, the F/T zeroing, the driver's lifecycle services),
less the parameter and type-description services every rclpy node serves, whose hostile
values are the parameter part. Asserted: no node dies, every request is answered, none
holding a nonsense value is answered with success, and the graph then completes a mission.
"""

from __future__ import annotations

import importlib
import math
import random
import time

import pytest
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, ListParameters, SetParameters
from sensor_msgs.msg import CameraInfo, Image, JointState

from scoop_bringup.hostile import HUGE_STRING, hostile_message, is_nonsense
from scoop_bringup.testing import (
    call,
    get_result,
    lifecycle_state,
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
PER_SERVICE = 100  # requests to each service of SERVICES
PER_OTHER_SERVICE = 30  # to each other service the graph advertises
# every rclpy node's own services: their hostile values are _hostile_parameters'
GENERIC_SERVICE_TYPES = frozenset(
    {
        "rcl_interfaces/srv/DescribeParameters",
        "rcl_interfaces/srv/GetParameterTypes",
        "rcl_interfaces/srv/GetParameters",
        "rcl_interfaces/srv/ListParameters",
        "rcl_interfaces/srv/SetParameters",
        "rcl_interfaces/srv/SetParametersAtomically",
        "type_description_interfaces/srv/GetTypeDescription",
    }
)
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


def succeeded(res) -> tuple[bool, str]:
    """Whether a response says success (``error_code`` 0, or ``ok`` / ``success`` true), and its
    sentence; a query's answer (no such field: list_controllers, get_state) is no success."""
    detail = str(getattr(res, "error_msg", getattr(res, "message", "")))
    if hasattr(res, "error_code"):
        return res.error_code == 0, detail
    for flag in ("ok", "success"):
        if hasattr(res, flag):
            return bool(getattr(res, flag)), detail
    return False, detail


def graph_services(ros_node) -> list[tuple[type, str]]:
    """Every service the running graph advertises, less SERVICES, GENERIC_SERVICE_TYPES, the
    actions' services and the test clients' (this one's, and earlier tests' still listed)."""
    own = {name for _, name in SERVICES}
    found = []
    for name, types in sorted(ros_node.get_service_names_and_types()):
        if name in own or name.startswith("/test_client_") or types[0] in GENERIC_SERVICE_TYPES:
            continue
        if "/_action/" in name:  # an action's own services: _hostile_goals sends its goals
            continue
        package, _, srv = types[0].split("/")
        found.append((getattr(importlib.import_module(f"{package}.srv"), srv), name))
    return found


def _hostile_services(ros_node, tally: Tally, rng: random.Random) -> list[str]:
    """Hostile requests to every service; returns the names of the services discovered."""
    for srv_type, name in SERVICES:
        wait_for_service(ros_node, srv_type, name, timeout=120)
    time.sleep(2.0)  # the other nodes' services are discovered alike
    services = [(t, n, PER_SERVICE) for t, n in SERVICES]
    services += [(t, n, PER_OTHER_SERVICE) for t, n in graph_services(ros_node)]
    for srv_type, name, count in services:
        client = wait_for_service(ros_node, srv_type, name, timeout=120)
        for _ in range(count):
            req = hostile_message(srv_type.Request(), rng)
            tally.sent += 1
            res = call(client, req, timeout=60)  # an unanswered request raises TimeoutError
            ok, detail = succeeded(res)
            tally.answer(name, is_nonsense(req), ok, detail)
    return [n for _, n, _ in services]


def _hostile_goals(ros_node, tally: Tally, rng: random.Random) -> None:
    for action_type, name in ACTIONS:
        client = wait_for_action(ros_node, action_type, name, timeout=120)
        for _ in range(PER_ACTION):
            goal = hostile_message(action_type.Goal(), rng)
            tally.sent += 1
            try:
                handle = send_goal(client, goal, timeout=30, resend=0)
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


def _hostile_values(value: ParameterValue) -> list[ParameterValue]:
    """Nonsense of the parameter's own type: non-finite and huge floats, the int64 limits, a huge
    string, an oversized or non-finite float array (none for bools and other arrays)."""
    t = value.type
    if t == ParameterType.PARAMETER_DOUBLE:
        return [ParameterValue(type=t, double_value=v) for v in HOSTILE_PARAMETER_VALUES]
    if t == ParameterType.PARAMETER_INTEGER:
        return [ParameterValue(type=t, integer_value=v) for v in (-(2**63), 2**63 - 1)]
    if t == ParameterType.PARAMETER_STRING:
        return [ParameterValue(type=t, string_value="x" * HUGE_STRING)]
    if t == ParameterType.PARAMETER_DOUBLE_ARRAY:
        n = max(1, len(value.double_array_value))
        return [
            ParameterValue(type=t, double_array_value=[math.nan] * n),
            ParameterValue(type=t, double_array_value=[1e308] * n),
            ParameterValue(type=t, double_array_value=[0.0] * 100_000),
        ]
    return []


def _graph_nodes(ros_node) -> list[str]:
    """Every node of the running graph that serves parameters (the sim process holds three),
    less the test's own clients: this one, and earlier tests' that discovery still lists (CI:
    a destroyed ``test_client_*`` node was listed, without its services)."""
    served = {name for name, _ in ros_node.get_service_names_and_types()}
    names = {f"{ns.rstrip('/')}/{name}" for name, ns in ros_node.get_node_names_and_namespaces()}
    return sorted(
        n
        for n in names
        if not n.split("/")[-1].startswith("test_client_") and f"{n}/list_parameters" in served
    )


def _hostile_parameters(ros_node, tally: Tally) -> list[str]:
    """Every parameter of every node set to nonsense of its type (_hostile_values): each must be
    refused. Returns the nodes."""
    nodes = _graph_nodes(ros_node)
    for node_name in nodes:
        listing = call(
            wait_for_service(ros_node, ListParameters, f"{node_name}/list_parameters"),
            ListParameters.Request(),
        )
        setter = wait_for_service(ros_node, SetParameters, f"{node_name}/set_parameters")
        getter = wait_for_service(ros_node, GetParameters, f"{node_name}/get_parameters")
        names = [n for n in listing.result.names if n != "use_sim_time"]
        values = call(getter, GetParameters.Request(names=names)).values
        for name, value in zip(names, values, strict=True):
            for bad in _hostile_values(value):
                p = Parameter(name=name, value=bad)
                tally.sent += 1
                out = call(setter, SetParameters.Request(parameters=[p])).results[0]
                shown = str(bad)[:120]
                tally.answer(f"{node_name} {name}={shown}", True, out.successful)
    return nodes


# The fuzzing alone took 419 s in the CI run of dba7bd6 (2,034 requests beside another graph test
# on 2 cores), and the mission after it (calibration, the move, a 9.2 s scoop the loaded
# simulator ran in 78 s) was still going when the default 600 s per-test limit ended it.
@pytest.mark.timeout(1200)
def test_hostile_inputs_kill_no_node_and_the_graph_then_completes_a_mission(graph, ros_node, tmp_path):
    nodes, base_dir = sim_mission_nodes(tmp_path / "records")
    g = graph.start(nodes, base_dir=base_dir)
    reset_test_terrain(ros_node, 13)
    rng = random.Random(12)
    tally = Tally()
    t0 = time.monotonic()
    services = _hostile_services(ros_node, tally, rng)
    for expected in (  # the interfaces the upstream stacks serve, and the planner's own
        "/scoop_trajectory/plan_first",
        "/scoop_trajectory/plan_to_measure",
        "/scoop_trajectory/plan_to_observe",
        "/controller_manager/switch_controller",
        "/controller_manager/list_controllers",
        "/io_and_status_controller/zero_ftsensor",
        "/scoop_arm_driver/change_state",
    ):
        assert expected in services, services
    _hostile_goals(ros_node, tally, rng)
    _hostile_topics(ros_node, tally, rng)
    g.wait_one_shots()  # the controller switch has exited (its node is not fuzzed)
    nodes = _hostile_parameters(ros_node, tally)
    assert {"/scoop_sim", "/cartesian_compliance_controller", "/controller_manager"} <= set(nodes), nodes
    g.wait_one_shots()
    dead = [name for name in g.long_running if not g.alive(name)]
    print(
        f"\n[hostile] {len(services)} services, {len(nodes)} nodes' parameters, {tally.sent} requests/messages in {time.monotonic() - t0:.0f} s: "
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
    assert lifecycle_state(ros_node) == "active"  # no hostile change_state moved the driver
