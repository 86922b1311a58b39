"""``arm_driver_node``: node ``/scoop_arm_driver``, action ``~/execute_scoop`` (scoop_msgs/action/ExecuteScoop).

Executes a timed scoop trajectory through the FZI cartesian_compliance_controller interface
only (so the same node drives the simulator and a real UR5e):

1. sets the controller's ``stiffness.trans_x|y|z`` / ``stiffness.rot_x|y|z`` through its
   SetParameters service and reads them back: the goal's stiffness (soft 250 N/m, 6 Nm/rad;
   hard 750 N/m, 20 Nm/rad) in the contact phases PENETRATE, DRAG, CLOSE and LIFT, and
   ``transfer_stiffness`` (default hard) in the free-space phases APPROACH and TO_MEASURE,
   switched where the phase changes (the planned motion is at rest there);
2. streams ``<controller>/target_frame`` (PoseStamped, base frame) along the trajectory at
   ``stream_rate``, while watching ``<controller>/current_pose`` and the F/T sensor's
   ``wrench_topic`` (the UR driver's force_torque_sensor_broadcaster: the FZI controller
   subscribes to a wrench, it publishes none). Before a scoop that starts in free space the
   sensor is zeroed (``zero_ft_service``); without a fresh wrench the goal is refused before
   the arm moves, and a wrench that goes stale mid-scoop aborts and retracts
   (FORCE_SENSOR_UNAVAILABLE): no scoop runs with its force limit silently off. The schedule's clock (:mod:`stream_clock`) waits for
   the arm: in free space it slows between ``slowdown_error`` and ``stop_error`` of tracking
   error, and before the scoop enters the soil it holds until the arm is within
   ``settle_tolerance`` of the surface pose (at most ``settle_time``); an arm that does not
   catch up within ``stall_timeout`` ends TRACKING_ERROR. The schedule runs on the node's
   clock: wall time on the real arm, the simulator's /clock with ``use_sim_time:=true`` (a
   simulator slower than real time then does not leave the tool behind its target: in the
   soil that lag is force, and a loaded machine tripped the force limit);
3. on a force or tracking-error violation, or a cancel, retracts straight up from the
   measured pose with ``transfer_stiffness`` (a soft scoop jammed in the soil is pulled out
   with the hard stiffness) and ends FORCE_LIMIT / TRACKING_ERROR / CANCELED;
4. otherwise holds the final (measuring) pose until the arm settles (within ``settle_tolerance``
   and ``settle_angle``, at most ``settle_time``) and ends SUCCESS.

Feedback (``feedback_rate``): progress, phase, measured pose, force norm. One goal at a time.

A managed (lifecycle) node, ``rclpy.lifecycle``: it commands nothing until it is configured and
activated (``scoop_lifecycle --activate /scoop_arm_driver``, the graph's ``scoop_lifecycle``
node, or ``ros2 lifecycle set``). The transitions:

- constructed (unconfigured): parameters declared and checked (a bad value ends the process with
  code 2), ``/diagnostics`` and the ``~/execute_scoop`` server up; a goal is answered at once
  with NOT_ACTIVE and a sentence naming the state (a server that exists and says why, rather
  than one a client cannot find or a rejection without a reason);
- ``on_configure``: reads the read-only wiring (``controller``, ``base_frame``, ``wrench_topic``,
  ``zero_ft_service``), subscribes ``current_pose`` and the wrench, creates the parameter and
  zeroing clients and the ``target_frame`` lifecycle publisher (disabled); a name ROS refuses
  fails the transition (the node stays unconfigured, the reason logged);
- ``on_activate``: enables the publisher; goals run from here on;
- ``on_deactivate``: a running scoop stops its target stream and retracts (the cancel path, result
  DEACTIVATED) *before* the transition completes: the ``~/change_state`` request that
  deactivates (or shuts down) an active driver mid-scoop waits for the retraction, the node
  staying active meanwhile, so a driver that reports inactive publishes nothing; then the
  publisher is disabled;
- ``on_cleanup`` / ``on_shutdown`` / ``on_error``: destroy the subscriptions, clients and
  publisher (back to what the constructor made). On SIGINT a running scoop retracts first
  (below), then the node shuts down (finalized), as an rclcpp lifecycle node does when destroyed.

Threads: one single-threaded executor serves every callback (the controller's state topics,
the goal, cancel and result services, the parameter-service responses); none of them blocks,
so a goal is answered promptly whatever the controller's parameter service does. A goal's
execution (the blocking parameter calls, the timed stream, the retract) runs in a worker
thread of its own; the executor awaits its result. A multi-threaded executor costs several
times the CPU per message (thread-pool dispatch of every state message): on a loaded machine
the driver then fell behind its own state topics.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped, WrenchStamped
from lifecycle_msgs.msg import Transition
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy._rclpy_pybind11 import RCLError
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.lifecycle import LifecycleNode, LifecycleNodeMixin, LifecycleState, TransitionCallbackReturn
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from rclpy.task import Future
from std_srvs.srv import Trigger

from scoop_arm_driver.conversions import (
    double_parameters,
    force_from_wrench,
    pose7_from_msg,
    pose_msg,
    pose_stamped,
    schedule_from_trajectory,
    trajectory_digest,
)
from scoop_arm_driver.errors import ArmDriverError
from scoop_arm_driver.limit_monitor import LimitMonitor
from scoop_arm_driver.retract import retract_schedule
from scoop_arm_driver.stiffness import STIFFNESS_HARD, stiffness_parameters
from scoop_arm_driver.stream_clock import FREE_PHASES, StreamClock
from scoop_arm_driver.trajectory_stream import StreamSchedule
from scoop_description import CELL
from scoop_msgs.action import ExecuteScoop
from scoop_msgs.msg import ScoopTrajectory
from scoop_node import Param, Parameters, run
from scoop_node.diagnostics import DIAGNOSTIC_PARAMETERS, Diagnostics
from scoop_node.health import Level

R = ExecuteScoop.Result
PHASE_APPROACH = ScoopTrajectory.PHASE_APPROACH
MAX_SIM_STEP = 0.05  # s of schedule per stream tick on the simulator's /clock (5x real time at 100 Hz)
# On use_sim_time, the longest /clock stall (wall s) the stream waits through before a state that
# stopped with it counts as lost: a simulator starved by a loaded machine, not a dead one.
SIM_STALL_S = 30.0
# While shutting down (SIGINT), a retraction whose current_pose is this old (wall s) is given up:
# the controller has stopped (the whole graph gets the signal at once), nothing follows targets.
SHUTDOWN_STALE_S = 0.5
# The transitions that leave the active state (lifecycle_msgs/Transition ids and labels): a
# ~/change_state request for one of them while a scoop runs waits for its retraction.
LEAVE_ACTIVE = {Transition.TRANSITION_DEACTIVATE, Transition.TRANSITION_ACTIVE_SHUTDOWN}
LEAVE_ACTIVE_LABELS = {"deactivate", "shutdown"}
_FLOATS = {  # name: (default, description, min, max)
    "stream_rate": (100.0, "target_frame publication rate, Hz", 1.0, 1000.0),
    "feedback_rate": (10.0, "action feedback rate, Hz", 0.1, 100.0),
    "default_max_force": (CELL.default_max_force, "force limit when the goal gives 0, N", 1.0, 1000.0),
    "default_max_tracking_error": (0.15, "tracking-error limit when the goal gives 0, m", 0.001, 1.0),
    "controller_timeout": (3.0, "wait for the controller's pose and parameter services, s", 0.1, 60.0),
    "state_timeout": (
        CELL.state_timeout,
        "largest age of current_pose and of the wrench while streaming, s",
        0.01,
        10.0,
    ),
    "max_start_error": (0.05, "largest distance of the trajectory's first pose from the arm, m", 0.001, 1.0),
    "retract_height": (
        CELL.retract_height,
        "retract distance along up_axis after an abort or cancel, m",
        0.0,
        0.5,
    ),
    "retract_speed": (CELL.retract_speed, "peak retract speed, m/s", 0.001, 1.0),
    "settle_time": (2.0, "longest wait at the final pose for the arm to settle, s", 0.0, 30.0),
    "settle_tolerance": (0.01, "distance at which the arm counts as settled, m", 0.0001, 0.5),
    "settle_angle": (
        0.03,
        "tool rotation from the final pose at which the arm counts as settled, rad",
        0.001,
        1.0,
    ),
    "slowdown_error": (0.04, "free-space tracking error above which streaming slows, m", 0.0, 1.0),
    "stop_error": (0.08, "free-space tracking error at which streaming waits for the arm, m", 0.001, 1.0),
    "stall_timeout": (5.0, "longest wait for the arm to catch up before aborting, s", 0.1, 60.0),
}


def _not_zero(axis: list[float]) -> str:
    return "" if any(axis) else "must be 3 finite numbers, not all 0"


PARAMETERS = (
    *(Param(name, "float", d, desc, range=(lo, hi)) for name, (d, desc, lo, hi) in _FLOATS.items()),
    Param(
        "controller",
        "str",
        "/cartesian_compliance_controller",
        "the compliance controller node (topics and parameters)",
        read_only=True,
    ),
    Param("base_frame", "str", "base_link", "frame of target and current poses", read_only=True),
    Param(
        "wrench_topic",
        "str",
        "/force_torque_sensor_broadcaster/wrench",
        "geometry_msgs/WrenchStamped of the F/T sensor (the UR driver's force_torque_sensor_broadcaster); "
        "its force norm is what the force limit bounds",
        read_only=True,
    ),
    Param(
        "zero_ft_service",
        "str",
        "/io_and_status_controller/zero_ftsensor",
        "std_srvs/Trigger that zeroes the F/T sensor, called in free space before each scoop; empty = never",
        read_only=True,
    ),
    Param(
        "transfer_stiffness",
        "int",
        STIFFNESS_HARD,
        "stiffness level of the free-space phases APPROACH and TO_MEASURE: 1 hard, 0 soft, -1 the goal's own",
        range=(-1, 1),
    ),
    Param(
        "up_axis",
        "float[]",
        [0.0, 0.0, 1.0],
        "retract direction in the base frame (3, non-zero)",
        length=3,
        check=_not_zero,
        constraint="not all 0",
    ),
    *DIAGNOSTIC_PARAMETERS,
)
STATE_MAX_AGE_S = 2.0  # current_pose / wrench older than this make /diagnostics WARN (idle or not)
_PHASE_NAMES = {
    getattr(ScoopTrajectory, n): n.removeprefix("PHASE_").lower()
    for n in dir(ScoopTrajectory)
    if n.startswith("PHASE_")
}


def _quat_angle(qa: np.ndarray, qb: np.ndarray) -> float:
    """Rotation angle (rad) between two unit quaternions [x, y, z, w]."""
    d = abs(float(np.dot(qa, qb))) / max(float(np.linalg.norm(qa) * np.linalg.norm(qb)), 1e-12)
    return 2.0 * float(np.arccos(min(1.0, d)))


class _Latest:
    """Thread-safe latest message and its arrival time (monotonic, and on the node's clock)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.value: np.ndarray | None = None
        self.stamp = 0.0
        self.clock_stamp = 0.0  # the node's clock (the simulator's /clock under use_sim_time), s

    def set(self, value: np.ndarray, clock_stamp: float = 0.0) -> None:
        with self._lock:
            self.value, self.stamp, self.clock_stamp = value, time.monotonic(), clock_stamp

    def clear(self) -> None:
        with self._lock:
            self.value = None

    def get(self, max_age: float) -> np.ndarray | None:
        with self._lock:
            if self.value is None or time.monotonic() - self.stamp > max_age:
                return None
            return self.value.copy()


class _Abort(Exception):
    def __init__(self, code: int, message: str, moved: bool = False) -> None:
        super().__init__(message)
        self.code = code
        self.moved = moved  # the arm had started moving (a lost wrench mid-scoop: retract)


class ArmDriverNode(LifecycleNode):
    """Thin wrapper around the pure schedule, monitor and retract modules (a lifecycle node:
    see the module docstring for what each transition does)."""

    def __init__(self) -> None:
        Node.__init__(self, "scoop_arm_driver")
        # The lifecycle services get a reentrant group of their own: a deactivation mid-scoop
        # awaits the retraction (_on_change_state) while the single-threaded executor goes on
        # serving the poses, wrench and parameter answers the retraction needs.
        LifecycleNodeMixin.__init__(self, callback_group=ReentrantCallbackGroup())
        self.params = Parameters(self, PARAMETERS)
        self._base_frame = self.get_parameter("base_frame").value
        self._pose = _Latest()
        self._force = _Latest()
        self._wrench_topic = str(self.get_parameter("wrench_topic").value)
        self.diagnostics = Diagnostics(self)
        self._stiffness_level: int | None = None  # the level last applied to the controller
        self._goal_force_limit = float("nan")  # N, of the running (or last) scoop
        self.lifecycle_state = "unconfigured"  # the primary state, as lifecycle_msgs/State labels it
        self._configured_subs: list = []  # what on_configure created, destroyed by _release
        self._configured_clients: list = []
        self._target_pub = None
        self._set_params = self._get_params = self._zero_ft = None
        self._pose_watch = self._wrench_watch = None
        self._busy = threading.Lock()
        self._running: Future | None = None  # the running (or last) scoop's result
        self.stopping = threading.Event()  # SIGINT: a running scoop stops and retracts, then the node exits
        self._leaving = threading.Event()  # a deactivation or shutdown: a running scoop stops and retracts
        self._set_health()
        self.diagnostics.health.add_values(self._diagnostic_values)
        self._server = ActionServer(
            self,
            ExecuteScoop,
            "~/execute_scoop",
            execute_callback=self.diagnostics.timed("~/execute_scoop", self._execute),
            goal_callback=self._on_goal,
            cancel_callback=lambda _h: CancelResponse.ACCEPT,
        )
        # rclpy runs a transition inside the ~/change_state callback; one that leaves the active
        # state mid-scoop first awaits the retraction (see _on_change_state)
        service = self._service_change_state
        self._change_state = service.callback
        service.callback = self._on_change_state
        self.get_logger().info(
            "unconfigured: configure and activate me (lifecycle) to execute scoops on ~/execute_scoop"
        )

    # ------------------------------------------------------------------ lifecycle
    def _set_health(self, note: str = "") -> None:
        if self.lifecycle_state == "active":
            self.diagnostics.health.set_state(Level.OK, f"idle{note}")
        else:
            self.diagnostics.health.set_state(
                Level.WARN,
                f"{self.lifecycle_state} (lifecycle): commands nothing until configured and activated",
            )

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Read the wiring, subscribe the controller's state and the wrench, create the clients
        and the (disabled) target publisher."""
        ctrl = str(self._p("controller")).rstrip("/")
        health = self.diagnostics.health
        try:
            self._pose_watch = health.topic(f"{ctrl}/current_pose", max_age=STATE_MAX_AGE_S)
            self._wrench_watch = health.topic(self._wrench_topic, max_age=STATE_MAX_AGE_S)
            self._configured_subs.append(
                self.create_subscription(PoseStamped, f"{ctrl}/current_pose", self._on_pose, 10)
            )
            self._configured_subs.append(
                self.create_subscription(
                    WrenchStamped, self._wrench_topic, self._on_wrench, qos_profile_sensor_data
                )
            )
            zero = str(self._p("zero_ft_service"))
            self._zero_ft = self.create_client(Trigger, zero) if zero else None
            self._set_params = self.create_client(SetParameters, f"{ctrl}/set_parameters")
            self._get_params = self.create_client(GetParameters, f"{ctrl}/get_parameters")
            self._configured_clients += [
                c for c in (self._zero_ft, self._set_params, self._get_params) if c is not None
            ]
            self._target_pub = self.create_lifecycle_publisher(PoseStamped, f"{ctrl}/target_frame", 10)
        except Exception as exc:  # an invalid topic or service name: stay unconfigured, say why
            self.get_logger().error(f"configure failed: {type(exc).__name__}: {exc}")
            self.diagnostics.health.error(f"configure failed: {exc}")
            self._release()
            return TransitionCallbackReturn.FAILURE
        self.lifecycle_state = "inactive"
        self._set_health()
        self.get_logger().info(
            f"configured: {ctrl}, wrench {self._wrench_topic}; activate me to execute scoops"
        )
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Enable the target publisher: goals run from here on."""
        self._leaving.clear()
        ret = super().on_activate(state)  # enables the lifecycle publisher
        if ret == TransitionCallbackReturn.SUCCESS:
            self.lifecycle_state = "active"
            self._set_health()
            self.get_logger().info("active: executing scoops on ~/execute_scoop")
        return ret

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop a running scoop (retracting: see _on_change_state) and disable the target publisher."""
        self._leaving.set()
        ret = super().on_deactivate(state)  # disables the lifecycle publisher
        self.lifecycle_state = "inactive"
        self._set_health()
        self.get_logger().info("inactive: commanding nothing")
        return ret

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._release()
        self.lifecycle_state = "unconfigured"
        self._set_health()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._leaving.set()
        if not self._busy.locked():  # a scoop that outlived SIGINT's drain keeps its entities until exit
            self._release()
        self.lifecycle_state = "finalized"
        self._set_health()
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._leaving.set()
        if not self._busy.locked():
            self._release()
        self.lifecycle_state = "unconfigured"
        self._set_health()
        return TransitionCallbackReturn.SUCCESS

    def _release(self) -> None:
        """Destroy what on_configure created."""
        for sub in self._configured_subs:
            self.destroy_subscription(sub)
        for client in self._configured_clients:
            self.destroy_client(client)
        if self._target_pub is not None:
            self.destroy_lifecycle_publisher(self._target_pub)
        self._configured_subs.clear()
        self._configured_clients.clear()
        self._target_pub = self._set_params = self._get_params = self._zero_ft = None
        self._pose.clear()
        self._force.clear()

    async def _on_change_state(self, request, response):
        """rclpy's ~/change_state callback, after a running scoop retracted if the transition
        leaves the active state (deactivate, shutdown): the node stays active, commanding,
        until the arm is out; then the transition runs (on_deactivate, on_shutdown). A
        transition the current state does not have answers success false (rclpy's own handler
        raises for an unknown id, which would end the node)."""
        t = request.transition
        leaves = t.id in LEAVE_ACTIVE or t.label in LEAVE_ACTIVE_LABELS
        running = self._running
        if leaves and self.lifecycle_state == "active" and running is not None and not running.done():
            self.get_logger().warn(
                f"{t.label or t.id} requested mid-scoop: stopping the scoop and retracting first"
            )
            self._leaving.set()
            try:
                await running
            except Exception:  # the scoop's failure is its own result's business
                pass
        try:
            return self._change_state(request, response)
        except RCLError as exc:  # a transition the state does not have (by id): rclpy raises, the node lives
            self.get_logger().warn(
                f"change_state {t.label or t.id} refused in state {self.lifecycle_state}: {exc}"
            )
            response.success = False
            return response

    def finalize(self) -> None:
        """Shut the node down (lifecycle state finalized) unless it already is; the process's end."""
        if self.lifecycle_state != "finalized":
            try:
                self.trigger_shutdown()
            except Exception as exc:  # a transition in progress: the process ends anyway
                self.get_logger().debug(f"no shutdown transition: {exc}")

    # ------------------------------------------------------------------ parameters and inputs
    def _p(self, name: str):
        return self.get_parameter(name).value

    def _on_pose(self, msg: PoseStamped) -> None:
        if self._pose_watch is not None:
            self._pose_watch.tick()
        self._pose.set(pose7_from_msg(msg), self._now())

    def _on_wrench(self, msg: WrenchStamped) -> None:
        if self._wrench_watch is not None:
            self._wrench_watch.tick()
        self._force.set(force_from_wrench(msg))

    def _diagnostic_values(self) -> list[tuple[str, object]]:
        """Live values of /diagnostics: the limits, the wrench and the stiffness last applied."""
        force = self._force.get(1e9)
        level = self._stiffness_level
        return [
            ("controller", str(self._p("controller"))),
            ("lifecycle state", self.lifecycle_state),
            ("executing", self._busy.locked()),
            ("stiffness applied", {None: "none yet", 0: "soft", 1: "hard"}.get(level, str(level))),
            ("default force limit (N)", float(self._p("default_max_force"))),
            ("scoop force limit (N)", self._goal_force_limit),
            ("wrench force (N)", float(np.linalg.norm(force)) if force is not None else float("nan")),
            ("tracking-error limit (m)", float(self._p("default_max_tracking_error"))),
            ("state timeout (s)", float(self._p("state_timeout"))),
        ]

    def _on_goal(self, _goal) -> GoalResponse:
        """Reject a goal while one executes; accept any other (one the driver cannot run while
        not active is answered at once with NOT_ACTIVE and why, see _execute)."""
        if self._busy.locked():
            self.get_logger().warn("rejecting a goal: a scoop is executing")
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    # ------------------------------------------------------------------ controller services
    def _controller_gone_at_shutdown(self) -> bool:
        """Shutting down with no current_pose for SHUTDOWN_STALE_S: the controller has stopped."""
        return self.stopping.is_set() and self._pose.get(SHUTDOWN_STALE_S) is None

    def _controller_lost(self) -> bool:
        """The controller has stopped, so a retraction has nothing to follow its targets: shutting
        down with no current_pose for SHUTDOWN_STALE_S, or no current_pose for state_timeout on
        both the wall clock and the node's clock. (A starved simulator stops its /clock with its
        poses: that is a pause, and the retraction waits it out.)"""
        if self._controller_gone_at_shutdown():
            return True
        timeout = float(self._p("state_timeout"))
        return self._pose.get(timeout) is None and self._now() - self._pose.clock_stamp > timeout

    def _wait(self, future, timeout: float, what: str, gone=None):
        gone = gone or self._controller_gone_at_shutdown
        done = threading.Event()
        future.add_done_callback(lambda _f: done.set())
        end = time.monotonic() + timeout
        while not done.wait(min(0.05, max(0.0, end - time.monotonic()))):
            if time.monotonic() >= end:
                raise _Abort(R.CONTROLLER_UNAVAILABLE, f"{what} did not answer within {timeout:.1f} s")
            if gone():
                raise _Abort(R.CONTROLLER_UNAVAILABLE, f"{what} did not answer: the controller has stopped")
        return future.result()

    def _apply_stiffness(self, level: int, gone=None) -> dict[str, float]:
        """Set the controller's stiffness ``level``; ``gone`` () -> bool gives up the wait early
        (default: the controller stopped at shutdown)."""
        gone = gone or self._controller_gone_at_shutdown
        wanted = stiffness_parameters(level)
        timeout = float(self._p("controller_timeout"))
        for client in (self._set_params, self._get_params):
            end = time.monotonic() + timeout
            while not client.wait_for_service(timeout_sec=min(0.05, timeout)):
                if time.monotonic() < end and not gone():
                    continue
                raise _Abort(
                    R.CONTROLLER_UNAVAILABLE,
                    f"the controller's parameter service {client.srv_name} is not available",
                )
        res = self._wait(
            self._set_params.call_async(SetParameters.Request(parameters=double_parameters(wanted))),
            timeout,
            "the controller's set_parameters",
            gone,
        )
        refused = [f"{n}: {r.reason}" for n, r in zip(wanted, res.results, strict=False) if not r.successful]
        if refused or len(res.results) != len(wanted):
            raise _Abort(
                R.CONTROLLER_UNAVAILABLE, f"the controller refused the stiffness parameters: {refused}"
            )
        got = self._wait(
            self._get_params.call_async(GetParameters.Request(names=list(wanted))),
            timeout,
            "get_parameters",
            gone,
        )
        read = {n: v.double_value for n, v in zip(wanted, got.values, strict=False)}
        if any(abs(read.get(n, np.nan) - v) > 1e-9 for n, v in wanted.items()):
            raise _Abort(
                R.CONTROLLER_UNAVAILABLE, f"the controller's stiffness reads back {read}, not {wanted}"
            )
        self._stiffness_level = int(level)
        return read

    def _check_force_sensor(self, schedule: StreamSchedule) -> None:
        """Refuse a goal without a live wrench; zero the sensor first when it starts in free space.

        No scoop runs without its force limit: the wrench must be fresh (within state_timeout)
        before the arm moves. A trajectory that starts with APPROACH starts in free space (at
        the measuring pose), where the sensor is zeroed (the real sensor drifts and carries the
        tool's weight); one that does not (the move out of the soil after an abort) is not zeroed.
        """
        wait = float(self._p("controller_timeout"))

        def fresh_wrench(why: str) -> None:
            deadline = time.monotonic() + wait
            while self._force.get(float(self._p("state_timeout"))) is None:
                if time.monotonic() > deadline:
                    raise _Abort(R.FORCE_SENSOR_UNAVAILABLE, f"no wrench on {self._wrench_topic} {why}")
                time.sleep(0.02)

        fresh_wrench(
            f"within {wait:g} s: no scoop runs without its force limit "
            "(is the force_torque_sensor_broadcaster active?)"
        )
        if self._zero_ft is None or int(schedule.phase[0]) != PHASE_APPROACH:
            return
        if not self._zero_ft.wait_for_service(timeout_sec=wait):
            raise _Abort(
                R.FORCE_SENSOR_UNAVAILABLE,
                f"the F/T zeroing service {self._zero_ft.srv_name} is not available (zero_ft_service; empty = never zero)",
            )
        try:
            answer = self._wait(self._zero_ft.call_async(Trigger.Request()), wait, self._zero_ft.srv_name)
        except _Abort as abort:
            raise _Abort(R.FORCE_SENSOR_UNAVAILABLE, f"zeroing the F/T sensor: {abort}") from None
        if not answer.success:
            raise _Abort(R.FORCE_SENSOR_UNAVAILABLE, f"zeroing the F/T sensor failed: {answer.message}")
        self._force.clear()  # readings from before the zeroing are stale
        fresh_wrench("after zeroing")

    # ------------------------------------------------------------------ streaming
    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _stream(
        self,
        goal_handle,
        schedule: StreamSchedule,
        monitor: LimitMonitor | None,
        settle: bool,
        stiffness_for_phase=None,
    ) -> tuple[str, np.ndarray | None]:
        """Stream a schedule. Returns ("done" | "cancel" | "lost", last measured pose); raises _Abort.

        The schedule's clock (:class:`StreamClock`) waits for the arm in free space and at the
        contact gates. ``stiffness_for_phase`` (phase -> level) switches the controller's
        stiffness where the level changes (at rest: every planned segment ends at rest). With
        ``monitor`` None (the retract), limits are not enforced and cancel is ignored; while the
        controller is lost (:meth:`_controller_lost`) a retract ends ("lost": nothing can follow
        the targets).
        """
        period = 1.0 / float(self._p("stream_rate"))
        fb_period = 1.0 / float(self._p("feedback_rate"))
        state_timeout = float(self._p("state_timeout"))
        stall_timeout = float(self._p("stall_timeout"))
        if monitor is not None:
            slow = float(self._p("slowdown_error"))
            clock = StreamClock(
                schedule,
                slow_error=slow,
                stop_error=max(float(self._p("stop_error")), slow + 1e-3),
                gate_tolerance=float(self._p("settle_tolerance")),
                gate_timeout=float(self._p("settle_time")),
            )
        else:
            clock = StreamClock(schedule)
        level = None
        last_phase = None
        last_wall = time.monotonic()
        next_tick = last_wall
        last_fb = -1e9
        settle_until = None
        measured = self._pose.get(state_timeout)
        target, _, _ = schedule.target(0.0)
        sim_time = bool(self.get_parameter("use_sim_time").value)
        last_motion, advanced_at = self._now(), last_wall
        # the last /clock stall (wall s) and until when it still excuses states from before it:
        # a controller resumed with its simulator publishes its first pose a moment after /clock
        stall_excuse, excuse_until = 0.0, last_wall
        while True:
            wall = time.monotonic()
            error = None if measured is None else float(np.linalg.norm(measured[:3] - target[:3]))
            dt = wall - last_wall
            if sim_time:  # the schedule runs on the simulator's /clock: a slow simulator slows it
                now = self._now()
                # a loaded simulator steps in bursts (up to 0.4 s of physics per tick): the
                # target follows at most MAX_SIM_STEP s of schedule per tick, never in one jump
                # (a 0.4 s jump put the target 0.2 m ahead on a free move: TRACKING_ERROR)
                dt, last_motion = min(max(0.0, now - last_motion), MAX_SIM_STEP), now
                # A simulator that stops stepping (starved by a loaded machine: a respawning
                # node took both cores for seconds) holds the schedule, as it holds the arm; a
                # dead one is noticed by its current_pose going stale. Only the retract goes on
                # by the wall clock after state_timeout without /clock.
                if dt > 0.0:
                    stall = wall - advanced_at
                    if stall > stall_excuse or wall >= excuse_until:
                        stall_excuse, excuse_until = stall, wall + state_timeout
                    advanced_at = wall
                elif monitor is None and wall - advanced_at > state_timeout:
                    dt = wall - last_wall
            t = clock.advance(dt, error)
            last_wall = wall
            target, phase, progress = schedule.target(t)
            if monitor is not None and phase != last_phase:
                last_phase = phase
                self.diagnostics.health.set_state(
                    Level.OK, f"executing a scoop: {_PHASE_NAMES.get(int(phase), phase)}"
                )
            if stiffness_for_phase is not None and not clock.at_gate:
                wanted = stiffness_for_phase(phase)
                if wanted != level:
                    self._apply_stiffness(wanted)
                    level = wanted
            self._target_pub.publish(pose_stamped(target, self._base_frame, self.get_clock().now().to_msg()))
            # On the simulator's clock, states are judged by its time: while /clock stands still
            # (a starved simulator steps nothing and publishes nothing) a state may be older by
            # the stall, up to SIM_STALL_S (then the simulator counts as dead); once /clock goes
            # on, for state_timeout more (the states the stall held up are on their way).
            stalled = max(wall - advanced_at, stall_excuse if wall < excuse_until else 0.0)
            age = state_timeout + (min(stalled, SIM_STALL_S) if sim_time else 0.0)
            measured = self._pose.get(age)
            force = self._force.get(age)
            if monitor is None and self._controller_lost():
                return "lost", measured
            if measured is None and monitor is not None:
                raise _Abort(
                    R.CONTROLLER_UNAVAILABLE,
                    f"no current_pose from the controller for {age:.2f} s while streaming",
                )
            if force is None and monitor is not None:
                raise _Abort(
                    R.FORCE_SENSOR_UNAVAILABLE,
                    f"no wrench on {self._wrench_topic} for {age:.2f} s while streaming: "
                    "the force limit cannot be enforced",
                    moved=True,
                )
            if monitor is not None:
                if goal_handle.is_cancel_requested or self.stopping.is_set() or self._leaving.is_set():
                    return "cancel", measured
                violation = monitor.check(target[:3], None if measured is None else measured[:3], force)
                if violation is not None:
                    raise _Abort(violation.code, violation.message)
                if clock.held > stall_timeout:
                    raise _Abort(
                        R.TRACKING_ERROR,
                        f"the arm stayed {error:.3f} m from the target for {clock.held:.1f} s "
                        f"(stall_timeout): it is blocked or the controller is not following",
                    )
                if time.monotonic() - last_fb >= fb_period:
                    last_fb = time.monotonic()
                    fb = ExecuteScoop.Feedback()
                    fb.progress, fb.phase = float(progress), int(phase)
                    if measured is not None:
                        fb.current_pose = pose_msg(measured)
                    fb.force = float(np.linalg.norm(force)) if force is not None else 0.0
                    goal_handle.publish_feedback(fb)
            if t >= schedule.duration:
                if not settle:
                    return "done", measured
                if settle_until is None:
                    settle_until = time.monotonic() + float(self._p("settle_time"))
                close = (
                    measured is not None
                    and np.linalg.norm(measured[:3] - target[:3]) <= float(self._p("settle_tolerance"))
                    and _quat_angle(measured[3:], target[3:]) <= float(self._p("settle_angle"))
                )
                if close or time.monotonic() >= settle_until:
                    return "done", measured
            next_tick += period
            time.sleep(max(0.0, next_tick - time.monotonic()))

    def _retract(self, goal_handle, measured: np.ndarray | None) -> str:
        """Stream the retraction and let the arm settle; returns how it ended: "the arm was
        retracted", or why not (given up, or held back short of its target)."""
        start = measured if measured is not None else self._pose.get(1e9)
        if start is None or float(self._p("retract_height")) <= 0.0:
            return "the arm was not retracted (no pose to start from, or retract_height 0)"
        transfer = int(self._p("transfer_stiffness"))
        if transfer >= 0:  # pull a jammed scoop out with the free-space stiffness, not a soft goal's
            try:
                self._apply_stiffness(transfer, self._controller_lost)
            except _Abort as err:
                self.get_logger().warn(f"retracting with the current stiffness: {err}")
        schedule = retract_schedule(
            start,
            np.asarray(self._p("up_axis"), dtype=float),
            float(self._p("retract_height")),
            float(self._p("retract_speed")),
            1.0 / float(self._p("stream_rate")),
        )
        # settle: wait up to settle_time for the arm to arrive, so that a retraction the terrain
        # holds back is reported as such rather than as done
        status, measured = self._stream(goal_handle, schedule, None, settle=True)
        if status == "lost":
            if self.stopping.is_set():
                return (
                    f"the retraction was given up: no current_pose for {SHUTDOWN_STALE_S:g} s "
                    "while the driver is shutting down (the controller has stopped)"
                )
            return (
                f"the retraction was given up: no current_pose for {float(self._p('state_timeout')):g} s "
                "(state_timeout; the controller has stopped)"
            )
        end = schedule.poses[-1, :3]
        gap = None if measured is None else float(np.linalg.norm(measured[:3] - end))
        if gap is not None and gap > float(self._p("settle_tolerance")):
            return (
                f"the retraction was held back: the tool stopped {gap:.3f} m short of its target "
                f"{float(self._p('retract_height')):g} m up (settle_tolerance "
                f"{float(self._p('settle_tolerance')):g} m): the terrain holds the scoop, or the "
                "controller is not following"
            )
        return "the arm was retracted"

    # ------------------------------------------------------------------ action
    def _not_active(self) -> str:
        """Why a goal cannot run now ("" when the driver is active)."""
        if self.lifecycle_state == "active" and not self._leaving.is_set():
            return ""
        state = "being deactivated" if self.lifecycle_state == "active" else self.lifecycle_state
        return (
            f"the arm driver is {state} (lifecycle): it commands nothing until configured and activated "
            f"(scoop_lifecycle --activate {self.get_fully_qualified_name()}, or ros2 lifecycle set "
            f"{self.get_fully_qualified_name()} configure, then activate); nothing moved"
        )

    async def _execute(self, goal_handle) -> ExecuteScoop.Result:
        """Run the goal in a worker thread and await its result (the executor stays free)."""
        if why := self._not_active():
            result = ExecuteScoop.Result(error_code=R.NOT_ACTIVE, error_msg=why)
            self.get_logger().warn(f"scoop refused ({R.NOT_ACTIVE}): {why}")
            goal_handle.abort()
            return result
        done = Future(executor=self.executor)
        done.add_done_callback(lambda _f: None)  # its completion wakes the executor

        def work() -> None:
            try:
                with self._busy:
                    result = self._run(goal_handle)
                finish, value = done.set_result, result
            except BaseException as exc:  # reported by the awaiting action server
                finish, value = done.set_exception, exc
            try:
                finish(value)
            except Exception:
                # the node is shutting down (SIGINT mid-scoop): its executor is gone (or going:
                # rclpy's wake-up guard is None once shut down) and nobody awaits the result;
                # anything else is a defect and surfaces
                if rclpy.ok(context=self.context) and not self.stopping.is_set():
                    raise

        self._running = done
        threading.Thread(target=work, name="execute_scoop", daemon=True).start()
        return await done

    def _run(self, goal_handle) -> ExecuteScoop.Result:
        goal = goal_handle.request
        result = ExecuteScoop.Result()
        started = self._now()
        monitor = None
        measured = None
        try:
            try:
                schedule = schedule_from_trajectory(goal.trajectory, self._base_frame)
                stiffness_parameters(goal.stiffness)
                monitor = LimitMonitor(
                    goal.max_force if goal.max_force > 0 else float(self._p("default_max_force")),
                    goal.max_tracking_error
                    if goal.max_tracking_error > 0
                    else float(self._p("default_max_tracking_error")),
                )
            except ArmDriverError as exc:
                raise _Abort(R.INVALID_TRAJECTORY, str(exc)) from exc
            self._goal_force_limit = float(monitor.max_force)
            health = self.diagnostics.health
            health.set("last trajectory joints sha256", trajectory_digest(goal.trajectory.joint_positions))
            health.set("last trajectory samples", len(schedule.poses))
            health.set("last trajectory duration (s)", float(schedule.time_from_start[-1]))
            self.get_logger().info(
                f"executing a trajectory of {len(schedule.poses)} poses ({schedule.time_from_start[-1]:.1f} s), "
                f"stiffness {goal.stiffness}"
            )
            deadline = time.monotonic() + float(self._p("controller_timeout"))
            while (measured := self._pose.get(float(self._p("state_timeout")))) is None:
                if time.monotonic() > deadline:
                    raise _Abort(R.CONTROLLER_UNAVAILABLE, "no current_pose from the compliance controller")
                time.sleep(0.02)
            gap = float(np.linalg.norm(schedule.poses[0, :3] - measured[:3]))
            if gap > float(self._p("max_start_error")):
                raise _Abort(
                    R.INVALID_TRAJECTORY,
                    f"the trajectory starts {gap:.3f} m from the arm's current pose "
                    f"(max_start_error {float(self._p('max_start_error')):.3f} m): plan from the current joints",
                )
            self._check_force_sensor(schedule)
            goal_level = int(goal.stiffness)
            transfer = int(self._p("transfer_stiffness"))

            def stiffness_for_phase(phase: int) -> int:
                return transfer if transfer >= 0 and phase in FREE_PHASES else goal_level

            outcome, measured = self._stream(
                goal_handle, schedule, monitor, settle=True, stiffness_for_phase=stiffness_for_phase
            )
            if outcome == "cancel":
                retracted = self._retract(goal_handle, measured)
                if goal_handle.is_cancel_requested:
                    result.error_code, why = R.CANCELED, "cancelled"
                elif self.stopping.is_set():
                    result.error_code, why = R.CANCELED, "the driver is shutting down"
                else:
                    result.error_code, why = R.DEACTIVATED, "the arm driver was deactivated mid-scoop"
                result.error_msg = f"{why}; {retracted}"
                self.get_logger().info(f"scoop stopped: {result.error_msg}")
            else:
                result.error_code, result.error_msg = R.SUCCESS, ""
        except _Abort as abort:
            result.error_code, result.error_msg = abort.code, str(abort)
            if abort.code in (R.FORCE_LIMIT, R.TRACKING_ERROR) or (
                abort.code == R.FORCE_SENSOR_UNAVAILABLE and abort.moved
            ):
                result.error_msg += "; " + self._retract(goal_handle, self._pose.get(1e9))
            self.get_logger().warn(f"scoop aborted ({abort.code}): {result.error_msg}")
        if monitor is not None:
            result.peak_force, result.peak_tracking_error = monitor.peak_force, monitor.peak_tracking_error
        result.duration = self._now() - started
        self._set_health(f" (last scoop: {'done' if result.error_code == R.SUCCESS else result.error_msg})")
        self.diagnostics.health.set("last scoop peak force (N)", float(result.peak_force))
        if result.error_code == R.CANCELED and goal_handle.is_cancel_requested:
            goal_handle.canceled()
        elif result.error_code == R.SUCCESS:
            goal_handle.succeed()
        else:
            goal_handle.abort()
        return result


SHUTDOWN_RETRACT_S = 4.0  # on SIGINT, the longest wait for a running scoop's retraction


def main(args: list[str] | None = None) -> None:
    # SIGINT/SIGTERM set node.stopping instead of ending the context at once (rclpy's handler
    # would), so a scoop in progress streams its retraction; the single-threaded executor
    # serves the pose updates it needs meanwhile (see the module docstring for why single).
    run(
        ArmDriverNode,
        args=args,
        executor="single",
        stop=lambda node: node.stopping,
        drain=lambda node: node._busy.locked(),
        drain_timeout=SHUTDOWN_RETRACT_S,
        on_stop=lambda node: node.finalize(),
    )


if __name__ == "__main__":
    main()
