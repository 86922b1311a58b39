"""The simulator node as a process: hardware topics, controller manager, compliance-controller
interface, bad input.

As on the real cell, the compliance controller starts inactive: it ignores targets and publishes
no current_pose until ``scoop_switch_controllers`` (the graph's one-shot, as an operator runs it)
switches it on in place of the joint trajectory controller; then it follows targets from where
the arm is (no jump to a target sent while it was off)."""

from __future__ import annotations

import math
import pathlib
import time

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from sensor_msgs.msg import CameraInfo, Image, JointState

from scoop_bringup.testing import call, controller_states, receive, wait_for_service
from scoop_description import CELL
from scoop_description.kinematics import fk_base_flange
from scoop_description.transforms import matrix_from_pose, quaternion_from_rotation
from scoop_msgs.srv import ResetTerrain

pytestmark = [pytest.mark.graph, pytest.mark.slow]
CONFIG = pathlib.Path(__file__).resolve().parents[1] / "config" / "sim.yaml"


def _node_spec() -> list[dict]:
    return [
        {
            "package": "scoop_sim",
            "executable": "sim_node",
            "name": "scoop_sim",
            "parameters": ["package://scoop_description/config/cell.yaml", str(CONFIG), {"camera_rate": 5.0}],
        }
    ]


def _target(
    x: float, y: float, z: float, q: tuple[float, float, float, float], frame: str = "base_link"
) -> PoseStamped:
    msg = PoseStamped()
    msg.header.frame_id = frame
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = x, y, z
    msg.pose.orientation.x, msg.pose.orientation.y, msg.pose.orientation.z, msg.pose.orientation.w = q
    return msg


def _tool_in_base(q: np.ndarray) -> np.ndarray:
    """scoop_tip in base_link (4x4) from the joint positions (rad), by the cell's DH chain."""
    return fk_base_flange(q) @ matrix_from_pose(CELL.T_flange_tip)


def _switch(graph, name: str, *argv: str) -> tuple[int, str]:
    """Run scoop_switch_controllers once (as the graph's one-shot); its exit code and output."""
    run = graph.start(
        [
            {
                "package": "scoop_bringup",
                "executable": "scoop_switch_controllers",
                "name": name,
                "arguments": list(argv),
                "one_shot": True,
            }
        ]
    )
    code = run.wait_exit(name, timeout=120)
    return code, run.output(name)


def _switch_on(graph, g, ros_node, pub) -> tuple[np.ndarray, np.ndarray]:
    """Before the switch: states listed, targets ignored, no current_pose; then the console script
    switches the compliance controller on. Returns the joints (rad) and tool pose (base_link) before."""
    states = controller_states(ros_node)
    assert states["cartesian_compliance_controller"] == "inactive", states
    assert states["scaled_joint_trajectory_controller"] == "active", states
    assert (
        states["force_torque_sensor_broadcaster"] == "active"
        and states["joint_state_broadcaster"] == "active"
    )
    with pytest.raises(TimeoutError):  # FZI publishes state only from its update loop, i.e. while active
        receive(ros_node, PoseStamped, "/cartesian_compliance_controller/current_pose", timeout=3.0)
    q_before = np.array(receive(ros_node, JointState, "/joint_states").position)
    T_before = _tool_in_base(q_before)
    q_tool = tuple(float(v) for v in quaternion_from_rotation(T_before[:3, :3]))
    # 5 cm lower, the tool's orientation: a target an active controller follows (as below)
    lower = _target(T_before[0, 3], T_before[1, 3], T_before[2, 3] - 0.05, q_tool)
    deadline = time.monotonic() + 30.0
    while "ignoring target_frame" not in g.output("scoop_sim") and time.monotonic() < deadline:
        for _ in range(10):
            pub.publish(lower)
        time.sleep(0.3)
    assert "ignoring target_frame" in g.output("scoop_sim")
    q_still = np.array(receive(ros_node, JointState, "/joint_states", count=50)[-1].position)
    assert np.max(np.abs(q_still - q_before)) < 0.005, "the inactive controller moved the arm"

    # strict, without handing over the joints: refused (both controllers would claim them), exit 1
    code, out = _switch(graph, "switch_refused", "--activate", "cartesian_compliance_controller", "--strict")
    assert code == 1 and "currently claimed by another controller" in out, out
    assert controller_states(ros_node)["cartesian_compliance_controller"] == "inactive"
    code, out = _switch(
        graph,
        "switch_on",
        "--activate", "cartesian_compliance_controller",
        "--deactivate", "scaled_joint_trajectory_controller",
        "--strict",
    )  # fmt: skip
    assert code == 0 and "Successfully switched controllers!" in out, out
    assert "cartesian_compliance_controller" in out and "active" in out  # the listed states
    states = controller_states(ros_node)
    assert states["cartesian_compliance_controller"] == "active", states
    assert states["scaled_joint_trajectory_controller"] == "inactive", states
    return q_before, T_before


