"""The mission's ports over ROS: service and action clients of the graph's nodes.

Used by the mission node only. Each call waits (on an executor thread of the node's
MultiThreadedExecutor) for its answer within a timeout and turns any failure into a
StageError whose code says which stage failed and whose message says why.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from action_msgs.msg import GoalStatus
from rclpy.action import ActionClient
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from sensor_msgs.msg import JointState

from scoop_description import CELL
from scoop_msgs.action import ExecuteScoop
from scoop_msgs.msg import ScoopAction, ScoopTrajectory
from scoop_msgs.srv import (
    CalibrateEmpty,
    CaptureObservation,
    ExtractPatches,
    MeasureVolume,
    PlanFirstFeasible,
    PlanScoopTrajectory,
    PlanToMeasure,
    ScoreActions,
)
from scoop_node.goals import send_goal_once
from scoop_node.health import TopicWatch
from scoop_perception import tray_geometry
from scoop_perception.conversions import observation_from_msg
from scoop_perception.errors import PerceptionError
from scoop_perception.observation import Observation
from scoop_planner.action_grid import ActionGrid
from scoop_planner.camera_view import DEFAULT_ARM_RADIUS, CameraView
from scoop_planner.conversions import (
    action_to_msg,
    float32_array,
    float64_array,
    joints_from_joint_state,
    packed_patches_from_response,
    patches_from_response,
)
from scoop_planner.errors import PlannerError
from scoop_planner.mission import (
    Action,
    ExecutionReport,
    FirstPlan,
    MissionCode,
    Patches,
    PlanResult,
    Posterior,
    StageError,
    SupportSet,
)
from scoop_planner.scoop_path import PHASE_NAMES
from scoop_planner.trajectory import CODE_NAMES, JOINT_NAMES
from scoop_planner.vol_max import HeightMap, height_map_from_cells

BUSY_BACKOFF = (0.2, 3.0)  # s, first and longest wait before asking a busy server again
VIEW_POLL_S = 0.02  # s between looks at the joint states while waiting for a clear view
_EXEC_SCOOPED = {ExecuteScoop.Result.FORCE_LIMIT, ExecuteScoop.Result.TRACKING_ERROR}


@dataclass(frozen=True)
class PortConfig:
    """Service/action names, timeouts (s) and request options of the mission's ports."""

    capture: str = "/scoop_capture/capture"
    patches: str = "/scoop_patches/extract_patches"
    score: str = "/scoop_scorer/score_actions"
    plan: str = "/scoop_trajectory/plan"
    plan_first: str = "/scoop_trajectory/plan_first"
    plan_to_measure: str = "/scoop_trajectory/plan_to_measure"
    plan_to_observe: str = "/scoop_trajectory/plan_to_observe"
    execute: str = "/scoop_arm_driver/execute_scoop"
    measure: str = "/scoop_volume/measure"
    calibrate: str = "/scoop_volume/calibrate_empty"
    joint_states: str = "/joint_states"
    capture_timeout: float = 15.0
    patches_timeout: float = 30.0
    packed_patches: bool = True  # ask /scoop_patches for packed patches and pass them on packed
    score_timeout: float = 60.0
    plan_timeout: float = 15.0
    plan_first_timeout: float = 60.0  # a ranked list: up to max_screen_tries screens and max_plan_tries plans
    execute_timeout: float = 180.0
    measure_timeout: float = 30.0
    wait_for_server: float = 5.0
    model: str = ""  # ScoreActions model; empty = the scorer's default
    max_force: float = 0.0  # N, ExecuteScoop limit; 0 = the driver's default
    max_tracking_error: float = 0.0  # m; 0 = the driver's default
    # Before each observation move the arm to the observing joints (out of the camera's view:
    # at the measuring pose it hides about a sixth of the tray), as the databases are rendered.
    clear_view: bool = True
    q_observe: tuple[float, ...] = tuple(CELL.q_observe)  # rad
    at_observe_tolerance: float = 0.02  # rad, largest joint difference that counts as there
    # Capture as soon as the arm, moving to the observing pose, has left the camera's view of the
    # tray for good (CameraView), and score and plan during the rest of the move.
    early_capture: bool = True
    arm_radius: float = DEFAULT_ARM_RADIUS  # m, CameraView's spheres along the arm's DH links


SERVER_GONE_S = 1.0  # a server unseen this long (discovery drops a dead node within ~4 s) is gone


class _ServerGone(Exception):
    """The server of a pending call died (internal: turned into a StageError naming it)."""


# s a live arm driver may take to accept or reject a goal (a loaded 2-core machine answered in
# over 10 s after a burst of hostile goals); a dead one is noticed sooner, by discovery
GOAL_ANSWER_TIMEOUT = 30.0


