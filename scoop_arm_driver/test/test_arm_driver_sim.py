"""arm_driver_node drives the simulator (scoop_sim's sim_node) through the compliance-controller interface.

The graph is the lander's motion stack on the simulated cell: sim_node (UR5e, tray, soil,
``/cartesian_compliance_controller``), trajectory_node (plans from ``/joint_states``) and
arm_driver_node. On a flat sand terrain:

- a soft and then a hard scoop run from wherever the arm is to the measuring pose: while the
  scoop is in the soil the controller's stiffness parameters read back as the goal's (250 N/m
  and 6 Nm/rad soft, 750 and 20 hard), the arm ends at cell.T_tray_measure, and the
  simulator's ground truth says sand was collected;
- a tiny force limit aborts the scoop in the soil with FORCE_LIMIT and the arm retracts up;
- a cancel ends the goal CANCELED and the arm then stays where the retract left it.
"""

from __future__ import annotations

import math
import pathlib
import threading
import time

import numpy as np
import pytest
import yaml
from action_msgs.msg import GoalStatus
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.srv import GetParameters
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from scoop_bringup.testing import (
    activate,
    activate_compliance_controller,
    call,
    get_result,
    send_goal,
    wait_for_action,
    wait_for_service,
)
from scoop_description.transforms import matrix_from_pose7, rotation_angle
from scoop_msgs.action import ExecuteScoop
from scoop_msgs.msg import ScoopAction, ScoopGroundTruth, ScoopTrajectory
from scoop_msgs.srv import PlanScoopTrajectory, ResetTerrain
from scoop_planner.cell_geometry import CellGeometry

pytestmark = [pytest.mark.graph, pytest.mark.slow]
R = ExecuteScoop.Result
STIFF = [f"stiffness.{k}_{a}" for k in ("trans", "rot") for a in "xyz"]
CELL_YAML = pathlib.Path(__file__).resolve().parents[2] / "scoop_description" / "config" / "cell.yaml"
_P = yaml.safe_load(CELL_YAML.read_text())["/**"]["ros__parameters"]
CELL = CellGeometry.from_pose_vectors(
    _P["cell.T_tray_base"],
    _P["cell.T_flange_tip"],
    _P["cell.T_tray_measure"],
    _P["tray.size"],
    _P["scoop.width"],
)
SURFACE_Z = 0.10  # m, the flat terrain's fill level
FLAT_SAND = "{composition: single, materials: [Sand], base_height: 0.10, features: []}"
LATCHED = QoSProfile(
    depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)


def _start(graph, ros_node):
    graph.start(
        [
            {
                "package": "scoop_sim",
                "executable": "sim_node",
                "name": "scoop_sim",
                "parameters": [
                    "package://scoop_description/config/cell.yaml",
                    "package://scoop_sim/config/sim.yaml",
                    {"camera_rate": 0.0},
                ],
            },
            {
                "package": "scoop_planner",
                "executable": "trajectory_node",
                "name": "scoop_trajectory",
                # a loaded machine may match the simulator's /joint_states late after start-up
                "parameters": [
                    "package://scoop_description/config/cell.yaml",
                    {"joint_states_timeout": 15.0},
                ],
            },
            {
                "package": "scoop_arm_driver",
                "executable": "arm_driver_node",
                "name": "scoop_arm_driver",
                # the simulator shares 2 CPU cores with the graph: allow slow state updates, and
                # stream on its /clock (it runs slower than real time when the machine is loaded)
                "parameters": [
                    "package://scoop_description/config/cell.yaml",
                    {"state_timeout": 2.0, "use_sim_time": True},
                ],
            },
        ]
    )
    reset = wait_for_service(ros_node, ResetTerrain, "/scoop_sim/reset_terrain", timeout=120)
    res = call(reset, ResetTerrain.Request(seed=3, spec_yaml=FLAT_SAND), 60)
    assert res.error_code == ResetTerrain.Response.SUCCESS, res.error_msg
    activate_compliance_controller(ros_node)  # loaded inactive, as on the real cell
    plan = wait_for_service(ros_node, PlanScoopTrajectory, "/scoop_trajectory/plan", timeout=120)
    execute = wait_for_action(ros_node, ExecuteScoop, "/scoop_arm_driver/execute_scoop", timeout=120)
    activate(ros_node)  # a lifecycle node: it executes nothing until activated
    params = wait_for_service(ros_node, GetParameters, "/cartesian_compliance_controller/get_parameters", 60)
    return plan, execute, params


def _plan(plan_client, x: float, y: float, yaw: float, depth: float, stiffness: int) -> ScoopTrajectory:
    """Plan from the arm's current joints (start_joints empty: trajectory_node reads /joint_states)."""
    req = PlanScoopTrajectory.Request(surface_z=SURFACE_Z)
    req.action = ScoopAction(x=x, y=y, yaw=yaw, depth=depth, stiffness=stiffness)
    res = call(plan_client, req, 60)
    assert res.error_code == PlanScoopTrajectory.Response.SUCCESS, res.error_msg
    return res.trajectory


