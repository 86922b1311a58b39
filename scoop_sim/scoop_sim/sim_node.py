"""``/scoop_sim``: the simulated UR5e, tray and RGB-D camera behind the hardware's topic names.

Two nodes in one process and one executor:

``/scoop_sim`` publishes
  /camera/camera/color/image_raw (rgb8), /camera/camera/aligned_depth_to_color/image_raw
  (16UC1, mm; only with ``align_depth.enable``, as realsense-ros), /camera/camera/color/camera_info, /joint_states,
  ~/ground_truth (scoop_msgs/ScoopGroundTruth, latched: published when a scoop ends, i.e. the
  bowl leaves the soil after penetrating, and again when the held volume changes later),
  /clock (rosgraph_msgs/Clock: simulated seconds since the node started, after every physics
  step; a node started with ``use_sim_time:=true`` runs on it, as with any ROS simulator),
  /force_torque_sensor_broadcaster/wrench (WrenchStamped in ``tool0_controller``: the soil's
  force and torque at the flange, as the UR driver's broadcaster publishes the arm's F/T sensor,
  minus the offset of the last zeroing)
and offers ~/reset_terrain (scoop_msgs/srv/ResetTerrain) and, as the UR driver does,
/io_and_status_controller/zero_ftsensor (std_srvs/Trigger: the current reading becomes zero).

``/controller_manager`` (ros2_control's controller manager, as the UR driver runs it) serves
~/list_controllers and ~/switch_controller (controller_manager_msgs) over the UR driver's
controllers (scoop_sim.controller_manager): at start ``scaled_joint_trajectory_controller`` holds
the joints, the broadcasters and ``io_and_status_controller`` are active and
``cartesian_compliance_controller`` is loaded **inactive**, as the real cell leaves it. /joint_states,
the wrench and zero_ftsensor work while their controller (joint_state_broadcaster,
force_torque_sensor_broadcaster, io_and_status_controller) is active.

``/cartesian_compliance_controller`` (the FZI controller's interface) subscribes
~/target_frame (PoseStamped of scoop_tip in base_link) and follows it only while active (an
inactive controller ignores targets, as FZI's does); on activation its target becomes the tool's
current pose, so the arm does not jump, and on deactivation the arm holds where it is (the
trajectory controller holding the joints). It publishes ~/current_pose only while active and
``solver.publish_state_feedback`` is true (FZI publishes state in its update loop; FZI's default
is false, this node's true, as scoop_bringup's shipped controller YAML sets it), and owns the
run-time parameters stiffness.trans_x|y|z (N/m) and stiffness.rot_x|y|z (Nm/rad). (The FZI
controller publishes no wrench; the sensor's is the broadcaster's.) Like FZI's it subscribes the
sensor's wrench as ~/ft_sensor_wrench, remapped here (``FT_REMAP``) to the broadcaster's topic as
the real cell's spawner is told to: FZI's force term needs it, and without it the real arm follows
its targets stiffly. The simulated arm's compliance is physical (impedance in the physics loop)
and needs no wrench, so here a missing stream changes no motion: the controller warns when it is
switched on without one and its /diagnostics status names the stream's age.

Physics runs at the scene's fixed step, `real_time_factor` times wall time, or slower where the
machine cannot keep up (then /clock falls behind wall time). Bad input (NaN,
wrong frame, a target outside the workspace, unknown materials) is rejected with a logged
sentence; the simulation keeps running.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable

import numpy as np
import yaml
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rclpy.context import Context
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import Header
from std_srvs.srv import Trigger

from controller_manager_msgs.srv import ListControllers, SwitchController
from scoop_description import CELL
from scoop_description.transforms import matrix_from_pose
from scoop_msgs.msg import ScoopGroundTruth
from scoop_msgs.srv import ResetTerrain
from scoop_node import Param, Parameters, run
from scoop_node.diagnostics import DIAGNOSTIC_PARAMETERS, Diagnostics
from scoop_sim import conversions as conv
from scoop_sim.controller_manager import (
    COMPLIANCE_CONTROLLER,
    FT_BROADCASTER,
    IO_AND_STATUS_CONTROLLER,
    JOINT_STATE_BROADCASTER,
    ControllerManager,
    SwitchResult,
)
from scoop_sim.errors import SimError, UnknownCompositionError, UnknownMaterialError
from scoop_sim.feedforward import TargetTwistEstimator
from scoop_sim.sim import ScoopSim
from scoop_sim.workspace import shoulder_in_tray, target_rejection

STIFFNESS_PARAMS = ("trans_x", "trans_y", "trans_z", "rot_x", "rot_y", "rot_z")
TRANS_RANGE = (0.0, 5000.0)  # N/m
ROT_RANGE = (0.0, 300.0)  # Nm/rad
LATCHED = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)


CONTROLLER_PARAMETERS = (  # the FZI cartesian_compliance_controller's names
    Param("end_effector_link", "str", "scoop_tip", "tool frame", read_only=True),
    Param("robot_base_link", "str", "base_link", "target frame", read_only=True),
    Param(
        "solver.publish_state_feedback",
        "bool",
        True,
        "publish ~/current_pose (FZI's default is false; the arm driver needs it)",
    ),
    *(
        Param(
            f"stiffness.{name}",
            "float",
            750.0 if name.startswith("trans") else 20.0,
            f"{'N/m' if name.startswith('trans') else 'Nm/rad'}, stiffness along/about base_link {name[-1]}",
            range=TRANS_RANGE if name.startswith("trans") else ROT_RANGE,
        )
        for name in STIFFNESS_PARAMS
    ),
    *DIAGNOSTIC_PARAMETERS,
)

PARAMETERS = (
    Param("seed", "int", 0, "seed of the first terrain", range=(0, 2**31 - 1), read_only=True),
    Param(
        "terrain_spec", "str", "", "YAML terrain spec of the first terrain; empty = from seed", read_only=True
    ),
    Param("width", "int", 640, "camera image width, px", range=(64, 1920), read_only=True),
    Param("height", "int", 480, "camera image height, px", range=(48, 1080), read_only=True),
    Param("real_time_factor", "float", 1.0, "simulated seconds per wall second", range=(0.05, 20.0)),
    Param("camera_rate", "float", 2.0, "Hz, colour+depth+info rate (0 = off)", range=(0.0, 30.0)),
    Param(
        "align_depth.enable",
        "bool",
        False,
        "publish the depth aligned to colour (realsense-ros's name and default: off; sim_mission.yaml "
        "turns it on as config/vendor/realsense.yaml does on the real camera)",
    ),
    Param(
        "state_rate",
        "float",
        100.0,
        "Hz of simulated time (/clock), joint_states, current_pose and wrench rate",
        range=(1.0, 500.0),
    ),
    Param("camera_frame", "str", "camera_color_optical_frame", "optical frame id", read_only=True),
    *DIAGNOSTIC_PARAMETERS,
)


# FZI's controller subscribes ~/ft_sensor_wrench; the real cell remaps it to the UR broadcaster's
WRENCH_TOPIC = "/force_torque_sensor_broadcaster/wrench"
FT_REMAP = f"/cartesian_compliance_controller/ft_sensor_wrench:={WRENCH_TOPIC}"
WRENCH_MAX_AGE_S = CELL.state_timeout  # s, a wrench stream older than this counts as missing
# s of wall time (times the real-time factor in simulated s) that a target's twist is fed forward
# without a newer target: 5 periods of the arm driver's 100 Hz stream
FEED_FORWARD_HOLD_S = 0.05


def controller_arguments(argv: list[str]) -> list[str]:
    """The process's ROS parameter arguments (files, -p) without node-name/namespace remaps, and
    the compliance controller's own remap of its wrench input (FT_REMAP)."""
    out = ["--ros-args", "-r", FT_REMAP]
    ros = False
    i = 0
    while i < len(argv):
        a = argv[i]
        if a == "--ros-args":
            ros = True
        elif a == "--":
            ros = False
        elif ros and a in ("--params-file", "-p", "--param") and i + 1 < len(argv):
            out += [a, argv[i + 1]]
            i += 1
        i += 1
    return out