def _unseen(is_ready: Callable[[], bool], name: str) -> Callable[[], str]:
    """A ``gone`` probe: why the server ``name`` is dead, once ``is_ready()`` is False for SERVER_GONE_S."""
    since: list[float] = []

    def gone() -> str:
        if is_ready():
            since.clear()
            return ""
        since.append(since[0] if since else time.monotonic())
        unseen = time.monotonic() - since[0]
        return (
            f"the node serving {name} is gone (unseen for {unseen:.1f} s)" if unseen >= SERVER_GONE_S else ""
        )

    return gone


def met_the_terrain(error_code: int, phase: int) -> bool:
    """Whether an aborted scoop tells something about the terrain (a support sample).

    ``phase``: the trajectory phase the driver last reported. The blade reached the terrain
    from the penetration on; a force-limit abort earlier (on the approach) met it too: the blade
    pressed on something hard (a sheet, a stone) before its planned entry, which is what scooping
    there gives. Any other abort on the approach (tracking, a lost controller) says nothing of
    the terrain, which it left as it was."""
    return phase >= ScoopTrajectory.PHASE_PENETRATE or error_code == ExecuteScoop.Result.FORCE_LIMIT


REJECTED_BUSY = -2  # _run_trajectory_once's code for a goal the driver rejected (busy with another)


def retry_while_busy(
    attempt: Callable[[float], Any],
    is_busy: Callable[[Any], bool],
    timeout: float,
    stop: threading.Event,
    gave_up: Callable[[Any], StageError],
    backoff: tuple[float, float] = BUSY_BACKOFF,
) -> Any:
    """``attempt(seconds_left)`` until its answer is not busy, waiting with exponential backoff.

    The first wait is ``backoff[0]`` s, each next one doubles, up to ``backoff[1]`` s; the whole
    exchange ends within ``timeout`` s: the last busy answer becomes ``gave_up(answer)``, raised.
    StageError(CANCELED) as soon as ``stop`` is set.
    """
    end = time.monotonic() + timeout
    delay = backoff[0]
    while True:
        answer = attempt(max(0.1, end - time.monotonic()))
        if not is_busy(answer):
            return answer
        if time.monotonic() + delay >= end:
            raise gave_up(answer)
        if stop.wait(delay):
            raise StageError(MissionCode.CANCELED, "the mission node is shutting down")
        delay = min(2 * delay, backoff[1])


