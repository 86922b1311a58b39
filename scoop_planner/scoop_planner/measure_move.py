"""The free moves of the mission: to the measuring pose (calibration, after an abort) and to the
observing pose (before each observation, so the arm hides nothing of the tray from the camera).

A mission calibrates the volume measurement before its first scoop: the scoop must be empty
at ``cell.T_tray_measure`` when ``/scoop_volume/calibrate_empty`` runs, and nothing else in the
graph takes it there before the first scoop (every scoop ends there). This plans that move
with the motion planner's own pieces: the measuring-pose joints nearest the current joints
(``ScoopTrajectoryPlanner.measure_pose_joints``), a rest-to-rest jerk-limited joint-space move
(``path_timing.JointMove``) checked against the tray collision model, sampled like every planned
trajectory, all samples labelled PHASE_TO_MEASURE. Pure numpy (no rclpy).
"""

from __future__ import annotations

import numpy as np

from scoop_planner.errors import PlannerError
from scoop_planner.path_timing import JointLimits, JointMove, PathMove
from scoop_planner.scoop_path import PHASE_TO_MEASURE
from scoop_planner.trajectory import PlannedTrajectory, ScoopTrajectoryPlanner

# A scoop this close below the lift's height (m) is not lifted: a lift of a few micrometres (an
# arm stopped where the approach starts) cannot be timed, its joint derivatives being IK noise.
LIFT_TOLERANCE = 1e-3


def plan_to_measure(
    start_joints: np.ndarray,
    planner: ScoopTrajectoryPlanner | None = None,
    speed_scale: float = 0.35,
    max_height: float = 1.0,
    lift_speed: float = 0.05,
    via: tuple[np.ndarray, ...] = (),
) -> PlannedTrajectory:
    """Timed move (T samples) from ``start_joints`` (6,) rad to the measuring pose; PlannerError if blocked.

    ``speed_scale`` (0, 1] scales the planner's joint velocity, acceleration and jerk limits: this
    long free move is slowed so the compliant arm tracks it within the driver's tracking limit.
    A scoop below ``clearance`` above the tray walls (e.g. stopped in the soil by an abort) is
    first lifted straight up at ``lift_speed`` m/s. Of the measuring pose's IK solutions, the quickest straight joint move that stays clear of the
    tray, on the arm's IK branch (the compliance controller cannot follow a change of branch) and
    keeps scoop_tip below ``max_height`` m (tray frame; or below its start when that is higher)
    is taken. When every such move is blocked (an arm stopped mid-move in an odd posture, e.g.
    by a mission node that died), two straight moves through the first of ``via`` (joints (6,)
    rad known to be clear, e.g. cell.q_observe) from which both legs are free are taken.
    """
    planner, q0, limits, lift = _slow_start(start_joints, planner, speed_scale, lift_speed)
    c = planner.config
    T_goal = c.cell.T_base_tray @ c.cell.T_tray_measure
    goals = [planner.measure_pose_joints(q0)]
    for sol in planner.kinematics.ik_all(T_goal, q6_free=float(q0[5])):
        q = planner.kinematics.lift_to_limits(sol, q0)
        if q is not None:
            goals.append(q)
    return _quickest_free_move(planner, q0, goals, limits, lift, max_height, "the measuring pose", via)


def plan_to_observe(
    start_joints: np.ndarray,
    q_observe: np.ndarray,
    planner: ScoopTrajectoryPlanner | None = None,
    speed_scale: float = 0.35,
    max_height: float = 1.0,
    lift_speed: float = 0.05,
) -> PlannedTrajectory:
    """Timed move (T samples) from ``start_joints`` (6,) rad to the observing joints ``q_observe``
    (6,) rad (cell.yaml's ``cell.q_observe``: the arm out of the camera's view); PlannerError if
    blocked. The same move as :func:`plan_to_measure` (slowed limits, a lift out of the tray
    first, checked against the tray and the IK branch), to fixed joints."""
    goal = _joints(q_observe, "observing joints")
    planner, q0, limits, lift = _slow_start(start_joints, planner, speed_scale, lift_speed)
    return _quickest_free_move(planner, q0, [goal], limits, lift, max_height, "the observing pose")


def _joints(value, what: str) -> np.ndarray:
    """``value`` as UR5e joints (6,) rad; PlannerError naming ``what`` unless 6 finite numbers."""
    q = np.asarray(value, dtype=float).reshape(-1)
    if q.shape != (6,) or not np.all(np.isfinite(q)):
        raise PlannerError(f"{what} {q.tolist()}: expected 6 finite UR5e joint positions (rad)")
    return q


def _slow_start(
    start_joints: np.ndarray, planner: ScoopTrajectoryPlanner | None, speed_scale: float, lift_speed: float
) -> tuple[ScoopTrajectoryPlanner, np.ndarray, JointLimits, PathMove | None]:
    """The common start of the free moves: the checked start joints (6,) rad, the planner's
    limits scaled by ``speed_scale``, and the lift out of the tray (None if high enough) with the
    joints (6,) it ends at. PlannerError for a bad speed scale or start."""
    if not 0.0 < speed_scale <= 1.0:
        raise PlannerError(f"speed_scale {speed_scale}: valid range is (0, 1]")
    planner = planner or ScoopTrajectoryPlanner()
    q0 = _joints(start_joints, "start joints")
    lim = planner.config.joint_limits
    limits = JointLimits(
        lim.max_velocity * speed_scale, lim.max_acceleration * speed_scale**2, lim.max_jerk * speed_scale**3
    )
    lift = _lift(planner, q0, limits, lift_speed)
    if lift is not None:
        q0 = np.asarray(lift.sample(np.array([lift.duration]))[0][-1], dtype=float)
    return planner, q0, limits, lift