class Watch:
    """The controller's measured poses (wall arrival, stamp on the simulator's clock, pose) and
    the driver's latest feedback."""

    def __init__(self, node) -> None:
        self._lock = threading.Lock()
        self.poses: list[tuple[float, float, np.ndarray]] = []
        self.phase = -1
        node.create_subscription(PoseStamped, "/cartesian_compliance_controller/current_pose", self._on, 50)

    def _on(self, msg: PoseStamped) -> None:
        p, o = msg.pose.position, msg.pose.orientation
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        with self._lock:
            self.poses.append((time.monotonic(), stamp, np.array([p.x, p.y, p.z, o.x, o.y, o.z, o.w])))

    def on_feedback(self, fb) -> None:
        self.phase = int(fb.feedback.phase)

    def latest(self) -> np.ndarray:
        return self.latest_stamped()[1]

    def latest_stamped(self) -> tuple[float, np.ndarray]:
        """(stamp, pose) of the latest current_pose, which must have arrived within 1 s."""
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:
            with self._lock:
                if self.poses and time.monotonic() - self.poses[-1][0] < 1.0:
                    return self.poses[-1][1], self.poses[-1][2].copy()
            time.sleep(0.05)
        raise TimeoutError("no recent current_pose from the simulator")

    def settled(self, window: float = 0.5, timeout: float = 20.0) -> tuple[float, np.ndarray]:
        """(stamp, pose) once the arm moved less than 1 mm and 0.2 deg over `window` s of the
        simulator's clock; raises TimeoutError after `timeout` wall s. The clock is the poses'
        stamps: a loaded machine runs the simulator slower than real time and in bursts, so a
        wall-clock window may hold no simulated motion at all."""
        deadline = time.monotonic() + timeout
        moved = math.inf
        while time.monotonic() <= deadline:
            with self._lock:
                last_stamp, last = (self.poses[-1][1], self.poses[-1][2]) if self.poses else (None, None)
                old = [q for _, st, q in self.poses if last_stamp is not None and st <= last_stamp - window]
            if old:
                a, b = matrix_from_pose7(old[-1]), matrix_from_pose7(last)
                moved = float(np.linalg.norm(a[:3, 3] - b[:3, 3]))
                if moved < 1e-3 and rotation_angle(a[:3, :3], b[:3, :3]) < math.radians(0.2):
                    return last_stamp, last.copy()
            time.sleep(0.1)
        raise TimeoutError(
            f"the arm did not come to rest within {timeout} s: {moved * 1e3:.1f} mm in the last {window} s"
        )

    def after(self, stamp: float, timeout: float = 20.0) -> np.ndarray:
        """The first pose stamped at least `stamp` (the simulator's clock)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() <= deadline:
            with self._lock:
                later = [q for _, st, q in self.poses if st >= stamp]
            if later:
                return later[0].copy()
            time.sleep(0.05)
        raise TimeoutError(f"no current_pose stamped {stamp:.2f} s or later within {timeout} s")

    def z_since(self, t0: float) -> np.ndarray:
        with self._lock:
            return np.array([p[2] for t, _, p in self.poses if t >= t0])


def _read_stiffness(params) -> list[float]:
    return [v.double_value for v in call(params, GetParameters.Request(names=STIFF), 30).values]


def _wait_phase(watch: Watch, handle, phases: set[int], timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while watch.phase not in phases:
        assert time.monotonic() < deadline, f"feedback never reached phases {phases} (last {watch.phase})"
        if handle.status in (GoalStatus.STATUS_ABORTED, GoalStatus.STATUS_SUCCEEDED):
            res = get_result(handle, 10)
            raise AssertionError(
                f"the goal ended ({res.result.error_code}: {res.result.error_msg}) before {phases}"
            )
        time.sleep(0.02)


def test_soft_and_hard_scoops_reach_the_measuring_pose(graph, ros_node) -> None:
    plan, execute, params = _start(graph, ros_node)
    watch = Watch(ros_node)
    truths: list[ScoopGroundTruth] = []
    ros_node.create_subscription(ScoopGroundTruth, "/scoop_sim/ground_truth", truths.append, LATCHED)
    T_base_measure = CELL.T_base_tray @ CELL.T_tray_measure
    for level, expected, x in [
        (ScoopAction.STIFFNESS_SOFT, [250.0] * 3 + [6.0] * 3, -0.05),
        (ScoopAction.STIFFNESS_HARD, [750.0] * 3 + [20.0] * 3, 0.10),
    ]:
        traj = _plan(plan, x, 0.0, 0.0, 0.05, level)
        n_truth = len(truths)
        # 160 N, twice the default: this test is about reaching the measuring pose (the limit has
        # tests of its own). Unloaded the hard scoop peaks at ~43 N; when the 2 cores are
        # overloaded the simulator steps in bursts of up to 0.4 s of physics and the stop-and-go
        # blade has read 80.4-80.9 N.
        goal = ExecuteScoop.Goal(trajectory=traj, stiffness=level, max_force=2.0 * _P["default_max_force"])
        handle = send_goal(execute, goal, 30, watch.on_feedback)
        assert handle.accepted
        _wait_phase(watch, handle, {ScoopTrajectory.PHASE_DRAG, ScoopTrajectory.PHASE_CLOSE}, 120)
        in_soil = _read_stiffness(params)  # read back from the simulator's controller mid-scoop
        res = get_result(handle, 180)
        assert res.status == GoalStatus.STATUS_SUCCEEDED and res.result.error_code == R.SUCCESS, (
            res.result.error_msg
        )
        assert in_soil == expected
        print(
            f"[test] stiffness {level}: peak force {res.result.peak_force:.1f} N, peak tracking error {res.result.peak_tracking_error:.3f} m"
        )
        assert res.result.peak_force > 1.0  # the soil pushed back
        # at rest the controller's steady-state error is tiny (gravity compensated; the held
        # sand's weight, ~3 N at ~0.1 m, tilts the 20 Nm/rad wrist by ~1 deg): 2 cm and 3 deg
        # hold once the arm has settled
        T_end = matrix_from_pose7(watch.settled()[1])
        gap = float(np.linalg.norm(T_end[:3, 3] - T_base_measure[:3, 3]))
        tilt = rotation_angle(T_end[:3, :3], T_base_measure[:3, :3])
        assert gap < 0.02 and tilt < math.radians(3.0), f"ends {gap:.3f} m, {math.degrees(tilt):.1f} deg off"
        deadline = time.monotonic() + 10.0
        while len(truths) <= n_truth and time.monotonic() < deadline:
            time.sleep(0.05)
        assert len(truths) > n_truth, "the simulator reported no finished scoop"
        assert truths[-1].volume > 1e-5 and "Sand" in truths[-1].materials  # > 10 cm^3 of sand held


def test_force_limit_aborts_and_cancel_stops_the_arm(graph, ros_node) -> None:
    plan, execute, _ = _start(graph, ros_node)
    watch = Watch(ros_node)
    # a 5 N limit: free space reads 0 N, the sand at 5 cm depth pushes far harder
    # yaw -90 deg: on the IK branch the simulator parks the arm on (the planner keeps it)
    traj = _plan(plan, 0.0, 0.05, -math.pi / 2, 0.06, ScoopAction.STIFFNESS_HARD)
    goal = ExecuteScoop.Goal(trajectory=traj, stiffness=ScoopAction.STIFFNESS_HARD, max_force=5.0)
    handle = send_goal(execute, goal, 30, watch.on_feedback)
    _wait_phase(watch, handle, {ScoopTrajectory.PHASE_PENETRATE}, 120)
    t_contact = time.monotonic()
    res = get_result(handle, 120)
    assert res.status == GoalStatus.STATUS_ABORTED, res.result.error_msg
    assert res.result.error_code == R.FORCE_LIMIT and "retracted" in res.result.error_msg
    assert watch.phase in (ScoopTrajectory.PHASE_PENETRATE, ScoopTrajectory.PHASE_DRAG)
    z = watch.z_since(t_contact)
    time.sleep(1.0)
    assert watch.latest()[2] > z.min() + 0.08  # retracted (0.1 m) up from where it stopped

    # cancel while moving: CANCELED, and the arm then holds still where the retract left it
    traj = _plan(plan, -0.1, -0.05, 0.0, 0.04, ScoopAction.STIFFNESS_SOFT)
    handle = send_goal(execute, ExecuteScoop.Goal(trajectory=traj, stiffness=ScoopAction.STIFFNESS_SOFT))
    time.sleep(1.5)
    t_cancel = time.monotonic()
    handle.cancel_goal_async()
    res = get_result(handle, 60)
    assert res.status == GoalStatus.STATUS_CANCELED and res.result.error_code == R.CANCELED
    # where the cancel found the arm: the lowest point after the request (on a loaded machine
    # the arm may still descend for a moment before the driver reads the cancel)
    z_cancel = watch.z_since(t_cancel).min()
    stamp, before = watch.settled()  # the simulator may run slower than real time
    after = watch.after(stamp + 1.0)  # 1 s later on the simulator's clock
    assert np.linalg.norm(after[:3] - before[:3]) < 3e-3  # stopped
    assert after[2] > z_cancel + 0.08  # retracted (0.1 m) up from where the cancel found it
