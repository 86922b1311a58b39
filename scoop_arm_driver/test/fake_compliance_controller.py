"""A stand-in for the FZI cartesian_compliance_controller, for the driver's tests (run as a process).

Node ``/cartesian_compliance_controller`` with the controller's parameter names
(``stiffness.trans_x|y|z``, ``stiffness.rot_x|y|z``), subscription ``~/target_frame``
(PoseStamped) and publication ``~/current_pose`` (PoseStamped, in ``base_link``); as the UR
driver's F/T side, ``/force_torque_sensor_broadcaster/wrench`` (WrenchStamped) and the Trigger
``/io_and_status_controller/zero_ftsensor``. ``publish_wrench`` false: no wrench at all;
``wrench_for`` > 0: the wrench stops that many seconds after the first target arrives (a
broadcaster that dies mid-scoop).

Dynamics: the tool relaxes to its equilibrium with time constant ``time_constant``. Without
contact the equilibrium is the target. Below ``contact_z`` an elastic floor of stiffness
``contact_stiffness`` pushes up with ``F = k_c (contact_z - z)``; the controller's spring
``stiffness.trans_z`` pulls toward the target, so the equilibrium is
``z = (k z_target + k_c contact_z) / (k + k_c)``: a soft setting is deflected more and
presses less than a hard one. Above ``hold_z`` the tool cannot rise (a blade the terrain
holds: it stays at hold_z whatever the target). Orientation follows the target directly.
"""

from __future__ import annotations

import time

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from std_srvs.srv import Trigger


class FakeComplianceController(Node):
    def __init__(self) -> None:
        super().__init__("cartesian_compliance_controller")
        for axis in "xyz":
            self.declare_parameter(f"stiffness.trans_{axis}", 500.0)
            self.declare_parameter(f"stiffness.rot_{axis}", 10.0)
        self.declare_parameter("contact_z", -10.0)
        self.declare_parameter("contact_stiffness", 5000.0)
        self.declare_parameter("hold_z", 10.0)
        self.declare_parameter("time_constant", 0.05)
        self.declare_parameter("rate", 200.0)
        self.declare_parameter("initial_pose", [0.25, 0.35, 0.1, 0.0, 0.0, 0.0, 1.0])
        self.declare_parameter("publish_wrench", True)
        self.declare_parameter("wrench_for", 0.0)
        self.declare_parameter("zero_fails", False)
        self.first_target: float | None = None
        self.zeroed = 0
        self.pose = np.array(self.get_parameter("initial_pose").value, dtype=float)
        self.target = self.pose.copy()
        self.force = 0.0
        self.create_subscription(PoseStamped, "~/target_frame", self._on_target, 10)
        self.pose_pub = self.create_publisher(PoseStamped, "~/current_pose", 10)
        self.wrench_pub = self.create_publisher(WrenchStamped, "/force_torque_sensor_broadcaster/wrench", 10)
        self.create_service(Trigger, "/io_and_status_controller/zero_ftsensor", self._on_zero)
        self.dt = 1.0 / float(self.get_parameter("rate").value)
        self.create_timer(self.dt, self._step)

    def _on_zero(self, _req, res):
        self.zeroed += 1
        if self.get_parameter("zero_fails").value:
            res.success, res.message = False, "the sensor did not answer"
        else:
            res.success, res.message = True, f"zeroed ({self.zeroed})"
        return res

    def _on_target(self, msg: PoseStamped) -> None:
        if self.first_target is None:
            self.first_target = time.monotonic()
        p, q = msg.pose.position, msg.pose.orientation
        self.target = np.array([p.x, p.y, p.z, q.x, q.y, q.z, q.w])

    def _step(self) -> None:
        k = float(self.get_parameter("stiffness.trans_z").value)
        kc = float(self.get_parameter("contact_stiffness").value)
        zc = float(self.get_parameter("contact_z").value)
        tau = float(self.get_parameter("time_constant").value)
        eq = self.target[:3].copy()
        if eq[2] < zc:
            eq[2] = (k * eq[2] + kc * zc) / (k + kc)
        a = min(1.0, self.dt / tau)
        self.pose[:3] += a * (eq - self.pose[:3])
        self.pose[2] = min(self.pose[2], float(self.get_parameter("hold_z").value))
        self.pose[3:] = self.target[3:]
        self.force = kc * max(0.0, zc - self.pose[2])
        now = self.get_clock().now().to_msg()
        msg = PoseStamped()
        msg.header.frame_id, msg.header.stamp = "base_link", now
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in self.pose[:3])
        o = msg.pose.orientation
        o.x, o.y, o.z, o.w = (float(v) for v in self.pose[3:])
        self.pose_pub.publish(msg)
        if not self.get_parameter("publish_wrench").value:
            return
        limit = float(self.get_parameter("wrench_for").value)
        if limit > 0 and self.first_target is not None and time.monotonic() - self.first_target > limit:
            return
        w = WrenchStamped()
        w.header.frame_id, w.header.stamp = "scoop_tip", now
        w.wrench.force.z = float(self.force)
        self.wrench_pub.publish(w)


def main() -> None:
    rclpy.init()
    node = FakeComplianceController()
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.2)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
