"""A soft scoop that jams in the closing turn is pulled out of the soil by the arm.

The graph's path replayed on the pure simulator, with the arm driver's own pieces
(scoop_arm_driver's stream clock, limit monitor and retract, scoop_planner's move to the
measuring pose): soft scoops in gravel (three seeded terrains, at least two of which must
reproduce the jam), their closing turn timed as the planner's joint limits time it (~1.5 s,
slower than the simulator's own 1.1 s), stall against interlocked grains in the closing turn
until the tracking error passes the driver's limit. The driver then retracts
straight up with the hard stiffness, and the mission moves the scoop to the measuring pose;
in free space the driver's clock holds the target at most ``stop_error`` (0.08 m) ahead of
the tool, so the arm pulls with at most 750 N/m x 0.08 m = 60 N. The soil resists the
blade's motion through it, not its lift out of its own cut: every jammed scoop comes out and
reaches the measuring pose.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from scoop_arm_driver.limit_monitor import LimitMonitor
from scoop_arm_driver.retract import retract_schedule
from scoop_arm_driver.stream_clock import FREE_PHASES, StreamClock
from scoop_arm_driver.trajectory_stream import StreamSchedule
from scoop_description import CELL
from scoop_description.transforms import (
    matrix_from_pose7,
    pose7_from_matrix,
    rotation_angle,
    rotation_from_quaternion,
)
from scoop_planner.measure_move import plan_to_measure
from scoop_planner.scoop_motion import PHASE_CLOSE, PHASE_TO_MEASURE, scoop_trajectory
from scoop_sim.impedance import HARD, SOFT
from scoop_sim.sim import Q_READY, ScoopSim

pytestmark = pytest.mark.slow
# gravel's grains interlock against the blade (Rock's stones, fewer than two across the opening,
# do not since 2026-12-24: scoop_sim README, "Interlocking among stones")
GRAVEL = {"composition": "single", "materials": ["Gravel"]}
# (terrain seed, soft scoop x, y (m), yaw (rad), depth (m)): scoops that jam in the closing turn
CASES = (
    (1, (-0.145, 0.0501, 5 * math.pi / 4, 0.08)),
    (9, (0.1443, 0.0297, 7 * math.pi / 4, 0.08)),
    (12, (-0.0042, 0.0623, 0.0, 0.08)),
)
CLOSING_STRETCH = 1.35  # the planner's closing turn (joint limits) over the simulator's timing
PERIOD = 0.008  # s, target updates (2 physics steps; the driver streams at 100 Hz)
# the driver's defaults (arm_driver_node parameters) and the mission's force limit for its move
MAX_FORCE, MAX_TRACKING_ERROR, MEASURE_MOVE_FORCE = 80.0, 0.15, 160.0
SLOWDOWN_ERROR, STOP_ERROR, STALL_TIMEOUT = 0.04, 0.08, 5.0
SETTLE_TOLERANCE, SETTLE_ANGLE, SETTLE_TIME = 0.01, 0.03, 2.0


@pytest.fixture(scope="module")
def sim() -> ScoopSim:
    s = ScoopSim(width=160, height=120, seed=0)
    yield s
    s.close()


_pose7 = pose7_from_matrix
_matrix = matrix_from_pose7


def _measured(sim: ScoopSim) -> np.ndarray:
    """The tool pose (7,) in base_link, as the controller's current_pose."""
    return _pose7(np.linalg.inv(sim.T_tray_base) @ sim.tool_pose())


