"""``tf_node`` (``/scoop_tf``): the cell's frames on ``/tf_static`` and the arm's on ``/tf``.

- ``/tf_static`` (tf2_msgs/TFMessage; reliable, transient local, depth 1, as tf2's static
  broadcaster: a subscriber that joins later still gets it): ``base_link -> tray``,
  ``tray -> <camera_frame>`` (``cell.T_tray_camera``, the hand-eye calibration; left out with
  ``calibration: external``), with ``tool`` ``tool0 -> scoop_tip`` (``cell.T_flange_tip``), with ``arm``
  ``base_link -> base`` (UR's DH base), with ``tool0_controller`` ``tool0 -> tool0_controller``.
  Published once at start, and again, whole, when ``cell.T_tray_camera`` is set.
- ``/tf`` (reliable, volatile, depth 100, as tf2's broadcaster), with ``arm``: ``base_link ->
  tool0`` by forward kinematics of each ``joint_states_topic`` message, stamped with its stamp.

The transforms come from scoop_description (tf_tree, kinematics); this node only converts.
On the real cell the UR driver's robot_state_publisher owns the arm's links and, from the
cell's URDF, ``tool0 -> scoop_tip``: run it there with ``arm: false`` and ``tool: false``
(scoop_bringup/config/real_cell.yaml).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from scoop_bringup.conversions import tf_message
from scoop_description import CELL, DescriptionError
from scoop_description.tf_tree import (
    CAMERA_FRAME,
    FrameError,
    FrameTransform,
    arm_transforms,
    joint_vector,
    static_transforms,
)
from scoop_description.transforms import TransformError
from scoop_node import Param, Parameters, run
from scoop_node.diagnostics import DIAGNOSTIC_PARAMETERS, Diagnostics
from scoop_node.health import Level
from tf2_msgs.msg import TFMessage

NODE_NAME = "scoop_tf"
STATIC_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
DYNAMIC_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
CALIBRATIONS = ("cell", "external")


def _pose_param(name: str, default, description: str, read_only: bool) -> Param:
    return Param(name, "float[]", list(default), description, length=6, read_only=read_only)


PARAMETERS = (
    _pose_param(
        "cell.T_tray_base",
        CELL.T_tray_base,
        "UR5e base_link in the tray frame [x, y, z, roll, pitch, yaw] (m, rad)",
        read_only=True,
    ),
    _pose_param(
        "cell.T_tray_camera",
        CELL.T_tray_camera,
        "camera optical frame in the tray frame [x, y, z, roll, pitch, yaw] (m, rad; the hand-eye "
        "calibration): setting it republishes /tf_static",
        read_only=False,
    ),
    _pose_param(
        "cell.T_flange_tip",
        CELL.T_flange_tip,
        "scoop_tip on the flange tool0 [x, y, z, roll, pitch, yaw] (m, rad)",
        read_only=True,
    ),
    Param(
        "calibration",
        "str",
        "cell",
        "source of tray -> camera: cell (cell.T_tray_camera, published here) or external (a hand-eye "
        "calibration's own static publisher owns it; not published here)",
        read_only=True,
        choices=CALIBRATIONS,
    ),
    Param("camera_frame", "str", CAMERA_FRAME, "the camera's optical frame id", read_only=True),
    Param(
        "arm",
        "bool",
        True,
        "publish base_link -> base (static) and base_link -> tool0 from the joint states (false where "
        "the UR driver's robot_state_publisher does)",
        read_only=True,
    ),
    Param(
        "tool",
        "bool",
        True,
        "publish tool0 -> scoop_tip (cell.T_flange_tip; false where the cell's URDF has it as a fixed joint)",
        read_only=True,
    ),
    Param(
        "tool0_controller",
        "bool",
        False,
        "publish tool0 -> tool0_controller (identity: the pendant's TCP at zero offset), the wrench's "
        "frame, where no UR driver does",
        read_only=True,
    ),
    Param("joint_states_topic", "str", "/joint_states", "sensor_msgs/JointState of the UR5e", read_only=True),
    *DIAGNOSTIC_PARAMETERS,
)


class TfNode(Node):
    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        self.params = Parameters(self, PARAMETERS, validate=self._validate, apply=self._apply)
        self.diagnostics = Diagnostics(self)
        self._static_pub = self.create_publisher(TFMessage, "/tf_static", STATIC_QOS)
        self._tf_pub = self.create_publisher(TFMessage, "/tf", DYNAMIC_QOS)
        self._arm = bool(self.params["arm"])
        self._published = 0
        self.publish_static()
        if self._arm:
            topic = self.params["joint_states_topic"]
            self._joints = self.diagnostics.health.topic(self.resolve_topic_name(topic), max_age=2.0)
            self.create_subscription(JointState, topic, self._on_joints, 10)
        self.diagnostics.health.add_values(lambda: [("tf messages", str(self._published))])
        self.diagnostics.health.set_state(Level.OK, "publishing the cell's frames")

    def _static_edges(self, T_tray_camera: list[float] | None = None) -> list[FrameTransform]:
        p = self.params
        cell = replace(
            CELL, T_tray_base=tuple(p["cell.T_tray_base"]), T_flange_tip=tuple(p["cell.T_flange_tip"])
        )
        return static_transforms(
            cell,
            camera_frame=p["camera_frame"],
            T_tray_camera=T_tray_camera if T_tray_camera is not None else p["cell.T_tray_camera"],
            camera=p["calibration"] == "cell",
            arm=self._arm,
            tool=bool(p["tool"]),
            tool0_controller=bool(p["tool0_controller"]),
        )

    def publish_static(self, T_tray_camera: list[float] | None = None) -> None:
        """Publish every static edge in one TFMessage, stamped now (tf2's static broadcaster does so)."""
        edges = self._static_edges(T_tray_camera)
        self._static_pub.publish(tf_message(edges, self.get_clock().now().to_msg()))
        self.get_logger().info("on /tf_static: " + ", ".join(f"{e.parent} -> {e.child}" for e in edges))

    def _validate(self, changes: dict) -> str:
        if "cell.T_tray_camera" in changes:
            try:
                self._static_edges(changes["cell.T_tray_camera"])
            except TransformError as exc:
                return str(exc)
        return ""

    def _apply(self, changes: dict) -> None:
        if "cell.T_tray_camera" in changes:
            self.publish_static(changes["cell.T_tray_camera"])

    def _on_joints(self, msg: JointState) -> None:
        self._joints.tick()
        try:
            q = joint_vector(list(msg.name), list(msg.position))
        except FrameError as exc:
            self.diagnostics.health.error(str(exc))
            self.get_logger().warning(f"no /tf from this joint state: {exc}", throttle_duration_sec=5.0)
            return
        stamp = msg.header.stamp
        if stamp.sec == 0 and stamp.nanosec == 0:
            stamp = self.get_clock().now().to_msg()
        self._tf_pub.publish(tf_message(arm_transforms(np.asarray(q)), stamp))
        self._published += 1


def main(args: list[str] | None = None) -> None:
    run(TfNode, args=args, executor="single", startup_errors=(DescriptionError,))


if __name__ == "__main__":
    main()
