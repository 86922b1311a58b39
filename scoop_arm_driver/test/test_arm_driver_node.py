"""arm_driver_node against a fake compliance controller (a separate process): stiffness is applied and
read back, a force-limit violation aborts and retracts, cancel stops the arm, a controller that
goes silent ends the goal, bad goals get codes."""

from __future__ import annotations

import os
import pathlib
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from action_msgs.msg import GoalStatus
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rcl_interfaces.srv import GetParameters

from scoop_bringup.testing import activate, call, get_result, send_goal, wait_for_action, wait_for_service
from scoop_msgs.action import ExecuteScoop
from scoop_msgs.msg import ScoopAction, ScoopTrajectory

pytestmark = pytest.mark.graph
FAKE = pathlib.Path(__file__).with_name("fake_compliance_controller.py")
START = np.array([0.25, 0.35, 0.10, 0.0, 0.0, 0.0, 1.0])
R = ExecuteScoop.Result
STIFF = [f"stiffness.{k}_{a}" for k in ("trans", "rot") for a in "xyz"]
ACCEPT_TIMEOUT = 10.0  # s, the driver answers a goal at once (its executor never blocks)
# s, the driver's current_pose watchdog in the tests that are not about it: on a loaded 2-core
# machine the fake controller's process can be descheduled for longer than the default 0.5 s
STATE_TIMEOUT = 2.0


def _dip(depth: float, duration: float, period: float = 0.01) -> ScoopTrajectory:
    """Down by ``depth`` and back up, smoothly, over ``duration`` s (phases: penetrate then lift)."""
    t = np.arange(0.0, duration + 1e-9, period)
    z = START[2] - depth * np.sin(np.pi * t / duration) ** 2
    poses = np.repeat(START[None], t.size, axis=0)
    poses[:, 2] = z
    msg = ScoopTrajectory()
    msg.header.frame_id, msg.tool_frame = "base_link", "scoop_tip"
    msg.time_from_start = t.tolist()
    msg.tool_poses = poses.ravel().tolist()
    msg.phase = bytes(np.where(t < duration / 2, 1, 4).astype(np.uint8))
    return msg


def _send(client, goal: ExecuteScoop.Goal, feedback_callback=None):
    """Send a goal; the driver must answer within ACCEPT_TIMEOUT.

    Sent once more, with the same goal id, if no answer comes: on a loaded machine Fast DDS can
    drop a service response whose writer has not yet matched the just-discovered client's
    reader (rclpy's action server then logs "Failed to send goal response"). The copy never
    runs the scoop twice (scoop_node.goals.send_goal_once: a copy of a goal that runs is
    refused and followed by its id; CI once saw a new goal id run it again). A driver that is
    slow to accept fails both tries.
    """
    return send_goal(client, goal, ACCEPT_TIMEOUT, feedback_callback, resend=1)


def _goal(traj: ScoopTrajectory, stiffness: int, max_force: float = 0.0) -> ExecuteScoop.Goal:
    return ExecuteScoop.Goal(
        trajectory=traj, stiffness=stiffness, max_force=max_force, max_tracking_error=0.0
    )