class ComplianceControllerNode(Node):
    """The compliance controller's ROS interface on top of the simulator's impedance controller."""

    def __init__(
        self, sim: ScoopSim, cli_args: list[str] | None = None, context: Context | None = None
    ) -> None:
        # its own arguments: a process-wide `-r __node:=scoop_sim` must not rename this node too
        super().__init__(
            "cartesian_compliance_controller", cli_args=cli_args, use_global_arguments=False, context=context
        )
        self.sim = sim
        self.params = Parameters(self, CONTROLLER_PARAMETERS, apply=self._on_stiffness)
        self.diagnostics = Diagnostics(self)
        health = self.diagnostics.health
        # targets come only while a driver streams a scoop: shown, never a warning
        self._target_watch = health.topic(self.resolve_topic_name("~/target_frame"), required=False)
        health.add_values(
            lambda: (
                [(f"stiffness.{n}", float(self.params[f"stiffness.{n}"])) for n in STIFFNESS_PARAMS]
                + [("publish_state_feedback", bool(self.params["solver.publish_state_feedback"]))]
                + [("active", bool(self.active))]
            )
        )
        self._on_stiffness({})
        self.create_subscription(PoseStamped, "~/target_frame", self._on_target, 10)
        self.wrench_topic = self.resolve_topic_name("~/ft_sensor_wrench")
        self._wrench_watch = health.topic(self.wrench_topic, max_age=WRENCH_MAX_AGE_S)
        self.create_subscription(WrenchStamped, "~/ft_sensor_wrench", self._on_wrench, 10)
        self.pose_pub = self.create_publisher(PoseStamped, "~/current_pose", 10)
        self.T_base_tray = np.linalg.inv(sim.T_tray_base)
        self.shoulder_tray = shoulder_in_tray(sim.T_tray_base)
        # the target's twist from the stream of targets (stamps in ROS time), fed forward as
        # the FZI controller does: it damps the error rate, not the tool's absolute velocity
        self.twist_estimator = TargetTwistEstimator()
        self._twist_fed = False
        self._fed_at = 0.0  # simulated s of the last target fed forward
        self.time_scale = 1.0  # simulated s per ROS-clock s (the node's real-time factor)
        self.active = False  # loaded inactive, as the real cell's spawner (--inactive) leaves it

    def _on_wrench(self, _msg: WrenchStamped) -> None:
        self._wrench_watch.tick()

    def wrench_is_fresh(self) -> bool:
        """Whether a wrench arrived on ~/ft_sensor_wrench within WRENCH_MAX_AGE_S."""
        return self._wrench_watch.age() <= WRENCH_MAX_AGE_S

    def activate(self) -> None:
        """Switched on: start from the tool's current pose (no jump), as FZI resets its target."""
        self._hold()
        self.active = True
        self.get_logger().info("activated: following target_frame from the current pose")
        if not self.wrench_is_fresh():
            self.get_logger().warning(
                f"activated without a wrench on {self.wrench_topic}: FZI's controller would follow its "
                "targets stiffly (is force_torque_sensor_broadcaster active, and ~/ft_sensor_wrench "
                f"remapped to {WRENCH_TOPIC}?)"
            )

    def deactivate(self) -> None:
        """Switched off: ignore targets from now on; the arm holds where it is."""
        self.active = False
        self._hold()
        self.get_logger().info("deactivated: target_frame is ignored until switched on again")

    def _hold(self) -> None:
        self.twist_estimator = TargetTwistEstimator()
        self._twist_fed = False
        self.sim.set_target(self.sim.tool_pose(), np.zeros(6))

    def _on_stiffness(self, _changes: dict) -> None:
        """After set (and at start): the simulator's impedance takes the stiffness parameters."""
        trans = [float(self.params[f"stiffness.trans_{a}"]) for a in "xyz"]
        rot = [float(self.params[f"stiffness.rot_{a}"]) for a in "xyz"]
        self.sim.set_stiffness(np.array(trans), np.array(rot))

    def _reject(self, why: str) -> None:
        self.diagnostics.health.error(why)
        self.get_logger().warning(why, throttle_duration_sec=1.0)

    def _on_target(self, msg: PoseStamped) -> None:
        self._target_watch.tick()
        if not self.active:
            self.get_logger().warning(
                "ignoring target_frame: cartesian_compliance_controller is inactive (switch it on through "
                "/controller_manager/switch_controller, e.g. scoop_switch_controllers)",
                throttle_duration_sec=5.0,
            )
            return
        frame = msg.header.frame_id.lstrip("/")
        if frame != "base_link":
            self._reject(
                f"rejected target_frame in frame {msg.header.frame_id!r}: targets must be in 'base_link'"
            )
            return
        try:
            T_base_tool = conv.matrix_from_pose_msg(msg.pose)
        except ValueError as e:
            self._reject(f"rejected target_frame: {e}")
            return
        T_tray_tool = self.sim.T_tray_base @ T_base_tool
        why = target_rejection(T_tray_tool, self.shoulder_tray)
        if why is not None:
            self._reject(
                f"rejected target_frame at {np.round(T_base_tool[:3, 3], 3).tolist()} m in base_link: {why}"
            )
            return
        now = self._now()
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        twist = self.twist_estimator.update(stamp if stamp > 0.0 else now, T_tray_tool, received=now)
        self._twist_fed = True
        self._fed_at = self.sim.time
        self.sim.set_target(T_tray_tool, twist / self.time_scale)

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def expire_feedforward(self) -> None:
        """Zero the target's feed-forward twist once the target stream has stopped, or once the
        physics has run FEED_FORWARD_HOLD_S (times the real-time factor) past the last target."""
        stale = self.sim.time - self._fed_at >= self._hold_s() - 1e-9
        if self._twist_fed and (stale or not np.any(self.twist_estimator.twist(self._now()))):
            self.sim.controller.target_twist = np.zeros(6)
            self._twist_fed = False

    def feedforward_steps(self) -> int | None:
        """Physics steps (>= 1) until the fed-forward twist goes stale (None: none is fed). A
        burst of steps (a loaded machine) takes no new target: stepped on with the last
        target's twist, the arm would coast past that frozen target at the stream's speed (CI:
        0.13-0.15 m beyond it, a free-space TRACKING_ERROR)."""
        if not self._twist_fed:
            return None
        return max(1, math.ceil((self._fed_at + self._hold_s() - self.sim.time) / self.sim.dt - 1e-6))

    def _hold_s(self) -> float:
        return FEED_FORWARD_HOLD_S * max(1.0, self.time_scale)

    def publish_state(self, header_base: Header) -> None:
        """Publish the tool pose on ~/current_pose while active and solver.publish_state_feedback is true."""
        if (
            not self.active or not self.params["solver.publish_state_feedback"]
        ):  # read every cycle, as FZI does
            return
        T_tray_tool = self.sim.tool_pose()
        self.pose_pub.publish(conv.pose_stamped(self.T_base_tray @ T_tray_tool, header_base))