def _quickest_free_move(
    planner: ScoopTrajectoryPlanner,
    q0: np.ndarray,
    goals: list[np.ndarray],
    limits: JointLimits,
    lift,
    max_height: float,
    what: str,
    via: tuple[np.ndarray, ...] = (),
) -> PlannedTrajectory:
    """The quickest unblocked straight joint move from ``q0`` to one of ``goals``, after ``lift``
    (or None), else two through the first of ``via`` whose legs are both free, sampled at the
    planner's period; PlannerError naming ``what`` if all are blocked."""
    best, reasons = _quickest(planner, q0, goals, limits, max_height)
    legs = [best]
    if best is None:
        for w in via:
            w = _joints(w, "via joints")
            first, why_first = _quickest(planner, q0, [w], limits, max_height)
            second, why_second = (
                (None, []) if first is None else _quickest(planner, w, goals, limits, max_height)
            )
            if second is not None:
                legs = [first, second]
                break
            reasons += [f"via {np.round(w, 3).tolist()}: {r}" for r in why_first + why_second]
    if legs[0] is None:
        tip = (planner.config.cell.T_tray_base @ planner.kinematics.fk(q0))[:3, 3]
        raise PlannerError(
            f"no free joint move to {what} from joints {np.round(q0, 3).tolist()} rad "
            f"(scoop_tip at {np.round(tip, 3).tolist()} m, tray frame): {'; '.join(sorted(set(reasons)))}"
        )
    return _sampled(planner, legs if lift is None else [lift, *legs])


def _quickest(
    planner: ScoopTrajectoryPlanner,
    q0: np.ndarray,
    goals: list[np.ndarray],
    limits: JointLimits,
    max_height: float,
) -> tuple[JointMove | None, list[str]]:
    """The quickest unblocked straight joint move from ``q0`` (6,) to one of ``goals``, or None,
    and why the others are blocked."""
    best, best_duration, reasons = None, np.inf, []
    for q_goal in goals:
        move = JointMove(q0, q_goal, limits)
        if move.duration >= best_duration:
            continue
        why = _blocked(planner, move, max_height)
        if why is None:
            best, best_duration = move, move.duration
        else:
            reasons.append(why)
    return best, reasons


def _sampled(planner: ScoopTrajectoryPlanner, pieces: list) -> PlannedTrajectory:
    """The moves one after another, each from rest to rest, sampled at the planner's period."""
    c = planner.config
    starts = np.cumsum([0.0] + [m.duration for m in pieces])
    t = np.arange(0.0, starts[-1], c.sample_period)
    t = np.append(t, starts[-1]) if t.size == 0 or starts[-1] - t[-1] > 1e-9 else t
    idx = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(pieces) - 1)
    q, qd, qdd = (np.empty((t.size, 6)) for _ in range(3))
    for i, m in enumerate(pieces):
        sel = idx == i
        if sel.any():
            q[sel], qd[sel], qdd[sel] = m.sample(t[sel] - starts[i])
    phase = np.full(t.size, PHASE_TO_MEASURE, dtype=np.uint8)
    return PlannedTrajectory(t, q, qd, qdd, planner.kinematics.fk_many(q), phase)


def _lift(planner: ScoopTrajectoryPlanner, q0: np.ndarray, limits: JointLimits, speed: float):
    """A straight vertical lift of scoop_tip to ``clearance`` above the tray walls (None if already
    within LIFT_TOLERANCE of that height): an aborted scoop may still be in the soil or against
    the floor, where no joint move is free. Orientation kept; IK continuous on the arm's branch; tray collisions are not
    checked on the way up (the scoop leaves the soil it is in). PlannerError if the lift cannot
    be solved."""
    c = planner.config
    k = planner.kinematics
    T0 = k.fk(q0)
    z_clear = float(c.cell.tray_size[2]) + c.clearance
    z0 = float((c.cell.T_tray_base @ T0)[2, 3])
    if z0 >= z_clear - LIFT_TOLERANCE:
        return None
    n = max(4, int(np.ceil((z_clear - z0) / c.path_ds)))
    u = np.linspace(0.0, 1.0, n + 1)
    qs = [q0]
    for ui in u[1:]:
        T = T0.copy()
        T[:3, 3] += (c.cell.T_base_tray[:3, :3] @ np.array([0.0, 0.0, 1.0])) * ui * (z_clear - z0)
        q, _ = k.ik_nearest(T, qs[-1])
        if q is None or float(np.max(np.abs(q - qs[-1]))) > c.max_joint_step:
            raise PlannerError(f"the vertical lift out of the tray from z {z0:.3f} m cannot be solved")
        qs.append(q)
    return PathMove(u, np.array(qs), limits, speed / (z_clear - z0))


def _blocked(planner: ScoopTrajectoryPlanner, move: JointMove, max_height: float) -> str | None:
    """Why the straight joint move is unusable (tool too high, IK branch change, tray collision), or None.

    The tool may not rise above ``max_height`` or above where it starts (an arm stopped high
    after an abort must still be able to come down); the planner's free-move check does the rest.
    """
    c = planner.config
    pts = move.path_points(c.joint_move_check_step)
    z = np.array([(c.cell.T_tray_base @ planner.kinematics.fk(q))[2, 3] for q in pts])
    limit = max(max_height, float(z[0])) + 1e-6
    if float(z.max()) > limit:
        return f"scoop_tip rises to {float(z.max()):.2f} m > {limit:.2f} m"
    problem = planner.free_move_problem(move)
    return None if problem is None else problem[1]