class PoseLog:
    """Records the controller's measured poses (time, z)."""

    def __init__(self, node) -> None:
        self.rows: list[tuple[float, float]] = []
        self._lock = threading.Lock()
        self.sub = node.create_subscription(
            PoseStamped, "/cartesian_compliance_controller/current_pose", self._on, 50
        )

    def _on(self, msg: PoseStamped) -> None:
        with self._lock:
            self.rows.append((time.monotonic(), msg.pose.position.z))

    def since(self, t0: float) -> np.ndarray:
        with self._lock:
            return np.array([z for t, z in self.rows if t >= t0])

    def now(self, timeout: float = 5.0) -> float:
        """z of the first pose received from now on (a loaded machine may deliver none for a while)."""
        t0 = time.monotonic()
        while True:
            with self._lock:
                if self.rows and self.rows[-1][0] >= t0:
                    return self.rows[-1][1]
            if time.monotonic() - t0 > timeout:
                raise TimeoutError(f"no current_pose within {timeout} s")
            time.sleep(0.01)

    def settled(self, tol: float = 1e-3, window: float = 0.5, timeout: float = 10.0) -> float:
        """z once two poses ``window`` s apart differ by less than ``tol`` (a compliant arm
        creeps to its target, and a loaded machine runs the simulation slower)."""
        t0 = time.monotonic()
        z = self.now()
        while time.monotonic() - t0 < timeout:
            time.sleep(window)
            z_next = self.now()
            if abs(z_next - z) < tol:
                return z_next
            z = z_next
        raise TimeoutError(f"the arm did not come to rest within {timeout} s")

    def reaches(self, z: float, timeout: float = 5.0) -> float:
        """The highest z received within ``timeout`` s, returning as soon as one is above ``z``:
        the driver reports a retraction once it has streamed it, and the compliant controller
        follows the targets with a lag that a loaded machine stretches (CI: 0.078 of 0.08 m up
        0.5 s after the result)."""
        end = time.monotonic() + timeout
        highest = -np.inf
        while True:
            highest = max(highest, self.now())
            if highest > z or time.monotonic() > end:
                return highest


@pytest.fixture
def controller(ros_domain_id, request):
    params = getattr(request, "param", {})
    args = [sys.executable, str(FAKE), "--ros-args"]
    for k, v in params.items():
        args += ["-p", f"{k}:={v}"]
    proc = subprocess.Popen(args, env=dict(os.environ), stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    yield proc
    proc.terminate()
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout=10)


def _lifecycle_driver(graph, ros_node):
    """The driver (unconfigured) with the retraction and timeouts these tests measure, and its
    action client."""
    g = graph.start(
        [
            {
                "package": "scoop_arm_driver",
                "executable": "arm_driver_node",
                "name": "scoop_arm_driver",
                "parameters": [
                    {
                        "retract_height": 0.1,
                        "retract_speed": 0.2,
                        "settle_time": 1.0,
                        "state_timeout": STATE_TIMEOUT,
                    }
                ],
            }
        ]
    )
    return g, wait_for_action(ros_node, ExecuteScoop, "/scoop_arm_driver/execute_scoop", timeout=60)


@pytest.fixture
def driver(graph, ros_node, controller):
    g, client = _lifecycle_driver(graph, ros_node)
    activate(ros_node)  # a lifecycle node: it executes nothing until activated
    params = wait_for_service(ros_node, GetParameters, "/cartesian_compliance_controller/get_parameters", 60)
    return g, client, params


def _stiffness(ros_node, params) -> list[float]:
    return [v.double_value for v in call(params, GetParameters.Request(names=STIFF), 30).values]


@pytest.mark.parametrize("controller", [{"contact_z": 0.08}], indirect=True)
def test_soft_and_hard_stiffness_are_applied(driver, ros_node) -> None:
    g, client, params = driver
    assert _stiffness(ros_node, params) == [500.0] * 3 + [10.0] * 3  # the fake's own defaults
    peaks = {}
    for level, expected in [
        (ScoopAction.STIFFNESS_SOFT, [250.0] * 3 + [6.0] * 3),
        (ScoopAction.STIFFNESS_HARD, [750.0] * 3 + [20.0] * 3),
    ]:
        feedback = []
        handle = _send(client, _goal(_dip(0.05, 1.5), level), feedback_callback=feedback.append)
        assert handle.accepted
        res = get_result(handle, 60)
        assert res.status == GoalStatus.STATUS_SUCCEEDED and res.result.error_code == R.SUCCESS, (
            res.result.error_msg
        )
        assert _stiffness(ros_node, params) == expected  # read back from the controller
        peaks[level] = res.result.peak_force
        assert feedback and max(f.feedback.progress for f in feedback) > 0.5
        assert {f.feedback.phase for f in feedback} <= {1, 4}
    # The 3 cm dip below the contact: a hard arm presses harder than a soft one (k k_c / (k + k_c)).
    assert peaks[ScoopAction.STIFFNESS_HARD] > 2.0 * peaks[ScoopAction.STIFFNESS_SOFT] > 0.0
    assert g.alive("scoop_arm_driver")


