"""trajectory_node as a process: plans on ~/plan, answers bad requests with a code, uses /joint_states."""

from __future__ import annotations

import time

import numpy as np
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from sensor_msgs.msg import JointState

from scoop_bringup.testing import call, wait_for_service
from scoop_msgs.msg import ScoopAction
from scoop_msgs.srv import PlanFirstFeasible, PlanScoopTrajectory
from scoop_planner.trajectory import ScoopTrajectoryPlanner
from scoop_planner.ur5e_kinematics import JOINT_NAMES

pytestmark = pytest.mark.graph
HOME = ScoopTrajectoryPlanner().measure_pose_joints()
NODE = [
    {
        "package": "scoop_planner",
        "executable": "trajectory_node",
        "name": "scoop_trajectory",
        "parameters": ["package://scoop_description/config/cell.yaml"],
    }
]


def _request(depth: float = 0.05, start=HOME, stiffness: int = ScoopAction.STIFFNESS_HARD):
    req = PlanScoopTrajectory.Request()
    req.action = ScoopAction(x=0.05, y=0.02, yaw=-np.pi / 4, depth=depth, stiffness=stiffness)
    req.surface_z = 0.1
    req.start_joints = [float(v) for v in start]
    return req


@pytest.fixture
def planner(graph, ros_node):
    g = graph.start(NODE)
    client = wait_for_service(ros_node, PlanScoopTrajectory, "/scoop_trajectory/plan", timeout=60)
    return g, client


def test_plans_and_reports_errors_while_staying_up(planner, ros_node) -> None:
    g, client = planner
    res = call(client, _request(), timeout=30)
    assert res.error_code == PlanScoopTrajectory.Response.SUCCESS, res.error_msg
    tr = res.trajectory
    n = len(tr.time_from_start)
    assert n > 100 and len(tr.tool_poses) == 7 * n and len(tr.joint_positions) == 6 * n and len(tr.phase) == n
    assert tr.header.frame_id == "base_link" and tr.tool_frame == "scoop_tip"
    assert tuple(tr.joint_names) == JOINT_NAMES
    np.testing.assert_allclose(np.asarray(tr.joint_positions[:6]), HOME, atol=1e-9)
    assert sorted(set(tr.phase)) == list(range(6))
    # The same numbers as the core computes.
    core = ScoopTrajectoryPlanner().plan(0.05, 0.02, -np.pi / 4, 0.05, 0.1, HOME)
    np.testing.assert_allclose(np.asarray(tr.tool_poses).reshape(-1, 7), core.tool_poses, atol=1e-9)

    for bad, phrase in [
        (_request(depth=0.5), "depth must be in"),
        (_request(start=HOME[:4]), "6 finite joint angles"),
        (_request(stiffness=7), "stiffness must be"),
        (_request(start=[]), "no /joint_states"),
    ]:
        r = call(client, bad, timeout=30)
        assert r.error_code == PlanScoopTrajectory.Response.INVALID_REQUEST and phrase in r.error_msg
    assert g.alive("scoop_trajectory")


def test_sigint_ends_a_long_plan_first_search_at_once(planner, ros_node) -> None:
    """SIGINT while ~/plan_first works down a long ranked list (the mission's lists hold up to
    max_screen_tries paths, seconds of screening): the search stops before its next action and
    the node exits 0 at once instead of after the whole list (it held a graph's SIGINT 5.3 s)."""
    g, _ = planner
    client = wait_for_service(ros_node, PlanFirstFeasible, "/scoop_trajectory/plan_first", timeout=60)
    req = PlanFirstFeasible.Request()
    far = ScoopAction(x=0.44, y=0.29, yaw=0.0, depth=0.05, stiffness=ScoopAction.STIFFNESS_HARD)
    req.actions = [far] * 20000  # each screened out in ~2 ms: ~40 s in all
    req.surface_z = [0.1] * len(req.actions)
    req.start_joints = [float(v) for v in HOME]
    future = client.call_async(req)
    time.sleep(2.0)  # the request reached the node, which screens
    assert not future.done(), "the whole list was screened already"
    code, took = g.interrupt("scoop_trajectory", timeout=60.0)
    assert code == 0 and took < 3.0, (code, took, g.output("scoop_trajectory")[-2000:])


def test_empty_start_joints_use_joint_states(planner, ros_node) -> None:
    _, client = planner
    pub = ros_node.create_publisher(JointState, "/joint_states", 10)
    names = [
        "elbow_joint",
        "shoulder_lift_joint",
        "shoulder_pan_joint",
        "wrist_1_joint",
        "wrist_2_joint",
        "wrist_3_joint",
    ]
    order = [2, 1, 0, 3, 4, 5]  # the UR driver publishes in its own order: mapped by name
    msg = JointState(name=names, position=[float(HOME[i]) for i in order])
    deadline = time.monotonic() + 20
    res = None
    while time.monotonic() < deadline:
        pub.publish(msg)
        res = call(client, _request(start=[]), timeout=30)
        if res.error_code == 0:
            break
        time.sleep(0.2)
    assert res is not None and res.error_code == 0, res.error_msg
    np.testing.assert_allclose(np.asarray(res.trajectory.joint_positions[:6]), HOME, atol=1e-9)


def test_invalid_parameters_are_rejected(planner, ros_node) -> None:
    _, client = planner
    setp = wait_for_service(ros_node, SetParameters, "/scoop_trajectory/set_parameters", 30)
    getp = wait_for_service(ros_node, GetParameters, "/scoop_trajectory/get_parameters", 30)
    bad = Parameter(
        name="max_velocity",
        value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=[1.0] * 5),
    )
    res = call(setp, SetParameters.Request(parameters=[bad]), 30)
    assert not res.results[0].successful and "6 values" in res.results[0].reason
    slow = Parameter(
        name="max_velocity",
        value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=[0.3] * 6),
    )
    assert call(setp, SetParameters.Request(parameters=[slow]), 30).results[0].successful
    got = call(getp, GetParameters.Request(names=["max_velocity", "cell.T_tray_base"]), 30)
    assert list(got.values[0].double_array_value) == [0.3] * 6
    assert list(got.values[1].double_array_value) == [0.0, -0.5, 0.3, 0.0, 0.0, 0.0]
    res = call(client, _request(), timeout=30)
    assert res.error_code == 0
    q = np.asarray(res.trajectory.joint_positions).reshape(-1, 6)
    t = np.asarray(res.trajectory.time_from_start)
    assert np.max(np.abs(np.diff(q, axis=0)) / np.maximum(np.diff(t), 1e-9)[:, None]) <= 0.3 * 1.01