def _stream(sim: ScoopSim, schedule: StreamSchedule, contact: tuple[float, float] | None, max_force: float):
    """The driver's stream of a schedule (arm_driver_node._stream): stiffness hard in free space
    and `contact` in the contact phases, the twist of the target fed forward as the controller
    does. Returns ("done" | "abort", phase, message). contact None: the retract (no limits)."""
    monitor = LimitMonitor(max_force, MAX_TRACKING_ERROR) if contact is not None else None
    if monitor is not None:
        clock = StreamClock(schedule, SLOWDOWN_ERROR, STOP_ERROR, SETTLE_TOLERANCE, SETTLE_TIME)
    else:
        clock = StreamClock(schedule)
    measured, target, previous, settle = _measured(sim), schedule.target(0.0)[0], None, 0.0
    for _ in range(int((schedule.duration + 30.0) / PERIOD)):  # a crawling clock fails, not hangs
        t = clock.advance(PERIOD, float(np.linalg.norm(measured[:3] - target[:3])))
        target, phase, _ = schedule.target(t)
        if contact is not None and not clock.at_gate:
            sim.set_stiffness(*(HARD if phase in FREE_PHASES else contact))
        T = sim.T_tray_base @ _matrix(target)
        twist = np.zeros(6)
        if previous is not None:
            twist[:3] = (T[:3, 3] - previous[:3, 3]) / PERIOD
            twist[3:] = Rotation.from_matrix(T[:3, :3] @ previous[:3, :3].T).as_rotvec() / PERIOD
        sim.set_target(T, twist)
        sim.step(2)
        previous, measured = T, _measured(sim)
        if monitor is not None:
            violation = monitor.check(target[:3], measured[:3], sim.soil_force)
            if violation is not None:
                return "abort", phase, violation.message
            if clock.held > STALL_TIMEOUT:
                gap = np.linalg.norm(measured[:3] - target[:3])
                return "abort", phase, f"held {gap:.3f} m from the target for {clock.held:.1f} s"
        if t >= schedule.duration:
            if monitor is None:
                return "done", phase, ""
            settle += PERIOD  # the driver's final settle
            turn = rotation_angle(
                rotation_from_quaternion(measured[3:]), rotation_from_quaternion(target[3:])
            )
            near = np.linalg.norm(measured[:3] - target[:3]) <= SETTLE_TOLERANCE
            close = near and turn <= SETTLE_ANGLE
            if close or settle >= SETTLE_TIME:
                return "done", phase, ""
    return "abort", phase, f"the stream crawled: {t:.1f} of {schedule.duration:.1f} s after 30 s more"


def _scoop_schedule(sim: ScoopSim, action: tuple[float, float, float, float]) -> StreamSchedule:
    """The scoop of `action` in base_link, without the final rise, closing turn slowed."""
    x, y = action[:2]
    traj = scoop_trajectory(*action, float(sim.surface_height(x, y)), tray_height=CELL.tray_size[2])
    keep = traj.phases != PHASE_TO_MEASURE
    phases = traj.phases[keep]
    dt = np.diff(traj.times[keep])
    dt[phases[1:] == PHASE_CLOSE] *= CLOSING_STRETCH
    base = np.linalg.inv(sim.T_tray_base) @ traj.T_tray_tool[keep]
    poses = np.array([_pose7(P) for P in base])
    return StreamSchedule(np.concatenate([[0.0], np.cumsum(dt)]), poses, phases)


def test_soft_scoops_jammed_in_the_closing_turn_are_pulled_out_to_the_measuring_pose(sim):
    jammed, ends = [], []
    for seed, action in CASES:
        sim.reset(seed, GRAVEL)
        schedule = _scoop_schedule(sim, action)
        sim._teleport(sim.solve_ik(sim.T_tray_base @ _matrix(schedule.poses[0]), Q_READY))
        outcome, phase, message = _stream(sim, schedule, SOFT, MAX_FORCE)
        # the jam: the soft scoop is held back in the closing turn, stalled against the gravel
        if (outcome, phase) != ("abort", PHASE_CLOSE) or not sim.soil.state.in_scoop:
            continue
        assert "tracking error" in message and sim.soil.state.stall_time > 0.0, message
        jammed.append(seed)
        n_events = len(sim.soil.events)

        # the driver's retract: 0.1 m straight up from where it stopped, hard
        sim.set_stiffness(*HARD)
        _stream(sim, retract_schedule(_measured(sim), (0.0, 0.0, 1.0), 0.1, 0.1, PERIOD), None, MAX_FORCE)

        # the mission's move to the measuring pose (first straight up out of the tray)
        move = plan_to_measure(sim.joint_positions())
        schedule = StreamSchedule(move.time_from_start, move.tool_poses, move.phase)
        outcome, phase, message = _stream(sim, schedule, HARD, MEASURE_MOVE_FORCE)
        T_end, T_measure = sim.tool_pose(), sim.measure_pose()
        gap = float(np.linalg.norm(T_end[:3, 3] - T_measure[:3, 3]))
        tilt = float(np.linalg.norm(Rotation.from_matrix(T_measure[:3, :3].T @ T_end[:3, :3]).as_rotvec()))
        out = len(sim.soil.events) > n_events and not sim.soil.state.in_scoop  # the scoop left the soil
        ends.append((seed, outcome, message, out, round(gap, 3), round(math.degrees(tilt), 1)))
    # the cases reproduce the jam (else the soil model changed: find scoops that jam again)
    assert len(jammed) >= 2, f"only terrains {jammed} of {[c[0] for c in CASES]} jam in the closing turn"
    for seed, outcome, message, out, gap, tilt in ends:
        assert outcome == "done" and out, f"terrain {seed}: {message}"
        assert gap < 0.01 and tilt < 3.0, f"terrain {seed}: ends {gap} m, {tilt} deg off the measuring pose"
