"""tf_node in a process of its own, fed joint states by the test: /tf_static reaches a subscriber
that joins after it was published (transient local), /tf carries base_link -> tool0 for the
joints sent, and the tree gives the cell's camera and the planner-free FK of scoop_tip."""

from __future__ import annotations

import time

import numpy as np
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from scoop_bringup.conversions import frame_transform
from scoop_bringup.testing import call, receive, wait_for_service, wait_for_topic
from scoop_description import CELL, UR5E
from scoop_description.kinematics import fk_base_flange
from scoop_description.tf_tree import lookup
from scoop_description.transforms import invert_transform, matrix_from_pose
from tf2_msgs.msg import TFMessage

pytestmark = pytest.mark.graph

Q = [-3.0, -1.3, -2.0, -1.2, 1.5, 0.6]
LATCHED = QoSProfile(
    depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)


def edges_of(msg: TFMessage):
    return [frame_transform(t) for t in msg.transforms]


def test_tf_node_publishes_the_cells_frames_latched_and_the_arm_from_joint_states(graph, ros_node):
    graph.start(
        [
            {
                "package": "scoop_bringup",
                "executable": "tf_node",
                "name": "scoop_tf",
                "parameters": ["package://scoop_description/config/cell.yaml", {"tool0_controller": True}],
            }
        ]
    )
    wait_for_topic(ros_node, "/tf_static", timeout=60)
    time.sleep(1.0)  # published long before this subscriber exists
    static = receive(ros_node, TFMessage, "/tf_static", timeout=30, qos=LATCHED)
    pairs = {(t.header.frame_id, t.child_frame_id) for t in static.transforms}
    assert pairs == {
        ("base_link", "tray"),
        ("tray", "camera_color_optical_frame"),
        ("base_link", "base"),
        ("tool0", "scoop_tip"),
        ("tool0", "tool0_controller"),
    }
    T_base_camera = invert_transform(matrix_from_pose(CELL.T_tray_base)) @ matrix_from_pose(
        CELL.T_tray_camera
    )
    np.testing.assert_allclose(
        lookup(edges_of(static), "base_link", "camera_color_optical_frame"), T_base_camera, atol=1e-9
    )

    # a joint state in another joint order, and one lacking a joint (ignored, the node goes on)
    pub = ros_node.create_publisher(JointState, "/joint_states", 10)
    names = list(reversed(UR5E.joint_names))
    good = JointState(name=names, position=list(reversed(Q)))
    bad = JointState(name=names[:5], position=list(reversed(Q))[:5])
    ros_node.create_timer(0.05, lambda: (pub.publish(bad), pub.publish(good)))
    dynamic = receive(ros_node, TFMessage, "/tf", timeout=30)
    assert [(t.header.frame_id, t.child_frame_id) for t in dynamic.transforms] == [("base_link", "tool0")]
    assert dynamic.transforms[0].header.stamp.sec > 0  # an unstamped joint state is stamped now
    tree = edges_of(static) + edges_of(dynamic)
    expected_tip = fk_base_flange(np.array(Q)) @ matrix_from_pose(CELL.T_flange_tip)
    np.testing.assert_allclose(lookup(tree, "base_link", "scoop_tip"), expected_tip, atol=1e-9)
    T_tray_tip = matrix_from_pose(CELL.T_tray_base) @ expected_tip
    np.testing.assert_allclose(lookup(tree, "tray", "scoop_tip"), T_tray_tip, atol=1e-9)

    # a new hand-eye calibration set at run time goes out on /tf_static, whole
    calibrated = [0.01, -0.02, 0.92, 3.1, 0.02, 0.01]
    client = wait_for_service(ros_node, SetParameters, "/scoop_tf/set_parameters", timeout=30)
    value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=calibrated)
    response = call(
        client, SetParameters.Request(parameters=[Parameter(name="cell.T_tray_camera", value=value)])
    )
    assert response.results[0].successful, response.results[0].reason
    deadline = time.monotonic() + 30
    while True:
        static = receive(ros_node, TFMessage, "/tf_static", timeout=30, qos=LATCHED)
        T = lookup(edges_of(static), "tray", "camera_color_optical_frame")
        if np.allclose(T, matrix_from_pose(calibrated), atol=1e-9) or time.monotonic() > deadline:
            break
    np.testing.assert_allclose(T, matrix_from_pose(calibrated), atol=1e-9)
    assert len(static.transforms) == 5
    assert graph.graphs[0].alive("scoop_tf")


def test_on_the_real_cell_tf_node_leaves_the_arm_and_tool_to_the_ur_driver(graph, ros_node):
    graph.start(
        [
            {
                "package": "scoop_bringup",
                "executable": "tf_node",
                "name": "scoop_tf",
                "parameters": [
                    "package://scoop_description/config/cell.yaml",
                    {"arm": False, "tool": False, "camera_frame": "cam_optical"},
                ],
            }
        ]
    )
    wait_for_topic(ros_node, "/tf_static", timeout=60)
    static = receive(ros_node, TFMessage, "/tf_static", timeout=30, qos=LATCHED)
    assert {(t.header.frame_id, t.child_frame_id) for t in static.transforms} == {
        ("base_link", "tray"),
        ("tray", "cam_optical"),
    }
    time.sleep(0.5)  # the node's endpoints are announced together: a joint-state reader would be seen
    assert ros_node.count_subscribers("/joint_states") == 0