class RosPorts:
    """MissionPorts over the graph's services and actions."""

    def __init__(
        self,
        node: Node,
        config: PortConfig,
        should_cancel: Callable[[], bool] = lambda: False,
        joints_watch: TopicWatch | None = None,
    ) -> None:
        self.node = node
        self._joints_watch = joints_watch  # ticked for /diagnostics on every joint state
        self.config = config
        self.should_cancel = should_cancel
        self.stop = threading.Event()  # set when the node shuts down: every wait ends at once
        group = ReentrantCallbackGroup()
        self._capture = node.create_client(CaptureObservation, config.capture, callback_group=group)
        self._patches = node.create_client(ExtractPatches, config.patches, callback_group=group)
        self._score = node.create_client(ScoreActions, config.score, callback_group=group)
        self._plan = node.create_client(PlanScoopTrajectory, config.plan, callback_group=group)
        self._plan_first = node.create_client(PlanFirstFeasible, config.plan_first, callback_group=group)
        self._plan_to_measure = node.create_client(
            PlanToMeasure, config.plan_to_measure, callback_group=group
        )
        self._plan_to_observe = node.create_client(
            PlanToMeasure, config.plan_to_observe, callback_group=group
        )
        self._measure = node.create_client(MeasureVolume, config.measure, callback_group=group)
        self._execute = ActionClient(node, ExecuteScoop, config.execute, callback_group=group)
        self._calibrate = node.create_client(CalibrateEmpty, config.calibrate, callback_group=group)
        self._joints: JointState | None = None
        node.create_subscription(JointState, config.joint_states, self._on_joints, 10, callback_group=group)
        self.model = config.model  # the scorer's model for the running mission (set per policy)
        self.view = CameraView(arm_radius=config.arm_radius)

    def destroy(self) -> None:
        self._execute.destroy()
        for c in (
            self._capture,
            self._patches,
            self._score,
            self._plan,
            self._plan_first,
            self._plan_to_measure,
            self._plan_to_observe,
        ):
            self.node.destroy_client(c)
        for c in (self._measure, self._calibrate):
            self.node.destroy_client(c)

    def shutting_down(self) -> bool:
        """Whether the node is shutting down: ``stop`` is set (the node's on_stop), or its
        context is already shut down (rclpy's SIGINT handler does that before spinning ends, so
        a mission thread's next rcl call raises RCLError "context is invalid")."""
        return self.stop.is_set() or not self.node.context.ok()

    def _on_joints(self, msg: JointState) -> None:
        if self._joints_watch is not None:
            self._joints_watch.tick()
        self._joints = msg

    # -- waiting ------------------------------------------------------------------------------
    def _wait(self, future, timeout: float, gone: Callable[[], str] | None = None) -> bool:
        """Wait for a future; False after ``timeout``. StageError(CANCELED) as soon as the node
        shuts down; ``gone()`` (polled) returns why the server is dead, or "" while it lives."""
        done = threading.Event()
        future.add_done_callback(lambda _f: done.set())
        end = time.monotonic() + timeout
        while not done.wait(min(0.1, max(0.0, end - time.monotonic()))):
            if self.shutting_down():
                raise StageError(MissionCode.CANCELED, "the mission node is shutting down")
            try:
                why = gone() if gone is not None else ""
            except Exception as err:  # the graph query of a context shut down meanwhile
                if self.shutting_down():
                    raise StageError(
                        MissionCode.CANCELED, f"the mission node is shutting down ({type(err).__name__})"
                    ) from None
                raise
            if why:
                raise _ServerGone(why)
            if time.monotonic() >= end:
                return False
        return True

    def _reply_endpoints(self, srv_name: str) -> set[bytes]:
        """GIDs of the processes that answer ``srv_name`` (the publishers of its reply topic)."""
        topic = f"rr{srv_name}Reply"  # the DDS topic of a ROS 2 service's replies (rmw naming)
        return {bytes(i.endpoint_gid) for i in self.node.get_publishers_info_by_topic(topic, no_mangle=True)}

    def _call(self, client, request, timeout: float, code: MissionCode, what: str, stateless: bool = False):
        """Call a service; its response, or StageError(code) naming why there is none.

        A server that dies with the request is noticed by its reply endpoint leaving the graph
        (a server respawned within a second is never "unseen", but the request died with the
        old process). A ``stateless`` server (its answer depends on the request only) that
        serves again is asked once more within ``timeout``."""
        end = time.monotonic() + timeout
        retried = False
        while True:
            if not client.wait_for_service(timeout_sec=self.config.wait_for_server):
                raise StageError(code, f"{what}: service {client.srv_name} is not available")
            serving = self._reply_endpoints(client.srv_name)
            unseen = _unseen(client.service_is_ready, client.srv_name)
            died = _unseen(
                lambda serving=serving: not serving or bool(serving & self._reply_endpoints(client.srv_name)),
                client.srv_name,
            )
            future = client.call_async(request)
            try:
                answered = self._wait(
                    future, max(0.0, end - time.monotonic()), lambda u=unseen, d=died: u() or d()
                )
            except _ServerGone as gone:
                client.remove_pending_request(future)
                if stateless and not retried and self._serves_again(client, serving, end):
                    retried = True
                    self.node.get_logger().warn(f"{what}: {gone}; asking its new process again")
                    continue
                raise StageError(code, f"{what}: {gone}") from None
            break
        if not answered:
            client.remove_pending_request(future)
            raise StageError(code, f"{what}: {client.srv_name} gave no answer within {timeout:g} s")
        if future.exception() is not None:
            raise StageError(code, f"{what}: {client.srv_name} failed: {future.exception()}")
        return future.result()

    def _serves_again(self, client, dead: set[bytes], end: float) -> bool:
        """Wait (until ``end``, at most ``wait_for_server`` s) for a process other than ``dead`` to serve."""
        until = min(end, time.monotonic() + self.config.wait_for_server)
        while time.monotonic() < until:
            if client.service_is_ready() and self._reply_endpoints(client.srv_name) - dead:
                return True
            if self.stop.wait(0.1):
                raise StageError(MissionCode.CANCELED, "the mission node is shutting down")
        return False

    def _call_unless_busy(
        self,
        client,
        request,
        timeout: float,
        code: MissionCode,
        what: str,
        busy: int,
        stateless: bool = False,
    ):
        """``_call``, asked again with backoff (``retry_while_busy``) while the server answers ``busy``."""
        return retry_while_busy(
            lambda left: self._call(client, request, left, code, what, stateless),
            lambda res: res.error_code == busy,
            timeout,
            self.stop,
            lambda res: StageError(
                code, f"{what}: {client.srv_name} stayed busy for {timeout:g} s: {res.error_msg}"
            ),
        )

    # -- ports --------------------------------------------------------------------------------
    def clear_view(self) -> None:
        """Move the arm out of the camera's view, to ``config.q_observe`` (``config.clear_view``)."""
        if self.config.clear_view and not self._at_observe():
            self._free_move(self._plan_to_observe, "move to the observing pose", max_force=None)

    def begin_clear_view(self) -> ViewMove | None:
        """Start the move to the observing pose (``config.clear_view``) and return at once: the
        move under way (:class:`ViewMove`), or None when no move remains (the arm is there, or
        ``config.early_capture`` is off and the move was made here, to its end)."""
        if not self.config.early_capture:
            self.clear_view()
            return None
        if not self.config.clear_view or self._at_observe():
            return None
        what = "move to the observing pose"
        return ViewMove(self, lambda: self._plan_free(self._plan_to_observe, what), what)

    def observe(self) -> Observation:
        """Capture the tray (the mission first calls :meth:`clear_view`)."""
        req = CaptureObservation.Request()
        end = time.monotonic() + self.config.capture_timeout
        while True:  # no synchronised pair yet (a loaded machine, a fresh terrain render): ask again
            res = self._call(
                self._capture, req, self.config.capture_timeout, MissionCode.PERCEPTION_FAILED, "capture"
            )
            if res.error_code != CaptureObservation.Response.TIMEOUT or time.monotonic() >= end:
                break
            if self.shutting_down():
                raise StageError(MissionCode.CANCELED, "the mission node is shutting down")
        if res.error_code != CaptureObservation.Response.SUCCESS:
            raise StageError(
                MissionCode.PERCEPTION_FAILED, f"capture failed ({res.error_code}): {res.error_msg}"
            )
        try:
            return observation_from_msg(res.observation)
        except PerceptionError as err:
            raise StageError(
                MissionCode.PERCEPTION_FAILED, f"capture returned a bad observation: {err}"
            ) from err

    def extract_patches(self, observation: Observation, grid: ActionGrid) -> Patches:
        req = ExtractPatches.Request()
        req.observation_id = observation.observation_id
        req.x = float64_array(grid.start_x)
        req.y = float64_array(grid.start_y)
        req.yaw = float64_array(grid.start_yaw)
        req.packed = self.config.packed_patches
        res = self._call_unless_busy(
            self._patches,
            req,
            self.config.patches_timeout,
            MissionCode.PERCEPTION_FAILED,
            "patch extraction",
            busy=ExtractPatches.Response.BUSY,
        )
        if res.error_code != ExtractPatches.Response.SUCCESS:
            raise StageError(
                MissionCode.PERCEPTION_FAILED, f"patch extraction failed ({res.error_code}): {res.error_msg}"
            )
        packed = None
        try:
            if len(res.patch_rgb) or len(res.patch_depth):
                patches, packed = packed_patches_from_response(res)
            else:
                patches = patches_from_response(res.count, res.channels, res.height, res.width, res.patches)
        except (PlannerError, PerceptionError) as err:
            raise StageError(MissionCode.PERCEPTION_FAILED, str(err)) from err
        surface = np.asarray(res.surface_z, dtype=np.float64)
        if patches.shape[0] != grid.n_starts or surface.shape != (grid.n_starts,):
            raise StageError(
                MissionCode.PERCEPTION_FAILED,
                f"patch extraction returned {patches.shape[0]} patches and {surface.size} heights "
                f"for {grid.n_starts} starts",
            )
        return Patches(patches, surface, packed)

    def score(
        self, observation: Observation, patches: Patches, grid: ActionGrid, support: SupportSet
    ) -> Posterior:
        p = patches.patches
        req = ScoreActions.Request()
        req.model = self.model
        req.observation_id = observation.observation_id
        req.channels, req.height, req.width = (int(v) for v in p.shape[1:])
        if patches.packed is not None:  # passed on as the patch node sent them: 2.3x fewer bytes
            req.patch_rgb, req.patch_depth = patches.packed[0].tobytes(), float32_array(patches.packed[1])
        else:
            req.patches = float32_array(p)
        req.patch_index = grid.patch_index.astype(np.uint32).tolist()
        req.scoop_depth = float64_array(grid.depth)
        req.stiffness = grid.stiffness.astype(np.uint8).tobytes()
        if len(support):
            if tuple(support.patches.shape[1:]) != tuple(p.shape[1:]):
                raise StageError(
                    MissionCode.SCORING_FAILED,
                    f"support patches are {support.patches.shape[1:]} but this observation's are {p.shape[1:]}",
                )
            req.support_patches = float32_array(support.patches)
            req.support_depth = float64_array(support.depth)
            req.support_stiffness = support.stiffness.astype(np.uint8).tobytes()
            req.support_volume = float64_array(support.volume)
        res = self._call_unless_busy(
            self._score,
            req,
            self.config.score_timeout,
            MissionCode.SCORING_FAILED,
            "scoring",
            ScoreActions.Response.BUSY,
            stateless=True,  # patches, actions and support set travel in the request
        )
        if res.error_code != ScoreActions.Response.SUCCESS:
            raise StageError(
                MissionCode.SCORING_FAILED, f"scoring failed ({res.error_code}): {res.error_msg}"
            )
        return Posterior(np.asarray(res.mean, dtype=np.float64), np.asarray(res.std, dtype=np.float64))

    def height_map(self, observation: Observation) -> HeightMap:
        try:
            hm = tray_geometry.height_map(observation.depth, observation.K, observation.T_tray_camera)
        except Exception as err:
            raise StageError(
                MissionCode.PERCEPTION_FAILED, f"no height map from the observation: {err}"
            ) from err
        return height_map_from_cells(hm.heights, hm.grid.x_min, hm.grid.y_min, hm.grid.resolution)

    def plan(self, action: Action, surface_z: float) -> PlanResult:
        req = PlanScoopTrajectory.Request()
        req.action = action_to_msg(action)
        req.surface_z = float(surface_z)
        res = self._call(
            self._plan, req, self.config.plan_timeout, MissionCode.PLANNING_FAILED, "planning", stateless=True
        )
        if res.error_code == PlanScoopTrajectory.Response.SUCCESS:
            return PlanResult(True, plan=res.trajectory)
        return PlanResult(
            False, code=CODE_NAMES.get(res.error_code, str(res.error_code)), message=res.error_msg
        )

    def plan_first(
        self,
        actions: list[Action],
        surface_z: list[float],
        max_plans: int,
        start_joints: np.ndarray | None = None,
    ) -> FirstPlan:
        """The first feasible of the ranked ``actions``, screened and planned by the trajectory
        node from ``start_joints`` (6,) rad (None: the arm's current joints)."""
        req = PlanFirstFeasible.Request()
        req.actions = [action_to_msg(a) for a in actions]
        if start_joints is not None:
            req.start_joints = [float(v) for v in start_joints]
        req.surface_z = float64_array(np.asarray(surface_z, dtype=np.float64))
        req.max_plans = int(max_plans)
        res = self._call(
            self._plan_first, req, self.config.plan_first_timeout, MissionCode.PLANNING_FAILED, "planning",
            stateless=True,
        )  # fmt: skip
        failures = [CODE_NAMES.get(int(c), str(int(c))) for c in res.failure_codes]
        if res.error_code == PlanFirstFeasible.Response.SUCCESS:
            if not 0 <= res.index < len(actions):
                raise StageError(
                    MissionCode.PLANNING_FAILED, f"planning: index {res.index} for {len(actions)} actions"
                )
            return FirstPlan(int(res.index), res.trajectory, failures)
        if res.error_code == PlanFirstFeasible.Response.NONE_FEASIBLE:
            return FirstPlan(-1, None, failures)
        raise StageError(MissionCode.PLANNING_FAILED, f"planning failed ({res.error_code}): {res.error_msg}")

    def execute(self, plan: Any, action: Action) -> ExecutionReport:
        """Execute the scoop; after an abort (arm retracted in place) bring the scoop to the measuring pose."""
        report = self._run_trajectory(plan, int(action.stiffness))
        if not report.ok and report.scooped:
            errors = []
            for _ in range(2):  # a second try starts from wherever the first one left the arm
                try:
                    self._to_measure()
                    break
                except StageError as err:
                    if err.code == MissionCode.CANCELED:
                        raise
                    errors.append(str(err))
            else:
                return ExecutionReport(
                    False,
                    True,
                    f"{report.message}; then {'; '.join(errors)}",
                    report.in_soil,
                    at_measure=False,
                )
        return report

    def _run_trajectory(
        self,
        plan: Any,
        stiffness: int,
        max_force: float | None = None,
        replan: Callable[[], Any] | None = None,
    ) -> ExecutionReport:
        """Run one trajectory on the arm driver; its report.

        A driver that answers NOT_ACTIVE (a lifecycle node not activated yet: a respawned
        driver before the graph's scoop_lifecycle brings it up again) moved nothing: the goal
        is sent again with backoff for ``wait_for_server`` s, then StageError(EXECUTION_FAILED)
        with the driver's sentence. A goal the driver rejects (it runs another client's scoop:
        this node's previous process, killed mid-scoop) is sent again until ``execute_timeout``.

        ``replan()`` (a free move planned from the current joints) plans it anew before a goal
        is sent again after a rejection, and once after INVALID_TRAJECTORY: the arm went on
        moving under the other client's goal, so the old plan no longer starts where it is."""
        not_active = ExecuteScoop.Result.NOT_ACTIVE
        wait = self.config.wait_for_server
        current = [plan]
        stale = [False]  # the arm may have moved since ``current`` was planned

        def gave_up(answer: tuple[ExecutionReport, int]) -> StageError:
            return StageError(
                MissionCode.EXECUTION_FAILED,
                f"the arm driver stayed not active for {wait:g} s: {answer[0].message}",
            )

        def once() -> tuple[ExecutionReport, int]:
            if stale[0] and replan is not None:
                current[0], stale[0] = replan(), False
            answer = self._run_trajectory_once(current[0], stiffness, max_force)
            stale[0] = answer[1] == REJECTED_BUSY
            return answer

        def until_active(_left: float) -> tuple[ExecutionReport, int]:
            return retry_while_busy(
                lambda _l: once(), lambda answer: answer[1] == not_active, wait, self.stop, gave_up
            )

        # A driver still running another client's scoop (this mission node's previous process,
        # killed mid-scoop) rejects the goal until that scoop ends, within execute_timeout.
        report, code = retry_while_busy(
            until_active,
            lambda answer: answer[1] == REJECTED_BUSY,
            self.config.execute_timeout,
            self.stop,
            lambda answer: StageError(
                MissionCode.EXECUTION_FAILED,
                f"the arm driver kept rejecting the goal for {self.config.execute_timeout:g} s: {answer[0].message}",
            ),
        )
        if code == ExecuteScoop.Result.INVALID_TRAJECTORY and replan is not None:
            stale[0] = True
            report, code = until_active(wait)
        return report

    def _run_trajectory_once(
        self, plan: Any, stiffness: int, max_force: float | None
    ) -> tuple[ExecutionReport, int]:
        """One goal: its report and the driver's result code (-1 when no result came)."""
        cfg = self.config
        if not self._execute.wait_for_server(timeout_sec=cfg.wait_for_server):
            return ExecutionReport(False, False, f"action {cfg.execute} is not available"), -1
        goal = ExecuteScoop.Goal()
        goal.trajectory = plan
        goal.stiffness = int(stiffness)
        goal.max_force = float(cfg.max_force if max_force is None else max_force)
        goal.max_tracking_error = float(cfg.max_tracking_error)
        phases: list[int] = [-1]  # the furthest trajectory phase the driver reported

        def on_feedback(msg) -> None:
            phases[0] = max(phases[0], int(msg.feedback.phase))

        # Not a feedback heartbeat: the driver sends none while it sets the controller's
        # stiffness or waits for its state, which takes seconds on a loaded machine. Nor only
        # "is a server there": a respawned driver serves again within seconds, but the goal
        # died with the old one. The goal's server is the process whose feedback publisher
        # took it; once that endpoint leaves the graph, the goal is gone.
        feedback_topic = f"{cfg.execute}/_action/feedback"

        def endpoints() -> set[bytes]:
            return {bytes(i.endpoint_gid) for i in self.node.get_publishers_info_by_topic(feedback_topic)}

        unseen = _unseen(self._execute.server_is_ready, f"{cfg.execute} (the arm driver)")

        try:
            handle = send_goal_once(
                self._execute,
                ExecuteScoop,
                goal,
                on_feedback,
                lambda f, t: self._wait(f, t, unseen),
                self.node.get_logger(),
                total_s=GOAL_ANSWER_TIMEOUT,
            )
        except _ServerGone as why:
            raise StageError(MissionCode.EXECUTION_FAILED, f"scoop not executed: {why}") from None
        if handle is None:
            return ExecutionReport(
                False, False, f"{cfg.execute} did not answer the goal within {GOAL_ANSWER_TIMEOUT:g} s"
            ), -1
        if not handle.accepted:  # the driver rejects a goal only while it executes another
            return ExecutionReport(
                False, False, f"{cfg.execute} rejected the scoop goal (it is executing another)"
            ), REJECTED_BUSY
        result_future = handle.get_result_async()
        deadline = time.monotonic() + cfg.execute_timeout
        cancelled = False
        serving = endpoints()  # the driver that accepted the goal
        goal_server = _unseen(
            lambda: not serving or bool(serving & endpoints()), f"{cfg.execute} (the arm driver)"
        )
        while True:
            try:
                if self._wait(result_future, 0.2, goal_server):
                    break
            except _ServerGone as why:
                handle.cancel_goal_async()  # if the driver is alive after all, it stops and retracts
                raise StageError(MissionCode.EXECUTION_FAILED, f"scoop aborted: {why}") from None
            if not cancelled and self.should_cancel():
                handle.cancel_goal_async()
                cancelled = True
                deadline = time.monotonic() + 30.0
            if time.monotonic() > deadline:
                if not cancelled:
                    handle.cancel_goal_async()
                return ExecutionReport(
                    False, True, f"{cfg.execute} did not finish within {cfg.execute_timeout:g} s"
                ), -1
        if result_future.result().status == GoalStatus.STATUS_UNKNOWN:  # followed by id: never accepted
            return ExecutionReport(
                False, False, f"{cfg.execute} holds no such goal: the scoop was not executed"
            ), -1
        res = result_future.result().result
        if cancelled:
            raise StageError(
                MissionCode.CANCELED, "cancelled during the scoop; the arm driver retracted the arm"
            )
        if res.error_code == ExecuteScoop.Result.SUCCESS:
            return ExecutionReport(True, True, ""), int(res.error_code)
        scooped = res.error_code in _EXEC_SCOOPED or res.error_code == ExecuteScoop.Result.CANCELED
        in_soil = met_the_terrain(res.error_code, phases[0])
        where = PHASE_NAMES.get(phases[0], "before any feedback")
        report = ExecutionReport(
            False, scooped, f"code {res.error_code} in {where}: {res.error_msg}", in_soil=in_soil
        )
        return report, int(res.error_code)

    def measure(self) -> float:
        req = MeasureVolume.Request()
        res = self._call(
            self._measure, req, self.config.measure_timeout, MissionCode.MEASUREMENT_FAILED, "measurement"
        )
        if res.error_code != MeasureVolume.Response.SUCCESS:
            raise StageError(
                MissionCode.MEASUREMENT_FAILED, f"measurement failed ({res.error_code}): {res.error_msg}"
            )
        return float(res.volume)

    def latest_joints(self) -> np.ndarray | None:
        """(6,) rad, the joints of the latest joint state; None before the first one."""
        msg = self._joints
        if msg is None:
            return None
        q = joints_from_joint_state(list(msg.name), list(msg.position), JOINT_NAMES)
        return None if q is None else np.asarray(q, dtype=float)

    def _current_joints(self) -> np.ndarray:
        """(6,) rad, the arm's joints from the latest joint state (waits briefly for the first)."""
        end = time.monotonic() + self.config.wait_for_server + 5.0
        while self._joints is None and time.monotonic() < end and not self.stop.is_set():
            time.sleep(0.05)
        if self._joints is None:
            raise StageError(MissionCode.EXECUTION_FAILED, f"no joint state on {self.config.joint_states}")
        q = self.latest_joints()
        if q is None:
            raise StageError(
                MissionCode.EXECUTION_FAILED, f"{self.config.joint_states} lacks the UR5e joints"
            )
        return q

    def _at_observe(self) -> bool:
        q = self._current_joints()
        return bool(np.max(np.abs(q - np.asarray(self.config.q_observe))) <= self.config.at_observe_tolerance)

    def _to_measure(self) -> None:
        """Move the scoop from where it is to the measuring pose (a slow free joint move, hard stiffness)."""
        # a scoop jammed in the soil after an abort is pulled out against the soil: twice the
        # scoop's force limit (the driver's default when the goal gives 0)
        force = 2.0 * (self.config.max_force if self.config.max_force > 0 else CELL.default_max_force)
        self._free_move(self._plan_to_measure, "move to the measuring pose", max_force=force)

    def _plan_free(self, client, what: str) -> ScoopTrajectory:
        """A slow free move from the current joints, planned by ``client`` (a PlanToMeasure service)."""
        q = self._current_joints()
        req = PlanToMeasure.Request(start_joints=[float(v) for v in q])
        res = self._call(
            client, req, self.config.plan_timeout, MissionCode.PLANNING_FAILED, what, stateless=True,
        )  # fmt: skip
        if res.error_code != PlanToMeasure.Response.SUCCESS:
            raise StageError(MissionCode.PLANNING_FAILED, f"{what} ({res.error_code}): {res.error_msg}")
        return res.trajectory

    def _free_move(self, client, what: str, max_force: float | None) -> None:
        """Plan (``client``: a PlanToMeasure service) and run a slow free move from the current
        joints (planned again from where the arm is if the driver was busy moving it)."""

        def plan() -> ScoopTrajectory:
            return self._plan_free(client, what)

        report = self._run_trajectory(plan(), ScoopAction.STIFFNESS_HARD, max_force=max_force, replan=plan)
        if not report.ok:
            raise StageError(MissionCode.EXECUTION_FAILED, f"{what}: {report.message}")

    def recover(self) -> None:
        """Move the scoop from where a dead mission node left it to the measuring pose."""
        q = self._current_joints()
        self.node.get_logger().info(
            f"resuming: the arm is at joints {np.round(q, 3).tolist()} rad; moving the scoop to the measuring pose"
        )
        self._to_measure()

    def calibrate(self) -> None:
        """Move the empty scoop to the measuring pose, then record the volume node's empty reference."""
        self._to_measure()
        res = self._call(
            self._calibrate, CalibrateEmpty.Request(), self.config.measure_timeout,
            MissionCode.MEASUREMENT_FAILED, "empty-scoop calibration",
        )  # fmt: skip
        if res.error_code != CalibrateEmpty.Response.SUCCESS:
            raise StageError(
                MissionCode.MEASUREMENT_FAILED, f"calibration failed ({res.error_code}): {res.error_msg}"
            )


