"""Node /scoop_mission: the CollectSample action server, the mission stacks' entry point.

Serves ``~/collect_sample`` (scoop_msgs/action/CollectSample) and publishes every outcome on
``/scoop/outcomes`` (scoop_msgs/msg/ScoopOutcome). One mission at a time (a second goal is
rejected while one runs). Each outcome is appended to the mission's MCAP record
(``<record_dir>/<mission_id>.mcap``, fsync'd) before it is published and before the next
decision. A goal naming a mission id that has a record resumes that mission: its attempts
and support set are rebuilt from the record (after a crash of this node, send the same goal
again).

The loop itself is scoop_planner.mission (pure); this node declares parameters, converts
messages and wires the ROS ports (scoop_planner.mission_ports).
"""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from scoop_description import CELL
from scoop_model.cli_args import non_finite_parameter
from scoop_msgs.action import CollectSample
from scoop_msgs.msg import ScoopOutcome
from scoop_planner.action_grid import GridSpec, TrayBounds, deployment_grid
from scoop_planner.conversions import attempt_from_outcome, attempt_to_outcome
from scoop_planner.decision import POLICIES, policy_spec
from scoop_planner.errors import PlannerError
from scoop_planner.mission import Attempt, Mission, MissionCode, MissionResult, validate_goal
from scoop_planner.mission_ports import PortConfig, RosPorts
from scoop_planner.mission_record import (
    MissionRecordWriter,
    new_mission_id,
    parameter_changes,
    parameter_header,
    read_record,
    record_path,
    validate_mission_id,
)

OUTCOMES_TOPIC = "/scoop/outcomes"
_DEFAULT_PORTS = PortConfig()
_DEFAULT_GRID = GridSpec()


def _describe(text: str, lo: float | None = None, hi: float | None = None, integer: bool = False):
    d = ParameterDescriptor(description=text)
    if lo is not None:
        if integer:
            d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
        else:
            d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
    return d