@pytest.mark.parametrize("controller", [{"contact_z": 0.09, "contact_stiffness": 20000.0}], indirect=True)
def test_force_limit_aborts_and_retracts(driver, ros_node) -> None:
    _, client, _ = driver
    log = PoseLog(ros_node)
    t0 = time.monotonic()
    handle = _send(client, _goal(_dip(0.06, 3.0), ScoopAction.STIFFNESS_HARD, max_force=15.0))
    res = get_result(handle, 60)
    assert res.status == GoalStatus.STATUS_ABORTED
    assert res.result.error_code == R.FORCE_LIMIT and "retracted" in res.result.error_msg
    assert res.result.peak_force > 15.0
    z = log.since(t0)
    z_low = z.min()
    assert log.reaches(z_low + 0.09) > z_low + 0.09  # retracted 0.1 m up from where it stopped
    assert z_low > START[2] - 0.03  # stopped well before the trajectory's bottom (0.04 m)


@pytest.mark.parametrize(
    "controller",
    [{"contact_z": 0.09, "contact_stiffness": 20000.0, "hold_z": START[2] - 0.005}],
    indirect=True,
)
def test_a_retraction_the_terrain_holds_back_is_reported(driver, ros_node) -> None:
    """The tool cannot rise above 5 mm below the start (held in the terrain): after the force
    limit the retraction streams 0.1 m up and waits settle_time, and the result says the arm
    stopped short instead of "the arm was retracted" (the mission must not take it as free)."""
    _, client, _ = driver
    log = PoseLog(ros_node)
    t0 = time.monotonic()
    res = get_result(_send(client, _goal(_dip(0.06, 3.0), ScoopAction.STIFFNESS_HARD, max_force=15.0)), 60)
    assert res.result.error_code == R.FORCE_LIMIT, res.result.error_msg
    assert "the retraction was held back" in res.result.error_msg, res.result.error_msg
    assert "the arm was retracted" not in res.result.error_msg
    z_low = log.since(t0).min()
    short = float(res.result.error_msg.split("stopped ")[1].split(" m short")[0])
    assert short == pytest.approx(z_low + 0.1 - (START[2] - 0.005), abs=0.01)


def test_cancel_retracts_and_stops_the_arm(driver, ros_node) -> None:
    _, client, _ = driver
    log = PoseLog(ros_node)
    handle = _send(client, _goal(_dip(0.08, 8.0), ScoopAction.STIFFNESS_SOFT))
    time.sleep(2.0)
    z_cancel = log.now()
    handle.cancel_goal_async()
    res = get_result(handle, 60)
    assert res.status == GoalStatus.STATUS_CANCELED and res.result.error_code == R.CANCELED
    assert res.result.duration < 6.0
    before = log.settled()  # the soft arm creeps up to the retract's end, then rests
    time.sleep(1.0)
    after = log.now()
    assert abs(after - before) < 1e-3  # the arm stays where the retract left it
    assert after == pytest.approx(z_cancel + 0.1, abs=0.02)  # not back on the cancelled dip


def test_a_controller_that_goes_silent_while_streaming_ends_the_goal(driver, controller, ros_node) -> None:
    _, client, _ = driver
    handle = _send(client, _goal(_dip(0.08, 8.0), ScoopAction.STIFFNESS_SOFT))
    time.sleep(1.5)
    controller.terminate()  # no more current_pose
    t_silent = time.monotonic()
    res = get_result(handle, 60)
    assert res.status == GoalStatus.STATUS_ABORTED
    # the fake process is the controller and the F/T broadcaster: whichever stream the driver
    # finds stale first is named (on a loaded machine the last wrench may come before the last pose)
    assert res.result.error_code in (R.CONTROLLER_UNAVAILABLE, R.FORCE_SENSOR_UNAVAILABLE)
    assert "while streaming" in res.result.error_msg, res.result.error_msg
    if res.result.error_code == R.FORCE_SENSOR_UNAVAILABLE:
        # a lost wrench retracts, but with the pose gone too nothing follows the retraction: it
        # is given up (CI: waiting out the dead controller's parameter service took 3 s more)
        assert "retraction was given up" in res.result.error_msg, res.result.error_msg
    # the watchdog (state_timeout) ended it, not the end of the 8 s trajectory
    assert time.monotonic() - t_silent < STATE_TIMEOUT + 3.0