class ControllerManagerNode(Node):
    """``/controller_manager``: list_controllers and switch_controller over the manager's state."""

    def __init__(
        self,
        manager: ControllerManager,
        on_switch: Callable[[SwitchResult], None],
        context: Context | None = None,
    ) -> None:
        super().__init__("controller_manager", use_global_arguments=False, context=context)
        self.manager = manager
        self.on_switch = on_switch
        self.create_service(SwitchController, "~/switch_controller", self._on_switch)
        self.create_service(ListControllers, "~/list_controllers", self._on_list)

    def _on_switch(
        self, req: SwitchController.Request, res: SwitchController.Response
    ) -> SwitchController.Response:
        result = self.manager.switch(**conv.switch_arguments(req))
        res.ok, res.message = result.ok, result.message
        if result.ok:
            self.on_switch(result)
            self.get_logger().info(result.message.replace("\n", "; "))
        else:
            self.get_logger().warning(f"switch_controller refused: {result.message}")
        return res

    def _on_list(
        self, _req: ListControllers.Request, res: ListControllers.Response
    ) -> ListControllers.Response:
        res.controller = conv.controller_states(self.manager.controllers())
        return res


class SimNode(Node):
    """Steps the simulator in (scaled) real time and publishes the hardware's topics."""

    def __init__(self, context: Context | None = None) -> None:
        super().__init__("scoop_sim", context=context)
        self.params = Parameters(self, PARAMETERS, apply=self._on_set)
        self.diagnostics = Diagnostics(self)
        g = self.get_parameter
        self.sim = ScoopSim(
            width=g("width").value, height=g("height").value, seed=g("seed").value, branch_guard=True
        )
        if g("terrain_spec").value:
            try:
                self.sim.reset(g("seed").value, self._parse_spec(g("terrain_spec").value))
            except SimError as e:
                self.get_logger().error(f"terrain_spec rejected, using a terrain from the seed: {e}")
        self.controller = ComplianceControllerNode(self.sim, controller_arguments(sys.argv), context=context)
        self.manager = ControllerManager.ur_cell()
        self.controller_manager = ControllerManagerNode(self.manager, self._on_switch, context=context)
        self.rgb_pub = self.create_publisher(Image, "/camera/camera/color/image_raw", 2)
        self.depth_pub = self.create_publisher(Image, "/camera/camera/aligned_depth_to_color/image_raw", 2)
        self.info_pub = self.create_publisher(CameraInfo, "/camera/camera/color/camera_info", 2)
        self.joint_pub = self.create_publisher(JointState, "/joint_states", 10)
        self.wrench_pub = self.create_publisher(WrenchStamped, WRENCH_TOPIC, 10)
        self._ft_bias = np.zeros(6)  # the reading at the last zeroing (force N, torque Nm)
        self.T_tip_flange = np.linalg.inv(matrix_from_pose(CELL.T_flange_tip))
        self.create_service(Trigger, "/io_and_status_controller/zero_ftsensor", self._on_zero_ft)
        self.truth_pub = self.create_publisher(ScoopGroundTruth, "~/ground_truth", LATCHED)
        self.clock_pub = self.create_publisher(Clock, "/clock", 10)
        self._clock_steps = 0  # physics steps since start (terrain resets do not rewind /clock)
        self.create_service(
            ResetTerrain, "~/reset_terrain", self.diagnostics.timed("~/reset_terrain", self._on_reset)
        )
        self._n_events = 0
        self._published_volume = None
        self._wall0 = time.monotonic()
        self._sim0 = self.sim.time
        self._last_cam = -1e9
        self._next_state_s = 0.0  # simulated time (s, of /clock) at which the state goes out next
        self._frames_published = 0
        self._real_time = (time.monotonic(), self.sim.time)  # (wall, sim) at the last report
        self.diagnostics.health.add_values(self._diagnostic_values)
        self.create_timer(0.005, self._tick)
        self.get_logger().info(
            f"simulating terrain {self.sim.info.terrain_id} ({self.sim.dt * 1000:.0f} ms physics step)"
        )

    def _diagnostic_values(self) -> list[tuple[str, object]]:
        """Live values of /diagnostics: terrain, simulated time, real-time factor reached."""
        wall, sim_t = time.monotonic(), self.sim.time
        wall0, sim0 = self._real_time
        self._real_time = (wall, sim_t)
        reached = (sim_t - sim0) / (wall - wall0) if wall > wall0 else float("nan")
        return [
            ("terrain", self.sim.info.terrain_id),
            ("simulated time (s)", float(self._clock_steps * self.sim.dt)),
            ("real-time factor set", float(self.get_parameter("real_time_factor").value)),
            ("real-time factor reached", float(reached)),
            ("camera frames published", self._frames_published),
        ]

    @staticmethod
    def _parse_spec(text: str) -> dict:
        try:
            spec = yaml.safe_load(text)
        except yaml.YAMLError as e:
            raise SimError(f"the terrain spec is not valid YAML: {e}") from None
        if not isinstance(spec, dict):
            raise SimError("the terrain spec must be a YAML mapping with 'composition' and 'materials'")
        return spec

    def _on_set(self, changes: dict) -> None:
        """After set: a new real-time factor counts from now."""
        if "real_time_factor" in changes:
            self._wall0 = time.monotonic()
            self._sim0 = self.sim.time

    def _on_reset(self, req: ResetTerrain.Request, res: ResetTerrain.Response) -> ResetTerrain.Response:
        try:
            spec = self._parse_spec(req.spec_yaml) if req.spec_yaml.strip() else None
            info = self.sim.reset(int(req.seed), spec, keep_arm=True)
        except UnknownMaterialError as e:
            res.error_code, res.error_msg = res.UNKNOWN_MATERIAL, str(e)
        except UnknownCompositionError as e:
            res.error_code, res.error_msg = res.UNKNOWN_COMPOSITION, str(e)
        except SimError as e:
            res.error_code, res.error_msg = res.INVALID_SPEC, str(e)
        except Exception as e:
            res.error_code, res.error_msg = res.INVALID_SPEC, f"the terrain spec could not be used: {e}"
        else:
            res.error_code = res.SUCCESS
            res.terrain_id, res.composition, res.materials = (
                info.terrain_id,
                info.composition,
                list(info.materials),
            )
            self._n_events = len(self.sim.soil.events)
            self._published_volume = None
            self._last_cam = -1e9
            self.get_logger().info(f"new terrain {info.terrain_id}")
            return res
        self.get_logger().warning(f"reset_terrain rejected: {res.error_msg}")
        return res

    def _flange_wrench(self) -> tuple[np.ndarray, np.ndarray]:
        """The soil's force (N) and torque (Nm) on the tool at the flange, in the flange frame (3,) each."""
        T_tray_flange = self.sim.tool_pose() @ self.T_tip_flange
        R = T_tray_flange[:3, :3]
        f_tray = self.sim.soil_force
        torque = np.cross(self.sim.soil_point - T_tray_flange[:3, 3], f_tray)
        return R.T @ f_tray, R.T @ torque

    def _on_switch(self, result: SwitchResult) -> None:
        """After a switch: the compliance controller starts or stops (deactivations first)."""
        if COMPLIANCE_CONTROLLER in result.deactivated:
            self.controller.deactivate()
        if COMPLIANCE_CONTROLLER in result.activated:
            self.controller.activate()

    def _on_zero_ft(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        if not self.manager.is_active(IO_AND_STATUS_CONTROLLER):
            response.success = False
            response.message = f"{IO_AND_STATUS_CONTROLLER} is not active: the F/T sensor cannot be zeroed"
            return response
        force, torque = self._flange_wrench()
        self._ft_bias = np.concatenate([force, torque])
        response.success = True
        response.message = f"F/T sensor zeroed (offset {np.linalg.norm(force):.2f} N)"
        return response

    def _header(self, frame: str) -> Header:
        return Header(stamp=self.get_clock().now().to_msg(), frame_id=frame)

    def _publish_state(self) -> None:
        """/joint_states, the controller's current_pose and the wrench, each while its controller is active."""
        if self.manager.is_active(JOINT_STATE_BROADCASTER):
            self.joint_pub.publish(
                conv.joint_state(
                    self.sim.joint_names,
                    self.sim.joint_positions(),
                    self.sim.joint_velocities(),
                    self.sim.data.qfrc_applied[:6],
                    self._header("base_link"),
                )
            )
        self.controller.publish_state(self._header("base_link"))
        if self.manager.is_active(FT_BROADCASTER):
            force, torque = self._flange_wrench()
            self.wrench_pub.publish(
                conv.wrench_stamped(
                    force - self._ft_bias[:3],
                    torque - self._ft_bias[3:],
                    self._header("tool0_controller"),
                )
            )

    def _tick(self) -> None:
        if not self.context.ok():
            return
        rtf = float(self.get_parameter("real_time_factor").value)
        target = self._sim0 + (time.monotonic() - self._wall0) * rtf
        steps = int((target - self.sim.time) / self.sim.dt)
        if steps > 100:  # fell behind (e.g. rendering): do not try to catch up more than 0.4 s
            # drop the backlog beyond 100 steps (subtract it: adding it doubled the gap every
            # tick until the target overflowed to inf and int() raised OverflowError)
            self._sim0 -= (steps - 100) * self.sim.dt
            steps = 100
        self.controller.time_scale = rtf
        self.controller.expire_feedforward()
        # The state goes out every 1/state_rate simulated seconds, as a simulator's ros2_control
        # loop publishes it: a tick that steps in a burst (a loaded machine, a render) publishes
        # the states of every period it stepped through, so their rate in /clock time does not
        # fall with the machine's load (it fell to 2 Hz of /clock in CI when counted per tick).
        period_s, dt = 1.0 / float(self.get_parameter("state_rate").value), self.sim.dt
        stepped = steps > 0
        while steps > 0:
            n = min(steps, max(1, math.ceil((self._next_state_s - self._clock_steps * dt) / dt - 1e-6)))
            n = min(n, self.controller.feedforward_steps() or n)
            try:
                self.sim.step(n)
            except Exception as e:
                why = f"physics step failed ({type(e).__name__}: {e}); the arm holds its last valid pose"
                self.diagnostics.health.error(why)
                self.get_logger().error(why, throttle_duration_sec=1.0)
                self.sim.recover()
            steps -= n
            self._clock_steps += n
            self.controller.expire_feedforward()
            t = self._clock_steps * dt
            if t >= self._next_state_s - 1e-6 * dt:
                self._next_state_s = max(self._next_state_s + period_s, t)
                self._publish_state()
        if stepped:
            ns = round(self._clock_steps * self.sim.dt * 1e9)
            self.clock_pub.publish(Clock(clock=Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)))
        now = time.monotonic()
        self._publish_truth()
        rate = float(self.get_parameter("camera_rate").value)
        if rate > 0 and now - self._last_cam >= 1.0 / rate:
            self._last_cam = now
            header = self._header(self.get_parameter("camera_frame").value)
            if self.rgb_pub.get_subscription_count() + self.depth_pub.get_subscription_count() > 0:
                rgb, depth = self.sim.render()
                self.rgb_pub.publish(conv.rgb_to_image(rgb, header))
                if self.get_parameter("align_depth.enable").value:
                    self.depth_pub.publish(conv.depth_to_image_mm(depth, header))
                self._frames_published += 1
            self.info_pub.publish(
                conv.camera_info(self.sim.intrinsics, self.sim.width, self.sim.height, header)
            )

    def _publish_truth(self) -> None:
        events = self.sim.soil.events
        new = len(events) > self._n_events
        held = float(self.sim.soil.state.content.sum())
        if self.sim.soil.state.in_scoop or not events:
            return
        changed = self._published_volume is not None and abs(held - self._published_volume) > 1e-6
        if new or changed:
            self._n_events = len(events)
            e = events[-1]
            msg = conv.ground_truth(
                self.sim.info.terrain_id,
                self.sim.soil.state.content,
                e.reached_depth,
                e.peak_force,
                self._header("tray"),
            )
            self.truth_pub.publish(msg)
            self._published_volume = held
            if new:
                self.get_logger().info(
                    f"scoop ended: {held * 1e6:.1f} cm^3, reached {e.reached_depth * 1000:.0f} mm"
                )


def main(args: list[str] | None = None) -> None:
    # one single-threaded executor for /scoop_sim, its compliance-controller and controller-manager nodes
    run(
        SimNode,
        args=args,
        executor="single",
        companions=lambda node: [node.controller, node.controller_manager],
    )


if __name__ == "__main__":
    main()