class MissionNode(Node):
    """CollectSample server over the scoop graph."""

    def __init__(self) -> None:
        super().__init__("scoop_mission")
        self._declare_parameters()
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._busy = threading.Lock()
        self._active = False
        cfg = self._port_config()
        self.ports = RosPorts(self, cfg)
        self._publisher = self.create_publisher(
            ScoopOutcome,
            OUTCOMES_TOPIC,
            QoSProfile(
                depth=100, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
            ),
        )
        self._server = ActionServer(
            self,
            CollectSample,
            "~/collect_sample",
            execute_callback=self._execute,
            goal_callback=self._on_goal,
            cancel_callback=lambda _goal: CancelResponse.ACCEPT,
            callback_group=ReentrantCallbackGroup(),  # goal and cancel requests are served during a mission
        )
        self.get_logger().info(
            f"ready: ~/collect_sample, {len(self._grid())} actions, records in {self._record_dir()}"
        )

    # -- parameters -------------------------------------------------------------------------------
    def _declare_parameters(self) -> None:
        p = self.declare_parameter
        p("record_dir", "~/.ros/scoop_missions", _describe("directory of the missions' MCAP records"))
        p(
            "calibrate_on_start",
            True,
            _describe(
                "move the empty scoop to the measuring pose and calibrate the volume measurement "
                "before a new mission's first scoop; a resumed mission's scoop is moved to the "
                "measuring pose first (its node may have died mid-scoop)"
            ),
        )
        p("default_policy", "codega-ucb", _describe(f"policy of goals that name none: {', '.join(POLICIES)}"))
        p("default_gamma", 2.0, _describe("UCB weight of goals with a negative gamma", 0.0, 100.0))
        p(
            "max_plan_tries",
            100,
            _describe("how far down the ranking planning may go", 1, 11520, integer=True),
        )
        p(
            "max_screen_tries",
            2000,
            _describe(
                "how many distinct scoop paths one ~/plan_first request may hold (the trajectory node "
                "screens each and plans the feasible ones, best first)",
                0,
                11520,
                integer=True,
            ),
        )
        p(
            "screen_plans",
            True,
            _describe(
                "plan with one ~/plan_first request per attempt (the trajectory node screens the ranked "
                "paths and plans the first feasible); false: one ~/plan request per path"
            ),
        )
        g = _DEFAULT_GRID
        p("grid.x_count", g.x_count, _describe("grid x positions", 1, 200, integer=True))
        p("grid.x_step", g.x_step, _describe("grid x spacing, m", 0.001, 0.5))
        p("grid.y_count", g.y_count, _describe("grid y positions", 1, 200, integer=True))
        p("grid.y_step", g.y_step, _describe("grid y spacing, m", 0.001, 0.5))
        p("grid.center", list(g.center), _describe("grid centre [x, y] in the tray frame, m"))
        p("grid.yaw_count", g.yaw_count, _describe("yaws 2 pi / yaw_count apart", 1, 72, integer=True))
        p("grid.depths", list(g.depths), _describe("scoop depths, m, each in [0.03, 0.08]"))
        p("grid.stiffnesses", list(g.stiffnesses), _describe("stiffnesses: 0 soft, 1 hard"))
        p("grid.tray_margin", 0.02, _describe("clearance of every sweep from the tray walls, m", 0.0, 0.2))
        p("tray.size", list(CELL.tray_size), _describe("tray inner length, width, height, m (cell.yaml)"))
        p("models.codega_ucb", "", _describe("scorer model of codega-ucb; empty = the scorer's default"))
        p("models.greedy", "", _describe("scorer model of greedy (the non-adaptive mean); empty = default"))
        c = _DEFAULT_PORTS
        for key in (
            "capture",
            "patches",
            "score",
            "plan",
            "plan_first",
            "plan_to_measure",
            "execute",
            "measure",
        ):
            if key == "plan_to_measure":  # its answer is one plan: the plan timeout
                p(f"services.{key}", getattr(c, key), _describe(f"name of the {key} service"))
                continue
            p(f"services.{key}", getattr(c, key), _describe(f"name of the {key} service/action"))
            p(f"timeouts.{key}", getattr(c, f"{key}_timeout"), _describe(f"timeout of {key}, s", 0.1, 3600.0))
        p("services.calibrate", c.calibrate, _describe("name of the empty-scoop calibration service"))
        p(
            "joint_states_topic",
            c.joint_states,
            _describe("the arm's joint states (start of the calibration move)"),
        )
        p(
            "timeouts.wait_for_server",
            c.wait_for_server,
            _describe("wait for a server to appear, s", 0.0, 600.0),
        )
        p("execute.max_force", 0.0, _describe("ExecuteScoop force limit, N; 0 = driver default", 0.0, 1000.0))
        p(
            "execute.max_tracking_error",
            0.0,
            _describe("ExecuteScoop tracking limit, m; 0 = default", 0.0, 1.0),
        )

    def _parameter_values(self) -> dict:
        """Every parameter of this node (name -> value), as the record's header keeps them."""
        return {
            name: list(p.value)
            if isinstance(p.value, (list, tuple)) or hasattr(p.value, "tolist")
            else p.value
            for name, p in self._parameters.items()
            if name != "use_sim_time"
        }

    def _value(self, name: str, overrides: dict | None = None):
        if overrides and name in overrides:
            return overrides[name]
        return self.get_parameter(name).value

    def _grid_spec(self, o: dict | None = None) -> tuple[GridSpec, TrayBounds]:
        size = list(self._value("tray.size", o))
        spec = GridSpec(
            x_count=int(self._value("grid.x_count", o)),
            x_step=float(self._value("grid.x_step", o)),
            y_count=int(self._value("grid.y_count", o)),
            y_step=float(self._value("grid.y_step", o)),
            center=tuple(float(v) for v in self._value("grid.center", o)),
            yaw_count=int(self._value("grid.yaw_count", o)),
            depths=tuple(float(v) for v in self._value("grid.depths", o)),
            stiffnesses=tuple(int(v) for v in self._value("grid.stiffnesses", o)),
        )
        if len(size) < 2:
            raise PlannerError(f"tray.size {size}: expected [length, width, height] in m")
        return spec, TrayBounds(float(size[0]), float(size[1]), float(self._value("grid.tray_margin", o)))

    def _grid(self, overrides: dict | None = None):
        spec, bounds = self._grid_spec(overrides)
        return deployment_grid(spec, bounds)

    def _on_set_parameters(self, params) -> SetParametersResult:
        overrides = {p.name: p.value for p in params}
        if why := non_finite_parameter(overrides):
            return SetParametersResult(successful=False, reason=why)
        try:
            if any(k.startswith(("grid.", "tray.")) for k in overrides):
                self._grid(overrides)
            if "default_policy" in overrides:
                policy_spec(str(overrides["default_policy"]))
            if "record_dir" in overrides and not str(overrides["record_dir"]).strip():
                raise PlannerError("record_dir is empty: give a directory for the mission records")
        except (PlannerError, TypeError, ValueError) as err:
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def _record_dir(self) -> Path:
        return Path(str(self.get_parameter("record_dir").value)).expanduser()

    def _port_config(self) -> PortConfig:
        v = self._value
        return PortConfig(
            **{
                k: str(v(f"services.{k}"))
                for k in (
                    "capture",
                    "patches",
                    "score",
                    "plan",
                    "plan_first",
                    "plan_to_measure",
                    "execute",
                    "measure",
                )
            },
            **{
                f"{k}_timeout": float(v(f"timeouts.{k}"))
                for k in ("capture", "patches", "score", "plan", "plan_first", "execute", "measure")
            },
            calibrate=str(v("services.calibrate")),
            joint_states=str(v("joint_states_topic")),
            wait_for_server=float(v("timeouts.wait_for_server")),
            max_force=float(v("execute.max_force")),
            max_tracking_error=float(v("execute.max_tracking_error")),
        )

    # -- action -----------------------------------------------------------------------------------
    def _on_goal(self, goal) -> GoalResponse:
        with self._busy:
            if self._active:
                self.get_logger().warning("rejected a CollectSample goal: a mission is already running")
                return GoalResponse.REJECT
            self._active = True
        return GoalResponse.ACCEPT

    def _execute(self, goal_handle) -> CollectSample.Result:
        try:
            return self._run_mission(goal_handle)
        finally:
            with self._busy:
                self._active = False

    @staticmethod
    def _fail(goal_handle, code: MissionCode, message: str, mission_id: str = "") -> CollectSample.Result:
        res = CollectSample.Result(
            success=False, error_code=int(code), error_msg=message, mission_id=mission_id
        )
        goal_handle.abort()
        return res

    def _run_mission(self, goal_handle) -> CollectSample.Result:
        g = goal_handle.request
        log = self.get_logger()
        mission_id = g.mission_id.strip() or new_mission_id()
        try:
            validate_mission_id(mission_id)
            policy = g.policy.strip() or str(self.get_parameter("default_policy").value)
            gamma = g.gamma if g.gamma >= 0 else float(self.get_parameter("default_gamma").value)
            goal = validate_goal(g.threshold_volume, g.max_attempts, policy, gamma, mission_id)
            grid = self._grid()
        except PlannerError as err:
            log.warning(f"invalid goal: {err}")
            return self._fail(goal_handle, MissionCode.INVALID_GOAL, str(err), mission_id)

        path = record_path(self._record_dir(), mission_id)
        previous: list[Attempt] = []
        patches: dict[int, np.ndarray] = {}
        if path.exists():
            try:
                rec = read_record(path, mission_id)
            except PlannerError as err:
                log.error(f"mission {mission_id}: {err}")
                return self._fail(goal_handle, MissionCode.RECORD_FAILED, str(err), mission_id)
            changes = parameter_changes(rec.metadata, self._parameter_values())
            if changes:
                return self._fail(
                    goal_handle,
                    MissionCode.RECORD_FAILED,
                    f"mission {mission_id} was recorded with other parameters ({'; '.join(changes)}); "
                    "resume it with the recorded ones or give a new mission_id",
                    mission_id,
                )
            recorded_b = rec.metadata.get("threshold_volume")
            if recorded_b is not None and abs(float(recorded_b) - goal.threshold_volume) > 1e-12:
                return self._fail(
                    goal_handle,
                    MissionCode.INVALID_GOAL,
                    f"mission {mission_id} was recorded with threshold_volume {float(recorded_b):.6g} m^3; "
                    f"resume it with that threshold or give a new mission_id",
                    mission_id,
                )
            previous = [attempt_from_outcome(o) for o in rec.outcomes]
            patches = rec.patches
            log.info(
                f"resuming mission {mission_id}: {len(previous)} recorded outcomes, {len(patches)} support samples"
            )
        try:
            writer = MissionRecordWriter(
                path,
                {
                    "mission_id": mission_id,
                    "threshold_volume": repr(goal.threshold_volume),
                    "policy": goal.policy,
                    "gamma": repr(goal.gamma),
                    "max_attempts": str(goal.max_attempts),
                    **parameter_header(self._parameter_values()),
                },
            )
        except PlannerError as err:
            return self._fail(goal_handle, MissionCode.RECORD_FAILED, str(err), mission_id)

        def record(attempt: Attempt, patch) -> None:
            msg = attempt_to_outcome(attempt, mission_id)
            writer.append(msg, patch)  # durable first ...
            self._publisher.publish(msg)  # ... then published
            log.info(
                f"[{mission_id}] attempt {attempt.attempt}: x={attempt.action.x:+.3f} y={attempt.action.y:+.3f} "
                f"yaw={np.degrees(attempt.action.yaw):.0f}deg d={attempt.action.depth:.3f} "
                f"{'hard' if attempt.action.stiffness else 'soft'} rank {attempt.rank}: "
                f"pred {attempt.predicted_mean * 1e6:.1f}+-{attempt.predicted_std * 1e6:.1f} cm^3, "
                f"measured {attempt.volume * 1e6:.1f} cm^3 (code {int(attempt.error_code)}) {attempt.error_msg}"
            )

        def feedback(attempt: int, stage: str, last: Attempt | None, best: float) -> None:
            fb = CollectSample.Feedback()
            fb.attempt = int(attempt)
            fb.stage = stage
            if last is not None:
                fb.last_outcome = attempt_to_outcome(last, mission_id)
            fb.best_volume = float(best)
            goal_handle.publish_feedback(fb)

        self.ports.model = (
            str(self.get_parameter("models." + goal.policy.replace("-", "_")).value)
            if policy_spec(goal.policy).uses_model
            else ""
        )
        self.ports.should_cancel = lambda: goal_handle.is_cancel_requested or self.ports.stop.is_set()
        mission = Mission(
            goal,
            grid,
            self.ports,
            record,
            previous=previous,
            previous_patches=patches,
            feedback=feedback,
            should_cancel=lambda: goal_handle.is_cancel_requested or self.ports.stop.is_set(),
            max_plan_tries=int(self.get_parameter("max_plan_tries").value),
            max_screen_tries=int(self.get_parameter("max_screen_tries").value),
            batch_planning=bool(self.get_parameter("screen_plans").value),
            calibrate=bool(self.get_parameter("calibrate_on_start").value),
        )
        log.info(
            f"mission {mission_id}: B = {goal.threshold_volume * 1e6:.1f} cm^3, budget {goal.max_attempts}, "
            f"policy {goal.policy}, gamma {goal.gamma}, {len(grid)} actions"
        )
        try:
            result = mission.run()
        except Exception as err:
            log.error(f"mission {mission_id} stopped by an internal error: {err!r}")
            result = MissionResult(MissionCode.EXECUTION_FAILED, f"internal error: {err!r}", mission.attempts)
        finally:
            try:
                writer.close()
            except Exception as err:
                log.error(f"closing the record {path}: {err}")
        return self._finish(goal_handle, result, mission_id, path)

    def _finish(
        self, goal_handle, result: MissionResult, mission_id: str, path: Path
    ) -> CollectSample.Result:
        res = CollectSample.Result()
        res.success = result.success
        res.error_code = int(result.code)
        res.error_msg = result.message
        res.mission_id = mission_id
        res.attempts = int(result.executed)
        res.outcomes = [attempt_to_outcome(a, mission_id) for a in result.attempts]
        res.best_volume = float(result.best_volume)
        res.record_path = str(path)
        self.get_logger().info(f"mission {mission_id} ended: {result.code.name}: {result.message}")
        if result.code == MissionCode.CANCELED and goal_handle.is_cancel_requested:
            goal_handle.canceled()
        elif result.success:
            goal_handle.succeed()
        else:
            goal_handle.abort()
        return res

    def destroy_node(self) -> None:
        self._server.destroy()
        self.ports.destroy()
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    rclpy.init(args=args)
    node = MissionNode()
    executor = MultiThreadedExecutor(num_threads=4)
    executor.add_node(node)
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.2)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.ports.stop.set()  # a running mission ends at its next wait; its record stays complete
        executor.shutdown(timeout_sec=5.0)
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