@pytest.mark.parametrize("controller", [{"publish_wrench": False}], indirect=True)
def test_without_a_wrench_no_scoop_runs(driver, ros_node) -> None:
    """No F/T stream: the goal is refused before the arm moves (never a scoop without its force limit)."""
    _, client, _ = driver
    log = PoseLog(ros_node)
    z0 = log.now()
    res = get_result(_send(client, _goal(_dip(0.02, 1.0), ScoopAction.STIFFNESS_HARD)), 60)
    assert res.status == GoalStatus.STATUS_ABORTED
    assert res.result.error_code == R.FORCE_SENSOR_UNAVAILABLE
    assert "/force_torque_sensor_broadcaster/wrench" in res.result.error_msg
    assert abs(log.now() - z0) < 1e-3  # the arm never moved


@pytest.mark.parametrize("controller", [{"wrench_for": 1.0}], indirect=True)
def test_a_wrench_that_stops_mid_scoop_aborts_and_retracts(driver, ros_node) -> None:
    _, client, _ = driver
    log = PoseLog(ros_node)
    t0 = time.monotonic()
    res = get_result(_send(client, _goal(_dip(0.08, 8.0), ScoopAction.STIFFNESS_SOFT)), 60)
    assert res.status == GoalStatus.STATUS_ABORTED
    assert res.result.error_code == R.FORCE_SENSOR_UNAVAILABLE and "while streaming" in res.result.error_msg
    assert "retracted" in res.result.error_msg and res.result.duration < 8.0
    z_low = log.since(t0).min()
    assert log.reaches(z_low + 0.08) > z_low + 0.08  # retracted up from where it stopped