def test_sim_node_serves_hardware_interface(graph, ros_node):
    g = graph.start(_node_spec())
    reset = wait_for_service(ros_node, ResetTerrain, "/scoop_sim/reset_terrain", timeout=60.0)

    bad = call(reset, ResetTerrain.Request(seed=1, spec_yaml="{composition: single, materials: [Lava]}"))
    assert bad.error_code == ResetTerrain.Response.UNKNOWN_MATERIAL and "Sand" in bad.error_msg
    bad = call(reset, ResetTerrain.Request(seed=1, spec_yaml="{composition: stripes, materials: [Sand]}"))
    assert bad.error_code == ResetTerrain.Response.UNKNOWN_COMPOSITION
    bad = call(reset, ResetTerrain.Request(seed=1, spec_yaml="[not, a, mapping"))
    assert bad.error_code == ResetTerrain.Response.INVALID_SPEC
    for spec in (  # numbers that overflowed the terrain generator
        "{composition: single, materials: [Sand], features: [{kind: mound, x: 0, y: 0, height: 1.0e308, width: 0.1}]}",
        "{composition: single, materials: [Sand], features: [{kind: ridge, x: 0, y: 0, height: 0.05, width: .inf}]}",
        "{composition: single, materials: [Sand], base_height: .nan}",
    ):
        bad = call(reset, ResetTerrain.Request(seed=1, spec_yaml=spec))
        assert bad.error_code == ResetTerrain.Response.INVALID_SPEC, bad.error_msg
    ok = call(
        reset, ResetTerrain.Request(seed=7, spec_yaml="{composition: partition, materials: [Sand, Gravel]}")
    )
    assert ok.error_code == ResetTerrain.Response.SUCCESS, ok.error_msg
    assert ok.composition == "partition" and list(ok.materials) == ["Sand", "Gravel"]

    rgb = receive(ros_node, Image, "/camera/camera/color/image_raw", timeout=30.0)
    depth = receive(ros_node, Image, "/camera/camera/aligned_depth_to_color/image_raw", timeout=30.0)
    info = receive(ros_node, CameraInfo, "/camera/camera/color/camera_info", timeout=30.0)
    assert (rgb.encoding, rgb.width, rgb.height) == ("rgb8", 640, 480)
    assert depth.encoding == "16UC1"
    mm = np.frombuffer(bytes(depth.data), dtype="<u2").reshape(480, 640)
    assert 690 < int(np.median(mm[200:280, 280:360])) < 900  # terrain 0.0-0.2 m above the floor, 0.9 m below
    assert info.k[0] == pytest.approx(460.0) and info.k[2] == pytest.approx(319.5)
    joints = receive(ros_node, JointState, "/joint_states")
    assert joints.name[0] == "shoulder_pan_joint" and len(joints.position) == 6

    pub = ros_node.create_publisher(PoseStamped, "/cartesian_compliance_controller/target_frame", 10)
    deadline = time.monotonic() + 30.0  # discovery: messages published before it are dropped
    while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
        time.sleep(0.05)
    assert pub.get_subscription_count() >= 1, "the sim node never subscribed to target_frame"
    q_before, T_before = _switch_on(graph, g, ros_node, pub)

    pose0 = receive(ros_node, PoseStamped, "/cartesian_compliance_controller/current_pose")
    assert pose0.header.frame_id == "base_link"
    p, o = pose0.pose.position, pose0.pose.orientation
    # no jump: activated where the arm was, not at the target sent while inactive
    assert np.linalg.norm([p.x - T_before[0, 3], p.y - T_before[1, 3], p.z - T_before[2, 3]]) < 0.005
    q_after = np.array(receive(ros_node, JointState, "/joint_states", count=50)[-1].position)
    assert np.max(np.abs(q_after - q_before)) < 0.01, (q_after - q_before).tolist()
    # bad targets are rejected and the node keeps running; sent until a rejection is logged
    # (the publisher may see the subscription before the subscription has matched it, and
    # messages sent in that window are dropped)
    bad_targets = (
        _target(math.nan, 0.0, 0.3, (0.0, 0.0, 0.0, 1.0)),
        _target(3.0, 0.0, 0.3, (0.0, 0.0, 0.0, 1.0)),
        _target(math.inf, 0.0, 0.3, (0.0, 0.0, 0.0, 1.0)),
        _target(1e300, -1e300, 1e300, (0.0, 0.0, 0.0, 1.0)),
        _target(0.0, 0.3, 0.3, (math.inf, 0.0, 0.0, 1.0)),
        _target(0.0, 0.3, 0.3, (0.0, 0.0, 0.0, 0.0)),
        _target(0.0, 0.3, -0.5, (0.0, 0.0, 0.0, 1.0)),  # under the tray floor
        _target(p.x, p.y, p.z - 0.05, (o.x, o.y, o.z, o.w), frame="tool0"),
    )
    deadline = time.monotonic() + 30.0
    while "rejected target_frame" not in g.output("scoop_sim") and time.monotonic() < deadline:
        for msg in bad_targets:
            pub.publish(msg)
            time.sleep(0.01)  # within the subscription's queue depth
        time.sleep(0.5)
    assert "rejected target_frame" in g.output("scoop_sim")
    odd = _target(p.x, p.y, p.z, (o.x, o.y, o.z, o.w))
    for sec in (0, 2**31 - 1, 1, 0):  # stamps out of order, far apart, unset
        odd.header.stamp.sec = sec
        pub.publish(odd)
    # soft stiffness at run time, then a target 5 cm lower: the tool follows
    params = wait_for_service(ros_node, SetParameters, "/cartesian_compliance_controller/set_parameters")
    soft = [
        Parameter(
            name=f"stiffness.{n}", value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=v)
        )
        for n, v in (
            ("trans_x", 250.0),
            ("trans_y", 250.0),
            ("trans_z", 250.0),
            ("rot_x", 6.0),
            ("rot_y", 6.0),
            ("rot_z", 6.0),
        )
    ]
    results = call(params, SetParameters.Request(parameters=soft)).results
    assert all(r.successful for r in results)
    bad = Parameter(
        name="stiffness.trans_x", value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=-5.0)
    )
    assert not call(params, SetParameters.Request(parameters=[bad])).results[0].successful
    goal_z = p.z - 0.05
    for _ in range(20):
        pub.publish(_target(p.x, p.y, goal_z, (o.x, o.y, o.z, o.w)))
    moved = receive(ros_node, PoseStamped, "/cartesian_compliance_controller/current_pose", count=300)[-1]
    assert moved.pose.position.z < p.z - 0.03
    # a reachable target high above the tray (tray z 1.35 m, base z 1.05 m) is accepted
    z_high = -1.0
    for _ in range(30):  # up to ~30 s of simulation on a loaded machine
        pub.publish(_target(0.0, 0.25, 1.05, (0.0, 0.0, 0.0, 1.0)))
        high = receive(ros_node, PoseStamped, "/cartesian_compliance_controller/current_pose", count=100)[-1]
        z_high = high.pose.position.z
        if z_high > moved.pose.position.z + 0.3:
            break
    assert z_high > moved.pose.position.z + 0.3
    assert g.alive("scoop_sim")
    assert "rejected target_frame" in g.output("scoop_sim")
