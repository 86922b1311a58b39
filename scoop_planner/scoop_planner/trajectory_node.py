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
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from sensor_msgs.msg import JointState

from scoop_msgs.msg import ScoopAction
from scoop_msgs.srv import PlanScoopTrajectory
from scoop_node import Param, Parameters, run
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
_VECTORS = ("max_velocity", "max_acceleration", "max_jerk")  # per joint, 6 each


def _at_most_pi(values: list[float]) -> str:
    return "" if max(values) <= math.pi else "must be <= pi rad/s (UR5e)"


PARAMETERS = (
    *(Param(name, "float", d, desc, range=(lo, hi)) for name, (d, desc, lo, hi) in _SCALARS.items()),
    Param(
        "max_velocity",
        "float[]",
        _DEFAULTS.joint_limits.max_velocity,
        "per-joint velocity limits, rad/s (6, > 0, <= pi)",
        length=6,
        check=_at_most_pi,
        constraint="each <= pi",
    ),
    Param(
        "max_acceleration",
        "float[]",
        _DEFAULTS.joint_limits.max_acceleration,
        "per-joint acceleration limits, rad/s^2 (6, > 0)",
        length=6,
    ),
    Param(
        "max_jerk",
        "float[]",
        _DEFAULTS.joint_limits.max_jerk,
        "per-joint jerk limits, rad/s^3 (6, > 0)",
        length=6,
    ),
    Param(
        "cell.T_tray_base",
        "float[]",
        DEFAULT_POSES["T_tray_base"],
        "UR5e base_link in the tray frame [x y z roll pitch yaw]",
    ),
    Param(
        "cell.T_flange_tip",
        "float[]",
        DEFAULT_POSES["T_flange_tip"],
        "scoop_tip on the flange (tool0) [x y z roll pitch yaw]",
    ),
    Param(
        "cell.T_tray_measure",
        "float[]",
        DEFAULT_POSES["T_tray_measure"],
        "measuring pose of scoop_tip in the tray frame",
    ),
    Param("tray.size", "float[]", DEFAULT_TRAY_SIZE, "tray inner length, width, wall height, m"),
    Param("scoop.width", "float", DEFAULT_SCOOP_WIDTH, "scoop blade width, m", range=(0.005, 0.5)),
    Param(
        "joint_states_topic",
        "str",
        "/joint_states",
        "sensor_msgs/JointState topic giving the arm's current joints",
        read_only=True,
    ),
    Param(
        "joint_states_timeout",
        "float",
        2.0,
        "s a request without start_joints waits for the first /joint_states (just after start-up)",
        range=(0.0, 30.0),
    ),
)


class TrajectoryNode(Node):
    """Thin wrapper: parameters -> PlannerConfig, request -> ScoopTrajectoryPlanner.plan -> response."""

    def __init__(self) -> None:
        super().__init__("scoop_trajectory")
        self._lock = threading.Condition()
        self._latest_joints: np.ndarray | None = None
        self.params = Parameters(self, PARAMETERS, validate=self._check, apply=self._apply)
        self._planner = ScoopTrajectoryPlanner(self._config_from({}))
        self._candidate: tuple[dict, ScoopTrajectoryPlanner] | None = None  # validated, not yet applied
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

    def _check(self, changes: dict) -> str:
        """On set: the planner the changed parameters give, or why there is none."""
        try:
            planner = ScoopTrajectoryPlanner(self._config_from(changes))
        except (PlannerError, TypeError, ValueError, ArithmeticError, MemoryError) as exc:
            return f"{type(exc).__name__}: {exc}"
        self._candidate = (self.params.values(changes), planner)
        return ""

    def _apply(self, _changes: dict) -> None:
        """After set: plan with the validated planner (rebuilt if the parameters moved on since)."""
        values, candidate = self.params.values(), self._candidate
        planner = (
            candidate[1]
            if candidate and candidate[0] == values
            else ScoopTrajectoryPlanner(self._config_from({}))
        )
        with self._lock:
            self._planner = planner
            self._candidate = None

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
    run(TrajectoryNode, args=args, executor="multi", threads=None)


if __name__ == "__main__":
    main()