class WrenchLog:
    """Records when the fake controller's wrench messages arrive (monotonic s)."""

    def __init__(self, node) -> None:
        self.stamps: list[float] = []
        self.sub = node.create_subscription(
            WrenchStamped,
            "/force_torque_sensor_broadcaster/wrench",
            lambda _m: self.stamps.append(time.monotonic()),
            50,
        )

    def last_after_it_stops(self, quiet: float = 0.8, timeout: float = 30.0) -> float:
        """The last wrench's arrival, once none came for ``quiet`` s after one did."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            time.sleep(0.05)
            if self.stamps and time.monotonic() - self.stamps[-1] > quiet:
                return self.stamps[-1]
        raise TimeoutError(f"the fake controller's wrench did not stop within {timeout} s")


@pytest.mark.parametrize("controller", [{"wrench_for": 1.0}], indirect=True)
def test_a_retraction_with_nothing_to_follow_it_is_given_up(driver, controller, ros_node) -> None:
    """The wrench stops, then the whole controller: the lost wrench aborts and retracts, and the
    retraction ends once current_pose is state_timeout old, saying so (it waited out the dead
    controller's parameter service, controller_timeout 3 s, then streamed 0.1 m to nobody)."""
    _, client, _ = driver
    wrenches = WrenchLog(ros_node)
    handle = _send(client, _goal(_dip(0.08, 8.0), ScoopAction.STIFFNESS_SOFT))
    # The wrench stops 1 s after the first target; the pose goes on. The controller dies 1 s
    # after the last wrench, so the wrench ages past state_timeout 1 s before the pose does,
    # however late a loaded machine delivered the first target (CI: a fixed 1.5 s after the
    # goal was once too early, and the pose aged out first).
    last_wrench = wrenches.last_after_it_stops()
    time.sleep(max(0.0, last_wrench + 1.0 - time.monotonic()))
    controller.terminate()
    t_silent = time.monotonic()
    res = get_result(handle, 60)
    assert res.result.error_code == R.FORCE_SENSOR_UNAVAILABLE, res.result.error_msg
    assert "retraction was given up" in res.result.error_msg, res.result.error_msg
    assert time.monotonic() - t_silent < STATE_TIMEOUT + 2.5


def _approach_dip(depth: float, duration: float) -> ScoopTrajectory:
    """``_dip`` whose first half is labelled APPROACH (it starts in free space, as a scoop does)."""
    msg = _dip(depth, duration)
    phase = np.frombuffer(bytes(msg.phase), dtype=np.uint8).copy()
    phase[: phase.size // 4] = ScoopTrajectory.PHASE_APPROACH
    msg.phase = bytes(phase)
    return msg


@pytest.mark.parametrize("controller", [{"zero_fails": True}], indirect=True)
def test_a_scoop_from_free_space_zeroes_the_sensor_first(driver, ros_node) -> None:
    """The zeroing service is called before a scoop that starts in free space; if it fails the goal
    is refused, while a move that starts in the soil (no APPROACH) is not zeroed and runs."""
    _, client, _ = driver
    res = get_result(_send(client, _goal(_approach_dip(0.02, 1.0), ScoopAction.STIFFNESS_HARD)), 60)
    assert res.result.error_code == R.FORCE_SENSOR_UNAVAILABLE and "zeroing" in res.result.error_msg
    res = get_result(_send(client, _goal(_dip(0.02, 1.0), ScoopAction.STIFFNESS_HARD)), 60)
    assert res.result.error_code == R.SUCCESS, res.result.error_msg


def test_bad_goals_get_codes_and_the_driver_keeps_serving(driver, ros_node) -> None:
    g, client, _ = driver
    bad = _dip(0.02, 1.0)
    bad.header.frame_id = "tray"
    res = get_result(_send(client, _goal(bad, ScoopAction.STIFFNESS_SOFT)), 30)
    assert res.result.error_code == R.INVALID_TRAJECTORY and "base frame" in res.result.error_msg
    far = _dip(0.02, 1.0)
    poses = np.asarray(far.tool_poses).reshape(-1, 7)
    poses[:, 0] += 0.3
    far.tool_poses = poses.ravel().tolist()
    res = get_result(_send(client, _goal(far, ScoopAction.STIFFNESS_SOFT)), 30)
    assert res.result.error_code == R.INVALID_TRAJECTORY and "starts 0.300 m" in res.result.error_msg
    res = get_result(_send(client, _goal(_dip(0.02, 1.0), 5)), 30)
    assert res.result.error_code == R.INVALID_TRAJECTORY and "STIFFNESS_SOFT" in res.result.error_msg
    res = get_result(_send(client, _goal(_dip(0.02, 1.0), ScoopAction.STIFFNESS_HARD)), 30)
    assert res.result.error_code == R.SUCCESS
    assert g.alive("scoop_arm_driver")


def test_without_a_controller_the_goal_says_so(graph, ros_node) -> None:
    graph.start(
        [
            {
                "package": "scoop_arm_driver",
                "executable": "arm_driver_node",
                "name": "scoop_arm_driver",
                "parameters": [{"controller_timeout": 0.5}],
            }
        ]
    )
    client = wait_for_action(ros_node, ExecuteScoop, "/scoop_arm_driver/execute_scoop", timeout=60)
    activate(ros_node)  # a lifecycle node: it executes nothing until activated
    res = get_result(_send(client, _goal(_dip(0.02, 1.0), ScoopAction.STIFFNESS_SOFT)), 30)
    assert res.result.error_code == R.CONTROLLER_UNAVAILABLE and "current_pose" in res.result.error_msg


def test_with_use_sim_time_the_scoop_runs_on_the_simulators_clock(graph, ros_node, controller) -> None:
    """A simulator running at a quarter of real time stretches the stream four-fold (the target
    keeps pace with the simulated arm); a /clock that stops holds the stream until it goes on."""
    from builtin_interfaces.msg import Time
    from rosgraph_msgs.msg import Clock

    graph.start(
        [
            {
                "package": "scoop_arm_driver",
                "executable": "arm_driver_node",
                "name": "scoop_arm_driver",
                "parameters": [{"use_sim_time": True, "settle_time": 0.2, "state_timeout": STATE_TIMEOUT}],
            }
        ]
    )
    client = wait_for_action(ros_node, ExecuteScoop, "/scoop_arm_driver/execute_scoop", timeout=60)
    activate(ros_node)  # a lifecycle node: it executes nothing until activated
    pub = ros_node.create_publisher(Clock, "/clock", 10)
    running = threading.Event()
    stop = threading.Event()

    def tick() -> None:
        t_sim, last = 0.0, time.monotonic()
        while not stop.wait(0.01):
            now = time.monotonic()
            if running.is_set():
                t_sim += 0.25 * (now - last)  # a quarter of real time
            last = now
            ns = int(t_sim * 1e9)
            pub.publish(Clock(clock=Time(sec=ns // 10**9, nanosec=ns % 10**9)))

    thread = threading.Thread(target=tick, daemon=True)
    thread.start()
    try:
        running.set()
        t0 = time.monotonic()
        res = get_result(_send(client, _goal(_dip(0.02, 1.0), ScoopAction.STIFFNESS_HARD)), 60)
        took = time.monotonic() - t0
        assert res.result.error_code == R.SUCCESS, res.result.error_msg
        assert took > 3.0, (
            f"a 1 s dip at a quarter of real time took {took:.1f} s"
        )  # 1 s of wall time on the wall clock
        # the simulator stops stepping for 3 s mid-scoop (/clock stands still, the controller
        # still answers): the stream holds, then finishes once /clock goes on
        handle = _send(client, _goal(_dip(0.02, 1.0), ScoopAction.STIFFNESS_HARD))
        time.sleep(1.0)
        running.clear()
        time.sleep(3.0)
        assert not handle.get_result_async().done()  # held, not aborted and not finished
        running.set()
        res = get_result(handle, 60)
        assert res.result.error_code == R.SUCCESS, res.result.error_msg
        # a starved simulator: /clock and the controller's pose and wrench stop together for
        # 3 s (longer than state_timeout): the states are as old as the clock's stall, so the
        # stream holds instead of calling the controller lost, and finishes afterwards; /clock
        # comes back 0.5 s before the first new pose (CI: the pose lagged the clock)
        handle = _send(client, _goal(_dip(0.02, 1.0), ScoopAction.STIFFNESS_HARD))
        time.sleep(1.0)
        running.clear()
        controller.send_signal(signal.SIGSTOP)
        try:
            time.sleep(STATE_TIMEOUT + 1.0)
            assert not handle.get_result_async().done()  # held, not aborted
            running.set()
            time.sleep(0.5)
        finally:
            controller.send_signal(signal.SIGCONT)
        res = get_result(handle, 60)
        assert res.result.error_code == R.SUCCESS, res.result.error_msg
    finally:
        stop.set()
        thread.join()


# -- the lifecycle -------------------------------------------------------------------------------
class TargetLog:
    """Records the target_frame messages the controller receives (their stamps, wall s, and z)."""

    def __init__(self, node) -> None:
        self.rows: list[tuple[float, float]] = []
        self._lock = threading.Lock()
        self._last_arrival = time.monotonic()
        # deep enough for a whole 8 s scoop at 100 Hz: the test's Python executor, also taking
        # the controller's poses, can fall a second behind the stream on a loaded machine
        self.sub = node.create_subscription(
            PoseStamped, "/cartesian_compliance_controller/target_frame", self._on, 1000
        )

    def _on(self, msg: PoseStamped) -> None:
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec  # the driver's wall clock
        with self._lock:
            self.rows.append((stamp, msg.pose.position.z))
            self._last_arrival = time.monotonic()

    def wait_quiet(self, quiet: float = 0.5, timeout: float = 20.0) -> None:
        """Wait until no target arrived for ``quiet`` s: every target sent has been taken."""
        end = time.monotonic() + timeout
        while time.monotonic() - self._last_arrival < quiet:
            assert time.monotonic() < end, f"targets still arriving after {timeout} s"
            time.sleep(0.05)

    def since(self, t0: float) -> np.ndarray:
        """z of the targets stamped at or after ``t0`` (wall s, time.time())."""
        with self._lock:
            return np.array([z for t, z in self.rows if t >= t0])


def _change_state(ros_node, transition: int) -> bool:
    from lifecycle_msgs.srv import ChangeState

    client = wait_for_service(ros_node, ChangeState, "/scoop_arm_driver/change_state", 60)
    request = ChangeState.Request()
    request.transition.id = transition
    try:
        return call(client, request, 60).success
    finally:
        ros_node.destroy_client(client)


def test_the_driver_commands_nothing_until_activated_and_retracts_when_deactivated(
    graph, ros_node, controller
):
    """A lifecycle node: unconfigured and inactive it publishes no target and answers a goal with
    NOT_ACTIVE; active, a scoop runs; deactivated mid-scoop it stops, retracts and only then
    reports inactive, after which the controller gets nothing more; get_state says each state."""
    from lifecycle_msgs.msg import Transition

    from scoop_bringup.testing import lifecycle_state

    g, client = _lifecycle_driver(graph, ros_node)
    targets = TargetLog(ros_node)
    log = PoseLog(ros_node)
    assert lifecycle_state(ros_node) == "unconfigured"
    assert not _change_state(ros_node, Transition.TRANSITION_ACTIVATE)  # not from unconfigured: refused
    assert lifecycle_state(ros_node) == "unconfigured"
    for state, move in (("unconfigured", Transition.TRANSITION_CONFIGURE), ("inactive", None)):
        res = get_result(_send(client, _goal(_dip(0.02, 1.0), ScoopAction.STIFFNESS_HARD)), 30)
        assert res.status == GoalStatus.STATUS_ABORTED and res.result.error_code == R.NOT_ACTIVE
        assert f"is {state} (lifecycle)" in res.result.error_msg and "nothing moved" in res.result.error_msg
        if move is not None:
            assert _change_state(ros_node, move)
            assert lifecycle_state(ros_node) == "inactive"
    time.sleep(0.5)
    assert targets.since(0.0).size == 0, "the driver published targets before it was activated"

    assert activate(ros_node) == ["inactive", "activate", "active"]
    assert lifecycle_state(ros_node) == "active"
    res = get_result(_send(client, _goal(_dip(0.02, 1.0), ScoopAction.STIFFNESS_HARD)), 60)
    assert res.result.error_code == R.SUCCESS, res.result.error_msg
    targets.wait_quiet()
    assert targets.since(0.0).size > 50

    handle = _send(client, _goal(_dip(0.08, 8.0), ScoopAction.STIFFNESS_SOFT))
    time.sleep(2.0)  # on the way down (the dip's bottom is at 4 s)
    t_request = time.time()
    assert _change_state(ros_node, Transition.TRANSITION_DEACTIVATE)  # answered once retracted
    t_answer = time.time()
    res = get_result(handle, 30)
    assert res.status == GoalStatus.STATUS_ABORTED and res.result.error_code == R.DEACTIVATED
    assert "deactivated mid-scoop" in res.result.error_msg and "the arm was retracted" in res.result.error_msg
    assert res.result.duration < 7.0  # stopped, not run to the end of the 8 s dip
    assert lifecycle_state(ros_node) == "inactive"
    targets.wait_quiet()  # every target sent has arrived (a loaded machine delivers late)
    # the targets since the request: the scoop's last ones down to where it stopped, then the
    # retraction 0.1 m straight up from the measured pose there
    retract = targets.since(t_request)
    assert retract.size > 10 and retract.max() - retract.min() == pytest.approx(0.1, abs=0.02)
    assert log.now() == pytest.approx(retract.max(), abs=0.01)  # the arm followed it
    assert targets.since(t_answer).size == 0, "targets sent after the driver reported inactive"
    res = get_result(_send(client, _goal(_dip(0.02, 1.0), ScoopAction.STIFFNESS_HARD)), 30)
    assert res.result.error_code == R.NOT_ACTIVE and "is inactive" in res.result.error_msg
    assert g.alive("scoop_arm_driver")


def test_the_graphs_lifecycle_manager_activates_the_driver_and_again_after_a_respawn(graph, ros_node):
    """scoop_lifecycle (lifecycle_node) brings the driver up at start and a new process of it
    again; a driver deactivated on purpose stays inactive. The one-shot command reports states
    and exits 3 for a node that is not there."""
    from lifecycle_msgs.msg import Transition

    from scoop_bringup.testing import lifecycle_state

    g = graph.start(
        [
            {"package": "scoop_arm_driver", "executable": "arm_driver_node", "name": "scoop_arm_driver"},
            {
                "package": "scoop_bringup",
                "executable": "lifecycle_node",
                "name": "scoop_lifecycle",
                "parameters": [{"node_names": ["/scoop_arm_driver"], "poll_period": 0.2}],
            },
        ]
    )

    def wait_state(wanted: str, timeout: float = 60.0) -> None:
        end = time.monotonic() + timeout
        while (state := lifecycle_state(ros_node)) != wanted:
            assert time.monotonic() < end, f"the driver stayed {state}, not {wanted}"
            time.sleep(0.2)

    wait_state("active")
    assert _change_state(ros_node, Transition.TRANSITION_DEACTIVATE)
    time.sleep(2.0)  # ten looks of the manager
    assert lifecycle_state(ros_node) == "inactive", "the manager undid a deliberate deactivation"
    g.restart("scoop_arm_driver")  # a new process, unconfigured: the manager brings it up
    wait_state("active")
    assert "a new process serves it" in g.output("scoop_lifecycle")
    cli = subprocess.run(
        ["scoop_lifecycle", "--state", "/scoop_arm_driver", "--timeout", "30"],
        env=dict(os.environ), capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert cli.returncode == 0 and cli.stdout.strip() == "/scoop_arm_driver: active", cli
    cli = subprocess.run(
        ["scoop_lifecycle", "--activate", "/nobody_here", "--timeout", "1"],
        env=dict(os.environ), capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert cli.returncode == 3 and "/nobody_here: no /nobody_here/get_state" in cli.stdout, cli
    assert g.alive("scoop_lifecycle")


def test_a_one_shot_scoop_lifecycle_entry_activates_the_driver_and_its_exit_ends_no_graph(graph, ros_node):
    """The command as a graph entry (non-required, no respawn): it activates the driver and exits
    0; the supervisor reports the exit and the graph goes on (only a required node ends it)."""
    from scoop_bringup.testing import lifecycle_state

    g = graph.start(
        [
            {"package": "scoop_arm_driver", "executable": "arm_driver_node", "name": "scoop_arm_driver",
             "required": True},
            {"package": "scoop_bringup", "executable": "scoop_lifecycle", "name": "scoop_lifecycle_once",
             "arguments": ["--activate", "/scoop_arm_driver", "--timeout", "60"]},
        ]
    )  # fmt: skip
    ended: list[int] = []
    g.supervisor.watch(on_exit=ended.append)
    assert g.wait_exit("scoop_lifecycle_once", timeout=120) == 0, g.output("scoop_lifecycle_once")
    assert "/scoop_arm_driver: unconfigured -> configure -> inactive -> activate -> active" in g.output(
        "scoop_lifecycle_once"
    )
    assert lifecycle_state(ros_node) == "active"
    time.sleep(1.0)  # five looks of the supervisor
    assert not ended and g.alive("scoop_arm_driver")
