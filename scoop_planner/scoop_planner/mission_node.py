"""Node /scoop_mission: the CollectSample action server, the mission stacks' entry point.

Serves ``~/collect_sample`` (scoop_msgs/action/CollectSample) and publishes every outcome on
``/scoop/outcomes`` (scoop_msgs/msg/ScoopOutcome, with the attempt's stage times).

What the planner believes, at each decision (latched: reliable, transient local, depth 1;
``view.*`` parameters switch them off):
- ``~/posterior/{ucb,mean,std}`` (sensor_msgs/Image rgb8, frame ``tray``) and
  ``~/posterior/{ucb,mean,std}/raw`` (32FC1, m^3): per grid (x, y) cell, the best action's
  acquisition and its mean and std; row 0 = largest y, column 0 = smallest x (seen from above);
- ``~/decision_markers`` (visualization_msgs/MarkerArray, frame ``tray``): the chosen action,
  the top-k candidates and every earlier attempt coloured by its measured volume;
- ``~/planned_trajectory`` (trajectory_msgs/JointTrajectory) and ``~/planned_path``
  (nav_msgs/Path), frame ``base_link``: the planned scoop the arm driver is sent.

One mission at a time (a second goal is rejected while one runs). Each outcome is appended to
the mission's MCAP record (``<record_dir>/<mission_id>.mcap``, fsync'd) before it is published
and before the next decision, with the attempt's views (scoop_planner.mission_recorder; the
``record.*`` parameters switch them off): the observation (compressed RGB, depth, intrinsics,
camera pose), the posterior images, markers, planned trajectory and tool path above, and what
the node receives on ``topics.current_pose``, ``topics.wrench`` and ``joint_states_topic``
while the scoop executes. A goal naming a mission id that has a record resumes that mission: its attempts
and support set are rebuilt from the record (after a crash of this node, send the same goal
again).

The loop itself is scoop_planner.mission (pure); this node declares parameters, converts
messages and wires the ROS ports (scoop_planner.mission_ports).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from geometry_msgs.msg import PoseStamped, WrenchStamped
from nav_msgs.msg import Path as PathMsg
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image, JointState
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from scoop_description import CELL
from scoop_msgs.action import CollectSample
from scoop_msgs.msg import ScoopOutcome
from scoop_node import Param, Parameters, run
from scoop_node.diagnostics import DIAGNOSTIC_PARAMETERS, Diagnostics
from scoop_node.health import Level
from scoop_planner.action_grid import GridSpec, TrayBounds, deployment_grid
from scoop_planner.conversions import (
    DEPTH_ENCODINGS,
    IMAGE_FORMATS,
    POSTERIOR_LAYERS,
    attempt_from_outcome,
    attempt_to_outcome,
)
from scoop_planner.decision import POLICIES, policy_spec
from scoop_planner.errors import PlannerError
from scoop_planner.mission import (
    Attempt,
    Decision,
    Mission,
    MissionCode,
    MissionResult,
    format_stage_times,
    validate_goal,
)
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
from scoop_planner.mission_recorder import MissionRecorder, RecordOptions, StaticFrames
from tf2_msgs.msg import TFMessage

OUTCOMES_TOPIC = "/scoop/outcomes"
TRAY_FRAME = "tray"
_DEFAULT_PORTS = PortConfig()
_DEFAULT_GRID = GridSpec()


_SERVICES = ("capture", "patches", "score", "plan", "plan_first", "execute", "measure")


def _policy(name: str) -> str:
    try:
        policy_spec(name)
    except PlannerError as err:
        return str(err)
    return ""


def _not_empty(text: str) -> str:
    return "" if text.strip() else "record_dir is empty: give a directory for the mission records"


def _one_of(choices: tuple[str, ...]) -> Callable[[str], str]:
    def check(text: str) -> str:
        return "" if text in choices else f"{text!r}: use one of {', '.join(choices)}"

    return check


def _topic_name(text: str) -> str:
    return "" if text.startswith("/") and " " not in text else f"{text!r}: give an absolute topic name"


PARAMETERS = (
    Param(
        "record_dir",
        "str",
        "~/.ros/scoop_missions",
        "directory of the missions' MCAP records",
        check=_not_empty,
        constraint="not empty",
    ),
    Param(
        "calibrate_on_start",
        "bool",
        True,
        "move the empty scoop to the measuring pose and calibrate the volume measurement "
        "before a new mission's first scoop; a resumed mission's scoop is moved to the "
        "measuring pose first (its node may have died mid-scoop)",
    ),
    Param(
        "default_policy",
        "str",
        "codega-ucb",
        f"policy of goals that name none: {', '.join(POLICIES)}",
        check=_policy,
        constraint=f"a policy ({', '.join(POLICIES)}; any case)",
    ),
    Param("default_gamma", "float", 2.0, "UCB weight of goals with a negative gamma", range=(0.0, 100.0)),
    Param("max_plan_tries", "int", 100, "how far down the ranking planning may go", range=(1, 11520)),
    Param(
        "max_screen_tries",
        "int",
        2000,
        "how many distinct scoop paths one ~/plan_first request may hold (the trajectory node screens "
        "each and plans the feasible ones, best first)",
        range=(0, 11520),
    ),
    Param(
        "screen_plans",
        "bool",
        True,
        "plan with one ~/plan_first request per attempt (the trajectory node screens the ranked paths "
        "and plans the first feasible); false: one ~/plan request per path",
    ),
    Param("grid.x_count", "int", _DEFAULT_GRID.x_count, "grid x positions", range=(1, 200)),
    Param("grid.x_step", "float", _DEFAULT_GRID.x_step, "grid x spacing, m", range=(0.001, 0.5)),
    Param("grid.y_count", "int", _DEFAULT_GRID.y_count, "grid y positions", range=(1, 200)),
    Param("grid.y_step", "float", _DEFAULT_GRID.y_step, "grid y spacing, m", range=(0.001, 0.5)),
    Param("grid.center", "float[]", _DEFAULT_GRID.center, "grid centre [x, y] in the tray frame, m"),
    Param("grid.yaw_count", "int", _DEFAULT_GRID.yaw_count, "yaws 2 pi / yaw_count apart", range=(1, 72)),
    Param("grid.depths", "float[]", _DEFAULT_GRID.depths, "scoop depths, m, each in [0.03, 0.08]"),
    Param("grid.stiffnesses", "int[]", _DEFAULT_GRID.stiffnesses, "stiffnesses: 0 soft, 1 hard"),
    Param(
        "grid.tray_margin", "float", 0.02, "clearance of every sweep from the tray walls, m", range=(0.0, 0.2)
    ),
    Param("tray.size", "float[]", CELL.tray_size, "tray inner length, width, height, m (cell.yaml)"),
    Param("models.codega_ucb", "str", "", "scorer model of codega-ucb; empty = the scorer's default"),
    Param("models.greedy", "str", "", "scorer model of greedy (the non-adaptive mean); empty = default"),
    *(
        param
        for key in _SERVICES
        for param in (
            Param(
                f"services.{key}", "str", getattr(_DEFAULT_PORTS, key), f"name of the {key} service/action"
            ),
            Param(
                f"timeouts.{key}",
                "float",
                getattr(_DEFAULT_PORTS, f"{key}_timeout"),
                f"timeout of {key}, s",
                range=(0.1, 3600.0),
            ),
        )
    ),
    Param(
        "services.plan_to_measure",
        "str",
        _DEFAULT_PORTS.plan_to_measure,
        "name of the service planning the move to the measuring pose (timeout: timeouts.plan)",
    ),
    Param(
        "services.plan_to_observe",
        "str",
        _DEFAULT_PORTS.plan_to_observe,
        "name of the service planning the move to the observing pose (timeout: timeouts.plan)",
    ),
    Param(
        "patches.packed",
        "bool",
        _DEFAULT_PORTS.packed_patches,
        "ask /scoop_patches for packed patches (uint8 colour levels + float32 depth, exact, 2.3x "
        "fewer bytes) and pass them on to the scorer packed; false: float32 both ways",
    ),
    Param(
        "observe.clear_view",
        "bool",
        _DEFAULT_PORTS.clear_view,
        "before each observation move the arm to cell.q_observe, out of the camera's view "
        "(at the measuring pose it hides about a sixth of the tray)",
    ),
    Param(
        "observe.early_capture",
        "bool",
        _DEFAULT_PORTS.early_capture,
        "capture as soon as the arm, moving to cell.q_observe, has left the camera's view of the "
        "tray for good, and extract patches, score and plan during the rest of the move "
        "(false: wait for the move's end)",
    ),
    Param(
        "observe.arm_radius",
        "float",
        _DEFAULT_PORTS.arm_radius,
        "m, radius of the spheres along the arm's DH links that must leave the camera's view of the "
        "tray before an early capture (0.08 holds the simulated arm; the real UR5e's links sit up to "
        "0.14 m off those lines)",
        range=(0.0, 0.5),
    ),
    Param(
        "cell.q_observe",
        "float[]",
        list(_DEFAULT_PORTS.q_observe),
        "UR5e joints of the observing pose, rad (scoop_description/config/cell.yaml)",
        length=6,
    ),
    Param(
        "services.calibrate",
        "str",
        _DEFAULT_PORTS.calibrate,
        "name of the empty-scoop calibration service",
    ),
    Param(
        "joint_states_topic",
        "str",
        _DEFAULT_PORTS.joint_states,
        "the arm's joint states (start of the calibration move)",
    ),
    Param(
        "timeouts.wait_for_server",
        "float",
        _DEFAULT_PORTS.wait_for_server,
        "wait for a server to appear, s",
        range=(0.0, 600.0),
    ),
    Param(
        "execute.max_force",
        "float",
        0.0,
        "ExecuteScoop force limit, N; 0 = driver default",
        range=(0.0, 1000.0),
    ),
    Param(
        "execute.max_tracking_error",
        "float",
        0.0,
        "ExecuteScoop tracking limit, m; 0 = default",
        range=(0.0, 1.0),
    ),
    Param(
        "view.posterior",
        "bool",
        True,
        "publish each decision's posterior over the grid as images in the tray frame: ~/posterior/<ucb|mean|std> "
        "(rgb8, colour ramp between the map's min and max) and ~/posterior/<ucb|mean|std>/raw (32FC1, m^3)",
    ),
    Param(
        "view.markers",
        "bool",
        True,
        "publish each decision's chosen action, top-k candidates and earlier attempts as ~/decision_markers "
        "(visualization_msgs/MarkerArray, tray frame)",
    ),
    Param(
        "view.trajectory",
        "bool",
        True,
        "publish each planned scoop as ~/planned_trajectory (trajectory_msgs/JointTrajectory) and its tool "
        "path as ~/planned_path (nav_msgs/Path), base_link frame",
    ),
    Param("view.top_k", "int", 10, "candidates drawn besides the chosen action", range=(0, 200)),
    Param("view.cell_px", "int", 16, "pixels per grid cell of the rgb8 posterior images", range=(1, 128)),
    Param(
        "record.observation",
        "bool",
        True,
        "record each attempt's observation: ~/observation/rgb/compressed (CompressedImage), ~/observation/depth "
        "(Image), ~/observation/camera_info, ~/observation/camera_pose (the optical frame in the tray frame)",
    ),
    Param(
        "record.image_format",
        "str",
        "png",
        "format of the recorded RGB: png (lossless, ~0.9 MB at 640x480) or jpeg",
        check=_one_of(IMAGE_FORMATS),
        constraint="png or jpeg",
    ),
    Param("record.jpeg_quality", "int", 90, "quality of a jpeg RGB", range=(1, 100)),
    Param(
        "record.depth_encoding",
        "str",
        "32FC1",
        "encoding of the recorded depth: 32FC1 (m) or 16UC1 (mm, half the size)",
        check=_one_of(DEPTH_ENCODINGS),
        constraint="32FC1 or 16UC1",
    ),
    Param("record.posterior", "bool", True, "record each decision's posterior images (as ~/posterior/*)"),
    Param("record.markers", "bool", True, "record each decision's ~/decision_markers"),
    Param("record.trajectory", "bool", True, "record each plan's ~/planned_trajectory and ~/planned_path"),
    Param(
        "record.execution",
        "bool",
        True,
        "record what arrives on topics.current_pose, topics.wrench and joint_states_topic while the scoop executes",
    ),
    Param(
        "record.max_stream_messages",
        "int",
        50000,
        "most messages of those topics (together) recorded per attempt",
        range=(0, 10_000_000),
    ),
    Param(
        "topics.current_pose",
        "str",
        "/cartesian_compliance_controller/current_pose",
        "the executed tool pose (geometry_msgs/PoseStamped, base_link; read at start)",
        check=_topic_name,
        constraint="an absolute topic name",
    ),
    Param(
        "topics.wrench",
        "str",
        "/force_torque_sensor_broadcaster/wrench",
        "the F/T sensor's wrench (geometry_msgs/WrenchStamped; read at start)",
        check=_topic_name,
        constraint="an absolute topic name",
    ),
    *DIAGNOSTIC_PARAMETERS,
)
VIEW_GROUPS = ("posterior", "markers", "trajectory")  # view.* and record.* switches of a decision
JOINT_STATES_MAX_AGE_S = 2.0  # /joint_states older than this make /diagnostics WARN


class MissionNode(Node):
    """CollectSample server over the scoop graph."""

    def __init__(self) -> None:
        super().__init__("scoop_mission")
        self.params = Parameters(self, PARAMETERS, validate=self._check_parameters)
        self._busy = threading.Lock()
        self._active = False
        cfg = self._port_config()
        self.diagnostics = Diagnostics(self)
        self.diagnostics.health.set_state(Level.OK, "idle: waiting for a CollectSample goal")
        self.ports = RosPorts(
            self,
            cfg,
            joints_watch=self.diagnostics.health.topic(cfg.joint_states, max_age=JOINT_STATES_MAX_AGE_S),
        )
        self._publisher = self.create_publisher(
            ScoopOutcome,
            OUTCOMES_TOPIC,
            QoSProfile(
                depth=100, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
            ),
        )
        latched = QoSProfile(  # the last decision stays visible to a viewer that connects later
            depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
        )
        # decision_messages key -> publisher of ~/<key>
        self._view_pubs = {
            f"posterior/{layer}{suffix}": self.create_publisher(
                Image, f"~/posterior/{layer}{suffix}", latched
            )
            for layer in POSTERIOR_LAYERS
            for suffix in ("", "/raw")
        }
        self._view_pubs["decision_markers"] = self.create_publisher(
            MarkerArray, "~/decision_markers", latched
        )
        self._view_pubs["planned_trajectory"] = self.create_publisher(
            JointTrajectory, "~/planned_trajectory", latched
        )
        self._view_pubs["planned_path"] = self.create_publisher(PathMsg, "~/planned_path", latched)
        # The arm's state during a scoop, for the record: raw CDR bytes, kept as received.
        self._recorder: MissionRecorder | None = None
        streams = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        for param, msg_class in (
            ("topics.current_pose", PoseStamped),
            ("topics.wrench", WrenchStamped),
            ("joint_states_topic", JointState),
            ("/tf", TFMessage),  # tf_node's arm frames (a fixed name, as tf2's)
        ):
            topic = param if param.startswith("/") else str(self.get_parameter(param).value)
            self.create_subscription(
                msg_class,
                topic,
                lambda data, topic=topic, msg_class=msg_class: self._on_stream(topic, msg_class, data),
                streams,
                raw=True,
            )
        # The cell's static frames (every /tf_static publisher's latched message), for the record.
        self._static_frames = StaticFrames()
        static_qos = QoSProfile(
            depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
        )
        self.create_subscription(TFMessage, StaticFrames.TOPIC, self._static_frames.add, static_qos)
        self._server = ActionServer(
            self,
            CollectSample,
            "~/collect_sample",
            execute_callback=self.diagnostics.timed("~/collect_sample", self._execute),
            goal_callback=self._on_goal,
            cancel_callback=lambda _goal: CancelResponse.ACCEPT,
            callback_group=ReentrantCallbackGroup(),  # goal and cancel requests are served during a mission
        )
        self.get_logger().info(
            f"ready: ~/collect_sample, {len(self._grid())} actions, records in {self._record_dir()}"
        )

    # -- parameters -------------------------------------------------------------------------------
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

    def _check_parameters(self, changes: dict) -> str:
        """On set: the grid the changed grid.* / tray.* parameters give must be valid (nothing to
        apply: every parameter is read where it is used)."""
        try:
            if any(k.startswith(("grid.", "tray.")) for k in changes):
                self._grid(changes)
        except (PlannerError, TypeError, ValueError) as err:
            return str(err)
        return ""

    def _record_options(self) -> RecordOptions:
        v = self._value
        return RecordOptions(
            **{k: bool(v(f"record.{k}")) for k in ("observation", *VIEW_GROUPS, "execution")},
            image_format=str(v("record.image_format")),
            jpeg_quality=int(v("record.jpeg_quality")),
            depth_encoding=str(v("record.depth_encoding")),
            max_stream_messages=int(v("record.max_stream_messages")),
            top_k=int(v("view.top_k")),
            cell_px=int(v("view.cell_px")),
        )

    def _on_stream(self, topic: str, msg_class: type, data: bytes) -> None:
        recorder = self._recorder
        if recorder is not None:
            recorder.stream(topic, msg_class, data)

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
                    "plan_to_observe",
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
            clear_view=bool(v("observe.clear_view")),
            early_capture=bool(v("observe.early_capture")),
            arm_radius=float(v("observe.arm_radius")),
            packed_patches=bool(v("patches.packed")),
            q_observe=tuple(float(q) for q in v("cell.q_observe")),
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
        recorder = MissionRecorder(
            writer,
            goal.threshold_volume,
            self._record_options(),
            node=self.get_fully_qualified_name(),
            static_frames=self._static_frames,
        )
        self._recorder = recorder

        def record(attempt: Attempt, patch) -> None:
            msg = attempt_to_outcome(attempt, mission_id)
            recorder.record(msg, patch)  # durable first, with the attempt's views ...
            self._publisher.publish(msg)  # ... then published
            if recorder.dropped:
                log.warning(
                    f"[{mission_id}] attempt {attempt.attempt}: {recorder.dropped} arm messages not recorded "
                    "(record.max_stream_messages)"
                )
            log.info(
                f"[{mission_id}] attempt {attempt.attempt}: x={attempt.action.x:+.3f} y={attempt.action.y:+.3f} "
                f"yaw={np.degrees(attempt.action.yaw):.0f}deg d={attempt.action.depth:.3f} "
                f"{'hard' if attempt.action.stiffness else 'soft'} rank {attempt.rank}: "
                f"pred {attempt.predicted_mean * 1e6:.1f}+-{attempt.predicted_std * 1e6:.1f} cm^3, "
                f"measured {attempt.volume * 1e6:.1f} cm^3 (code {int(attempt.error_code)}) {attempt.error_msg}"
            )

        def recorded(attempt: Attempt) -> None:
            writer.note_times(attempt.attempt, {"record": attempt.timings["record"]})
            stages = format_stage_times(attempt.timings)
            self.diagnostics.health.set("last attempt", f"{attempt.attempt}: {stages}")
            log.info(f"[{mission_id}] attempt {attempt.attempt} stages: {stages}")

        def feedback(attempt: int, stage: str, last: Attempt | None, best: float) -> None:
            recorder.stage(stage)  # the arm's topics are recorded while the scoop executes
            self.diagnostics.health.set_state(
                Level.OK, f"mission {mission_id}: attempt {attempt} {stage} (best {best * 1e6:.1f} cm^3)"
            )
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

        def cancelled() -> bool:
            return goal_handle.is_cancel_requested or self.ports.shutting_down()

        self.ports.should_cancel = cancelled
        mission = Mission(
            goal,
            grid,
            self.ports,
            record,
            previous=previous,
            previous_patches=patches,
            feedback=feedback,
            should_cancel=cancelled,
            max_plan_tries=int(self.get_parameter("max_plan_tries").value),
            max_screen_tries=int(self.get_parameter("max_screen_tries").value),
            batch_planning=bool(self.get_parameter("screen_plans").value),
            calibrate=bool(self.get_parameter("calibrate_on_start").value),
            recorded=recorded,
            decided=lambda d: self._publish_decision(d, recorder),
        )
        log.info(
            f"mission {mission_id}: B = {goal.threshold_volume * 1e6:.1f} cm^3, budget {goal.max_attempts}, "
            f"policy {goal.policy}, gamma {goal.gamma}, {len(grid)} actions"
        )
        result: MissionResult | None = None
        try:
            result = mission.run()
        except Exception as err:
            if self.ports.shutting_down():  # an rcl call after a signal shut the context down
                result = MissionResult(
                    MissionCode.CANCELED, f"the mission node is shutting down ({err!r})", mission.attempts
                )
            else:
                log.error(f"mission {mission_id} stopped by an internal error: {err!r}")
                result = MissionResult(
                    MissionCode.EXECUTION_FAILED, f"internal error: {err!r}", mission.attempts
                )
        finally:
            self._recorder = None
            try:
                recorder.close(result)  # with how the mission ended
            except Exception as err:
                log.error(f"closing the record {path}: {err}")
        return self._finish(goal_handle, result, mission_id, path)

    def _publish_decision(self, d: Decision, recorder: MissionRecorder) -> None:
        """What the planner believed at this decision, on the view topics the ``view.*``
        parameters switch on, and into the attempt's record views (``record.*``); a view that
        fails is logged and reported on /diagnostics, the mission goes on."""
        try:
            t = time.perf_counter()
            live = {k: bool(self.get_parameter(f"view.{k}").value) for k in VIEW_GROUPS}
            kept = {k: getattr(recorder.options, k) for k in VIEW_GROUPS}
            built = recorder.decision_messages(d, **{k: live[k] or kept[k] for k in VIEW_GROUPS})
            for key, msg in built.items():
                group = "posterior" if key.startswith("posterior/") else "markers"
                group = "trajectory" if key.startswith("planned_") else group
                if live[group]:
                    self._view_pubs[key].publish(msg)
            recorder.decided(d, built)
            self.diagnostics.health.set("views", f"attempt {d.attempt}: {time.perf_counter() - t:.3f} s")
        except Exception as err:
            why = f"publishing the views of attempt {d.attempt} failed: {type(err).__name__}: {err}"
            self.diagnostics.health.error(why)
            self.get_logger().error(why)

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
        self.diagnostics.health.set_state(
            Level.OK, f"idle: mission {mission_id} ended {result.code.name} after {result.executed} attempts"
        )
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
    run(
        MissionNode,
        args=args,
        executor="multi",
        threads=4,
        # a running mission ends at its next wait; its record stays complete
        on_stop=lambda node: node.ports.stop.set(),
        shutdown_timeout=5.0,
    )


if __name__ == "__main__":
    main()
