"""``trajectory_node``: node ``/scoop_trajectory``, service ``~/plan`` (scoop_msgs/srv/PlanScoopTrajectory).

Plans the paper's scoop for an action on the UR5e (:mod:`scoop_planner.trajectory`) and
answers the timed trajectory of scoop_tip in base_link with its joint path. The start joints
are the request's, or the latest ``/joint_states`` when the request leaves them empty.

Parameters (cell geometry as in scoop_description/config/cell.yaml; limits validated on set):
``cell.T_tray_base``, ``cell.T_flange_tip``, ``cell.T_tray_measure``, ``tray.size``,
``scoop.width``, ``max_velocity``, ``max_acceleration``, ``max_jerk`` (6 each, per joint),
``scoop_speed``, ``scoop_angular_speed``, ``transfer_speed``, ``transfer_angular_speed``,
``clearance``, ``sample_period``, ``depth_min``, ``depth_max``, ``joint_states_topic``.
"""

from __future__ import annotations

import math
import threading
import traceback

import numpy as np
import rclpy
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState

from scoop_model.cli_args import non_finite_parameter
from scoop_msgs.msg import ScoopAction
from scoop_msgs.srv import PlanScoopTrajectory
from scoop_planner.cell_geometry import DEFAULT_POSES, DEFAULT_SCOOP_WIDTH, DEFAULT_TRAY_SIZE, CellGeometry
from scoop_planner.conversions import joints_from_joint_state, trajectory_to_msg
from scoop_planner.errors import PlannerError
from scoop_planner.path_timing import JointLimits
from scoop_planner.trajectory import (
    INVALID_REQUEST,
    SUCCESS,
    PlannerConfig,
    ScoopTrajectoryPlanner,
    TrajectoryError,
)
from scoop_planner.ur5e_kinematics import JOINT_NAMES

_DEFAULTS = PlannerConfig()
_SCALARS = {  # name: (default, description, min, max)
    "scoop_speed": (_DEFAULTS.scoop_speed, "cutting-edge speed in and near the terrain, m/s", 0.001, 1.0),
    "scoop_angular_speed": (
        _DEFAULTS.scoop_angular_speed,
        "scoop rotation speed while scooping, rad/s",
        0.01,
        3.0,
    ),
    "transfer_speed": (_DEFAULTS.transfer_speed, "Cartesian speed above the terrain, m/s", 0.001, 1.0),
    "transfer_angular_speed": (
        _DEFAULTS.transfer_angular_speed,
        "rotation speed above the terrain, rad/s",
        0.01,
        3.0,
    ),
    "clearance": (_DEFAULTS.clearance, "height above the tray walls for transfers, m", 0.0, 0.5),
    "sample_period": (_DEFAULTS.sample_period, "time between trajectory samples, s", 0.001, 0.1),
    "depth_min": (_DEFAULTS.depth_range[0], "smallest accepted scoop depth, m", 0.001, 0.2),
    "depth_max": (_DEFAULTS.depth_range[1], "largest accepted scoop depth, m", 0.001, 0.2),
}
_VECTORS = {  # name: (default (6,), description)
    "max_velocity": (_DEFAULTS.joint_limits.max_velocity, "per-joint velocity limits, rad/s (6, > 0, <= pi)"),
    "max_acceleration": (
        _DEFAULTS.joint_limits.max_acceleration,
        "per-joint acceleration limits, rad/s^2 (6, > 0)",
    ),
    "max_jerk": (_DEFAULTS.joint_limits.max_jerk, "per-joint jerk limits, rad/s^3 (6, > 0)"),
}
_CELL = {  # name: (default, description)
    "cell.T_tray_base": (
        DEFAULT_POSES["T_tray_base"],
        "UR5e base_link in the tray frame [x y z roll pitch yaw]",
    ),
    "cell.T_flange_tip": (
        DEFAULT_POSES["T_flange_tip"],
        "scoop_tip on the flange (tool0) [x y z roll pitch yaw]",
    ),
    "cell.T_tray_measure": (DEFAULT_POSES["T_tray_measure"], "measuring pose of scoop_tip in the tray frame"),
    "tray.size": (list(DEFAULT_TRAY_SIZE), "tray inner length, width, wall height, m"),
}