class ViewMove:
    """The free move to the observing pose, run on a thread of its own, so that the mission can
    capture as soon as the arm has left the camera's view of the tray for good and score and plan
    during the rest of the move (PortConfig.early_capture).

    "For good": the arm has passed the first sample of the planned move from which no sample
    hides the tray (``CameraView.clear_from``; progress is the nearest sample ahead to the latest
    joint state), and the arm as it is now hides nothing either. The move is planned in the
    caller's thread (a planning failure raises there); a move planned again after the driver
    rejected it (RosPorts._run_trajectory) replaces the path the view is judged on.
    """

    def __init__(self, ports: RosPorts, plan: Callable[[], ScoopTrajectory], what: str) -> None:
        self._ports, self._plan, self._what = ports, plan, what
        self._lock = threading.Lock()
        self.started = time.monotonic()
        self.ended: float | None = None
        self.error: StageError | None = None
        self._done = threading.Event()
        first = self._adopt(plan())
        self._thread = threading.Thread(target=self._run, args=(first,), name="view_move", daemon=True)
        self._thread.start()

    @property
    def end_joints(self) -> np.ndarray:
        """(6,) rad: where the planned move ends (the plan of the next scoop starts there)."""
        with self._lock:
            return self._path[-1].copy()

    def _adopt(self, trajectory: ScoopTrajectory) -> ScoopTrajectory:
        path = np.asarray(trajectory.joint_positions, dtype=float).reshape(-1, 6)
        if len(path) == 0:
            raise StageError(MissionCode.PLANNING_FAILED, f"{self._what}: the planned move has no samples")
        first = self._ports.view.clear_from(path)
        with self._lock:
            self._path, self._first_clear, self._passed = path, first, 0
        return trajectory

    def _run(self, trajectory: ScoopTrajectory) -> None:
        try:
            report = self._ports._run_trajectory(
                trajectory, ScoopAction.STIFFNESS_HARD, replan=lambda: self._adopt(self._plan())
            )
            if not report.ok:
                self.error = StageError(MissionCode.EXECUTION_FAILED, f"{self._what}: {report.message}")
        except StageError as err:
            self.error = err
        except Exception as err:  # never a silent thread: the mission reports it at finish()
            # An rcl call after a signal shut the context down fails; that is no failed move.
            code = MissionCode.CANCELED if self._ports.shutting_down() else MissionCode.EXECUTION_FAILED
            self.error = StageError(code, f"{self._what}: {type(err).__name__}: {err}")
        finally:
            self.ended = time.monotonic()
            self._done.set()

    def view_is_clear(self) -> bool:
        """Whether the arm has left the camera's view of the tray for good (see the class)."""
        q = self._ports.latest_joints()
        if q is None:
            return False
        with self._lock:
            ahead = self._path[self._passed :]
            self._passed += int(np.argmin(np.max(np.abs(ahead - q), axis=1)))
            passed, first = self._passed, self._first_clear
        return passed >= first and not self._ports.view.hides(q)

    def _wait(self, until: Callable[[], bool]) -> None:
        while not self._done.wait(VIEW_POLL_S):
            if self._ports.shutting_down():
                raise StageError(MissionCode.CANCELED, "the mission node is shutting down")
            if until():
                return

    def wait_clear(self) -> None:
        """Return once the view is clear or the move ended; StageError if the move failed."""
        self._wait(self.view_is_clear)
        if self._done.is_set() and self.error is not None:
            raise self.error

    def finish(self) -> float:
        """Wait for the move's end: its duration from the start of its planning, s; StageError if it failed."""
        self._wait(lambda: False)
        if self.error is not None:
            raise self.error
        return float(self.ended - self.started)

    def join(self) -> None:
        """Wait for the move's end, whatever its outcome (a mission leaving the attempt early)."""
        try:
            self._wait(lambda: False)
        except StageError:
            pass
