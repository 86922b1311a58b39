"""The simulated compliance controller publishes ~/current_pose only while active and with
solver.publish_state_feedback.

FZI's cartesian_compliance_controller publishes its current pose only when that parameter is
true (its default is false), and only from its update loop, i.e. while the controller manager
has it active; the arm driver cannot run without it. The controller node runs in this process
on a stand-in for the simulator (the members the node uses), so the test needs no MuJoCo scene.
"""

from __future__ import annotations

import os
import time

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.parameter import Parameter
from std_msgs.msg import Header

from scoop_description import CELL
from scoop_description.transforms import matrix_from_pose
from scoop_sim.sim_node import CONTROLLER_PARAMETERS, ComplianceControllerNode


class _SimStandIn:
    """What ComplianceControllerNode reads from ScoopSim: the base pose, stiffness, the tool pose."""

    def __init__(self) -> None:
        self.T_tray_base = matrix_from_pose(CELL.T_tray_base)
        self.stiffness: tuple[np.ndarray, np.ndarray] | None = None

    def set_stiffness(self, trans: np.ndarray, rot: np.ndarray) -> None:
        self.stiffness = (trans, rot)

    def tool_pose(self) -> np.ndarray:
        return matrix_from_pose(CELL.T_tray_measure)

    def set_target(self, T_tray_tool: np.ndarray, twist: np.ndarray | None = None) -> None:
        self.target = T_tray_tool


def _count(controller: ComplianceControllerNode, got: list) -> int:
    """Messages received on ~/current_pose after 20 publish_state calls."""
    before = len(got)
    for _ in range(20):
        controller.publish_state(Header(frame_id="base_link"))
        time.sleep(0.02)
    time.sleep(0.5)
    return len(got) - before


def _controller(ros_context, ros_node, tag: str, flag: bool | None, active: bool = True):
    name = f"ccc_test_{os.getpid()}_{tag}"
    args = ["--ros-args", "-r", f"__node:={name}"]
    if flag is not None:
        args += ["-p", f"solver.publish_state_feedback:={str(flag).lower()}"]
    controller = ComplianceControllerNode(_SimStandIn(), args, context=ros_context)
    if active:  # as the controller manager's switch_controller does
        controller.activate()
    got: list[PoseStamped] = []
    sub = ros_node.create_subscription(PoseStamped, f"/{name}/current_pose", got.append, 10)
    deadline = time.monotonic() + 10.0
    while controller.pose_pub.get_subscription_count() == 0:
        assert time.monotonic() < deadline, "the test subscriber was not matched within 10 s"
        time.sleep(0.05)
    return controller, sub, got


def test_current_pose_only_with_publish_state_feedback(ros_context, ros_node):
    off, sub_off, got_off = _controller(ros_context, ros_node, "off", False)
    on, sub_on, got_on = _controller(ros_context, ros_node, "default", None)
    try:
        assert _count(off, got_off) == 0
        assert _count(on, got_on) > 0  # this simulator's default: on
        # FZI reads the flag every control cycle: a change at run time takes effect at once
        assert on.set_parameters([Parameter("solver.publish_state_feedback", value=False)])[0].successful
        assert _count(on, got_on) == 0
        assert off.set_parameters([Parameter("solver.publish_state_feedback", value=True)])[0].successful
        assert _count(off, got_off) > 0
    finally:
        for node, sub in ((off, sub_off), (on, sub_on)):
            ros_node.destroy_subscription(sub)
            node.destroy_node()


def test_the_flag_defaults_to_on_here():
    spec = next(p for p in CONTROLLER_PARAMETERS if p.name == "solver.publish_state_feedback")
    assert spec.kind == "bool" and spec.default is True and not spec.read_only


def test_no_current_pose_while_inactive(ros_context, ros_node):
    controller, sub, got = _controller(ros_context, ros_node, "inactive", True, active=False)
    try:
        assert not controller.active  # loaded inactive, as the real cell's spawner leaves it
        assert _count(controller, got) == 0
        controller.activate()  # starts from the tool's current pose
        np.testing.assert_allclose(controller.sim.target, controller.sim.tool_pose())
        assert _count(controller, got) > 0
        controller.deactivate()
        assert _count(controller, got) == 0
    finally:
        ros_node.destroy_subscription(sub)
        controller.destroy_node()