class TrajectoryNode(Node):
    """Thin wrapper: parameters -> PlannerConfig, request -> ScoopTrajectoryPlanner.plan -> response."""

    def __init__(self) -> None:
        super().__init__("scoop_trajectory")
        for name, (default, desc, lo, hi) in _SCALARS.items():
            rng = FloatingPointRange(from_value=lo, to_value=hi, step=0.0)
            self.declare_parameter(
                name, float(default), ParameterDescriptor(description=desc, floating_point_range=[rng])
            )
        for name, (default, desc) in _VECTORS.items():
            self.declare_parameter(name, [float(v) for v in default], ParameterDescriptor(description=desc))
        for name, (default, desc) in _CELL.items():
            self.declare_parameter(name, [float(v) for v in default], ParameterDescriptor(description=desc))
        self.declare_parameter(
            "scoop.width",
            DEFAULT_SCOOP_WIDTH,
            ParameterDescriptor(
                description="scoop blade width, m",
                floating_point_range=[FloatingPointRange(from_value=0.005, to_value=0.5, step=0.0)],
            ),
        )
        self.declare_parameter(
            "joint_states_topic",
            "/joint_states",
            ParameterDescriptor(
                description="sensor_msgs/JointState topic giving the arm's current joints", read_only=True
            ),
        )
        self.declare_parameter(
            "joint_states_timeout",
            2.0,
            ParameterDescriptor(
                description="s a request without start_joints waits for the first /joint_states (just after start-up)",
                floating_point_range=[FloatingPointRange(from_value=0.0, to_value=30.0, step=0.0)],
            ),
        )
        self._lock = threading.Condition()
        self._latest_joints: np.ndarray | None = None
        self._planner = ScoopTrajectoryPlanner(self._config_from({}))
        self.add_on_set_parameters_callback(self._on_set)
        self.create_subscription(
            JointState,
            self.get_parameter("joint_states_topic").value,
            self._on_joint_state,
            10,
            callback_group=MutuallyExclusiveCallbackGroup(),
        )
        self.create_service(
            PlanScoopTrajectory, "~/plan", self._on_plan, callback_group=MutuallyExclusiveCallbackGroup()
        )
        self.get_logger().info("planning scoop trajectories on ~/plan")

    # ------------------------------------------------------------------ parameters
    def _config_from(self, overrides: dict) -> PlannerConfig:
        def get(name: str):
            return overrides[name] if name in overrides else self.get_parameter(name).value

        cell = CellGeometry.from_pose_vectors(
            list(get("cell.T_tray_base")),
            list(get("cell.T_flange_tip")),
            list(get("cell.T_tray_measure")),
            list(get("tray.size")),
            float(get("scoop.width")),
        )
        limits = {}
        for name in _VECTORS:
            v = np.asarray(get(name), dtype=float)
            if v.shape != (6,):
                raise PlannerError(f"{name} must have 6 values (one per joint), got {v.size}")
            limits[name] = v
        return PlannerConfig(
            cell=cell,
            joint_limits=JointLimits(limits["max_velocity"], limits["max_acceleration"], limits["max_jerk"]),
            scoop_speed=float(get("scoop_speed")),
            scoop_angular_speed=float(get("scoop_angular_speed")),
            transfer_speed=float(get("transfer_speed")),
            transfer_angular_speed=float(get("transfer_angular_speed")),
            clearance=float(get("clearance")),
            sample_period=float(get("sample_period")),
            depth_range=(float(get("depth_min")), float(get("depth_max"))),
        )

    def _on_set(self, params) -> SetParametersResult:
        overrides = {p.name: p.value for p in params}
        if why := non_finite_parameter(overrides):
            return SetParametersResult(successful=False, reason=why)
        if "max_velocity" in overrides and any(v > math.pi for v in overrides["max_velocity"]):
            return SetParametersResult(successful=False, reason="max_velocity must be <= pi rad/s (UR5e)")
        try:
            planner = ScoopTrajectoryPlanner(self._config_from(overrides))
        except (PlannerError, TypeError, ValueError, ArithmeticError, MemoryError) as exc:
            return SetParametersResult(successful=False, reason=f"{type(exc).__name__}: {exc}")
        with self._lock:
            self._planner = planner
        return SetParametersResult(successful=True)

    # ------------------------------------------------------------------ callbacks
    def _on_joint_state(self, msg: JointState) -> None:
        q = joints_from_joint_state(list(msg.name), list(msg.position), JOINT_NAMES)
        if q is not None:
            with self._lock:
                self._latest_joints = q
                self._lock.notify_all()

    def _on_plan(self, request: PlanScoopTrajectory.Request, response: PlanScoopTrajectory.Response):
        a = request.action
        wait_s = (
            float(self.get_parameter("joint_states_timeout").value) if len(request.start_joints) == 0 else 0.0
        )
        with self._lock:
            self._lock.wait_for(lambda: self._latest_joints is not None, timeout=wait_s)
            planner, latest = self._planner, self._latest_joints
        if a.stiffness not in (ScoopAction.STIFFNESS_SOFT, ScoopAction.STIFFNESS_HARD):
            response.error_code = INVALID_REQUEST
            response.error_msg = (
                f"stiffness must be STIFFNESS_SOFT ({ScoopAction.STIFFNESS_SOFT}) or "
                f"STIFFNESS_HARD ({ScoopAction.STIFFNESS_HARD}), got {a.stiffness}"
            )
            return response
        if len(request.start_joints) == 0:
            if latest is None:
                response.error_code = INVALID_REQUEST
                response.error_msg = (
                    "start_joints is empty and no /joint_states with the joints "
                    f"{list(JOINT_NAMES)} has been received (waited {wait_s:.1f} s)"
                )
                return response
            start = latest
        else:
            start = np.asarray(request.start_joints, dtype=float)
        try:
            traj = planner.plan(a.x, a.y, a.yaw, a.depth, request.surface_z, start)
        except TrajectoryError as exc:
            response.error_code = exc.code
            response.error_msg = str(exc)
            self.get_logger().info(f"plan failed ({exc.code}): {exc}")
            return response
        except Exception as exc:  # a planner bug must not take the node down
            self.get_logger().error(f"planner raised {type(exc).__name__}: {exc}\n{traceback.format_exc()}")
            response.error_code = INVALID_REQUEST
            response.error_msg = f"the planner failed on this request ({type(exc).__name__}: {exc})"
            return response
        response.trajectory = trajectory_to_msg(traj)
        response.trajectory.header.stamp = self.get_clock().now().to_msg()
        response.error_code = SUCCESS
        response.error_msg = ""
        return response


def main(args: list[str] | None = None) -> None:
    rclpy.init(args=args)
    node = TrajectoryNode()
    executor = MultiThreadedExecutor()
    executor.add_node(node)
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.2)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
