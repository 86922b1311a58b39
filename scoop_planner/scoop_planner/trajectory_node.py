"""``trajectory_node``: node ``/scoop_trajectory``, the graph's one planner.

Services:
- ``~/plan`` (scoop_msgs/srv/PlanScoopTrajectory): the paper's scoop for one action on the
  UR5e (:mod:`scoop_planner.trajectory`): the timed trajectory of scoop_tip in base_link with
  its joint path;
- ``~/plan_first`` (PlanFirstFeasible): the first feasible of a ranked list of actions, each
  screened quickly and then planned in full (the mission's planning step, one round trip);
- ``~/plan_to_measure`` (PlanToMeasure): the slow free move to the measuring pose from wherever
  the arm is (after an abort, a restart, at calibration);
- ``~/plan_to_observe`` (PlanToMeasure): the same move to the observing joints ``cell.q_observe``
  (the arm out of the camera's view), before each observation.
The start joints are the request's, or the latest ``/joint_states`` when the request leaves
them empty. All of them use the node's one planner configuration.

Parameters (cell geometry as in scoop_description/config/cell.yaml; limits validated on set):
``cell.T_tray_base``, ``cell.T_flange_tip``, ``cell.T_tray_measure``, ``cell.q_observe``, ``tray.size``,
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

from scoop_description import CELL
from scoop_msgs.msg import ScoopAction
from scoop_msgs.srv import PlanFirstFeasible, PlanScoopTrajectory, PlanToMeasure
from scoop_node import Param, Parameters, run
from scoop_node.diagnostics import DIAGNOSTIC_PARAMETERS, Diagnostics
from scoop_planner.cell_geometry import DEFAULT_POSES, DEFAULT_SCOOP_WIDTH, DEFAULT_TRAY_SIZE, CellGeometry
from scoop_planner.conversions import joints_from_joint_state, trajectory_to_msg
from scoop_planner.errors import PlannerError
from scoop_planner.measure_move import plan_to_measure, plan_to_observe
from scoop_planner.path_timing import JointLimits
from scoop_planner.trajectory import (
    CODE_NAMES,
    INVALID_REQUEST,
    SUCCESS,
    PlannerConfig,
    ScoopTrajectoryPlanner,
    TrajectoryError,
)
from scoop_planner.ur5e_kinematics import JOINT_NAMES

_DEFAULTS = PlannerConfig()
_STIFFNESS = (ScoopAction.STIFFNESS_SOFT, ScoopAction.STIFFNESS_HARD)
_STIFFNESS_MSG = (
    f"stiffness must be STIFFNESS_SOFT ({ScoopAction.STIFFNESS_SOFT}) or "
    f"STIFFNESS_HARD ({ScoopAction.STIFFNESS_HARD}), got {{}}"
)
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
    Param(
        "cell.q_observe",
        "float[]",
        list(CELL.q_observe),
        "UR5e joints of the observing pose (arm out of the camera's view), rad",
        length=6,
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
    *DIAGNOSTIC_PARAMETERS,
)
JOINT_STATES_MAX_AGE_S = 2.0  # /joint_states older than this make /diagnostics WARN


class TrajectoryNode(Node):
    """Thin wrapper: parameters -> PlannerConfig, request -> ScoopTrajectoryPlanner.plan -> response."""

    def __init__(self) -> None:
        super().__init__("scoop_trajectory")
        self._lock = threading.Condition()
        self._stopping = threading.Event()  # set on shutdown: a search in progress ends early
        self._latest_joints: np.ndarray | None = None
        self.params = Parameters(self, PARAMETERS, validate=self._check, apply=self._apply)
        self._planner = ScoopTrajectoryPlanner(self._config_from({}))
        self._candidate: tuple[dict, ScoopTrajectoryPlanner] | None = None  # validated, not yet applied
        self.diagnostics = Diagnostics(self)
        timed = self.diagnostics.timed
        self._joints_watch = self.diagnostics.health.topic(
            self.get_parameter("joint_states_topic").value, max_age=JOINT_STATES_MAX_AGE_S
        )
        self.create_subscription(
            JointState,
            self.get_parameter("joint_states_topic").value,
            self._on_joint_state,
            10,
            callback_group=MutuallyExclusiveCallbackGroup(),
        )
        self.create_service(
            PlanScoopTrajectory,
            "~/plan",
            timed("~/plan", self._on_plan),
            callback_group=MutuallyExclusiveCallbackGroup(),
        )
        self.create_service(
            PlanFirstFeasible,
            "~/plan_first",
            timed("~/plan_first", self._on_plan_first),
            callback_group=MutuallyExclusiveCallbackGroup(),
        )
        self.create_service(
            PlanToMeasure,
            "~/plan_to_measure",
            timed("~/plan_to_measure", self._on_plan_to_measure),
            callback_group=MutuallyExclusiveCallbackGroup(),
        )
        self.create_service(
            PlanToMeasure,
            "~/plan_to_observe",
            self._on_plan_to_observe,
            callback_group=MutuallyExclusiveCallbackGroup(),
        )
        self.get_logger().info(
            "planning scoop trajectories on ~/plan, ~/plan_first, ~/plan_to_measure and ~/plan_to_observe"
        )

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

    def close(self) -> None:
        """End the work in progress (called once spinning ended): a ~/plan_first search stops
        before its next action and a request waiting for /joint_states gives up, so the node
        exits within one plan of SIGINT instead of after the whole ranked list."""
        self._stopping.set()
        with self._lock:
            self._lock.notify_all()

    # ------------------------------------------------------------------ callbacks
    def _on_joint_state(self, msg: JointState) -> None:
        self._joints_watch.tick()
        q = joints_from_joint_state(list(msg.name), list(msg.position), JOINT_NAMES)
        if q is not None:
            with self._lock:
                self._latest_joints = q
                self._lock.notify_all()

    def _start(self, start_joints) -> tuple[ScoopTrajectoryPlanner, np.ndarray | None, str]:
        """The planner and the start joints: the request's, or the latest /joint_states (waited
        for up to joint_states_timeout just after start-up); (planner, None, why) if there are none."""
        wait_s = float(self.get_parameter("joint_states_timeout").value) if len(start_joints) == 0 else 0.0
        with self._lock:
            self._lock.wait_for(
                lambda: self._latest_joints is not None or self._stopping.is_set(), timeout=wait_s
            )
            planner, latest = self._planner, self._latest_joints
        if len(start_joints):
            return planner, np.asarray(start_joints, dtype=float), ""
        if latest is None:
            return (
                planner,
                None,
                "start_joints is empty and no /joint_states with the joints "
                f"{list(JOINT_NAMES)} has been received (waited {wait_s:.1f} s)",
            )
        return planner, latest, ""

    def _planner_bug(self, exc: Exception, response, code: int):
        """Log a planner exception with its traceback and answer it with ``code`` and a sentence."""
        self.get_logger().error(f"planner raised {type(exc).__name__}: {exc}\n{traceback.format_exc()}")
        response.error_code = code
        response.error_msg = f"the planner failed on this request ({type(exc).__name__}: {exc})"
        return response

    def _on_plan(self, request: PlanScoopTrajectory.Request, response: PlanScoopTrajectory.Response):
        a = request.action
        if a.stiffness not in (ScoopAction.STIFFNESS_SOFT, ScoopAction.STIFFNESS_HARD):
            response.error_code = INVALID_REQUEST
            response.error_msg = _STIFFNESS_MSG.format(a.stiffness)
            return response
        planner, start, why = self._start(request.start_joints)
        if start is None:
            response.error_code, response.error_msg = INVALID_REQUEST, why
            return response
        try:
            traj = planner.plan(a.x, a.y, a.yaw, a.depth, request.surface_z, start)
        except TrajectoryError as exc:
            response.error_code = exc.code
            response.error_msg = str(exc)
            self.get_logger().info(f"plan failed ({exc.code}): {exc}")
            return response
        except Exception as exc:  # a planner bug must not take the node down
            return self._planner_bug(exc, response, INVALID_REQUEST)
        response.trajectory = trajectory_to_msg(traj)
        response.trajectory.header.stamp = self.get_clock().now().to_msg()
        response.error_code = SUCCESS
        response.error_msg = ""
        return response

    def _on_plan_first(self, request: PlanFirstFeasible.Request, response: PlanFirstFeasible.Response):
        n = len(request.actions)
        bad = [i for i, a in enumerate(request.actions) if a.stiffness not in _STIFFNESS]
        if len(request.surface_z) != n or bad:
            response.error_code = PlanFirstFeasible.Response.INVALID_REQUEST
            response.error_msg = (
                f"{n} actions but {len(request.surface_z)} surface_z values"
                if len(request.surface_z) != n
                else f"action {bad[0]}: " + _STIFFNESS_MSG.format(request.actions[bad[0]].stiffness)
            )
            return response
        planner, start, why = self._start(request.start_joints)
        if start is None:
            response.error_code, response.error_msg = PlanFirstFeasible.Response.INVALID_REQUEST, why
            return response
        ranked = [
            (a.x, a.y, a.yaw, a.depth, z) for a, z in zip(request.actions, request.surface_z, strict=True)
        ]
        try:
            found = planner.plan_first(ranked, start, int(request.max_plans), stop=self._stopping)
        except Exception as exc:  # a planner bug must not take the node down
            return self._planner_bug(exc, response, PlanFirstFeasible.Response.INVALID_REQUEST)
        response.failure_codes = found.failures
        response.planned = found.planned
        if found.stopped:
            response.error_code = PlanFirstFeasible.Response.SHUTTING_DOWN
            response.error_msg = (
                f"the trajectory node is shutting down: stopped after {len(found.failures)} of "
                f"{n} actions, none planned"
            )
            return response
        if found.trajectory is None:
            counts = {CODE_NAMES.get(c, str(c)): found.failures.count(c) for c in sorted(set(found.failures))}
            response.error_code = PlanFirstFeasible.Response.NONE_FEASIBLE
            response.error_msg = f"none of {len(found.failures)} actions tried could be planned ({counts})"
            return response
        response.index = found.index
        response.trajectory = trajectory_to_msg(found.trajectory)
        response.trajectory.header.stamp = self.get_clock().now().to_msg()
        response.error_code = PlanFirstFeasible.Response.SUCCESS
        return response

    def _on_plan_to_measure(self, request: PlanToMeasure.Request, response: PlanToMeasure.Response):
        # through the observing joints when no straight move is free (an arm left mid-move)
        q_observe = np.asarray(self.get_parameter("cell.q_observe").value, dtype=float)
        return self._free_move(
            request, response, lambda q, planner: plan_to_measure(q, planner, via=(q_observe,))
        )

    def _on_plan_to_observe(self, request: PlanToMeasure.Request, response: PlanToMeasure.Response):
        q_observe = np.asarray(self.get_parameter("cell.q_observe").value, dtype=float)
        return self._free_move(request, response, lambda q, planner: plan_to_observe(q, q_observe, planner))

    def _free_move(self, request: PlanToMeasure.Request, response: PlanToMeasure.Response, plan_move):
        planner, start, why = self._start(request.start_joints)
        if start is None or start.shape != (6,) or not np.all(np.isfinite(start)):
            response.error_code = PlanToMeasure.Response.INVALID_REQUEST
            response.error_msg = (
                why or f"start_joints {start.tolist()}: expected 6 finite joint positions (rad)"
            )
            return response
        try:
            traj = plan_move(start, planner)
        except PlannerError as exc:
            response.error_code, response.error_msg = PlanToMeasure.Response.BLOCKED, str(exc)
            return response
        except Exception as exc:  # a planner bug must not take the node down
            return self._planner_bug(exc, response, PlanToMeasure.Response.BLOCKED)
        response.trajectory = trajectory_to_msg(traj)
        response.trajectory.header.stamp = self.get_clock().now().to_msg()
        response.error_code = PlanToMeasure.Response.SUCCESS
        return response


def main(args: list[str] | None = None) -> None:
    run(TrajectoryNode, args=args, executor="multi", threads=None, on_stop=TrajectoryNode.close)


if __name__ == "__main__":
    main()
