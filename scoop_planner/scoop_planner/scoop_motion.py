"""The scoop motion of the tool frame, time-parameterised, in the tray frame, for an executor
that tracks tool poses itself (the simulator's impedance controller in data collection, the
closed loop and the benchmarks).

The geometry is the deployed planner's: the key poses of
:func:`scoop_planner.scoop_path.scoop_waypoints` (attack 135 deg, drag 0.06 m, closing to
190 deg about the flange pivot behind the cutting edge, lift 0.02 m) interpolated by
:func:`scoop_planner.scoop_path.interpolate_segment`, so data collected this way sees the same
scoop as the deployed graph. The timing follows the planner's Cartesian speed caps (read from
``scoop_planner.trajectory.PlannerConfig``'s defaults): every segment starts and ends at rest,
its cutting edge moving at most ``SCOOP_SPEED`` in the soil (penetrate, drag, lift),
``CLOSING_EDGE_SPEED`` and ``CLOSING_ANGULAR_SPEED`` on the closing turn and ``APPROACH_SPEED``
on the descent; speeds ramp up and down smoothly over ``RAMP_TIME``. After the lift the scoop
rises straight up, clear of the tray walls, at ``TRANSFER_SPEED`` (phase to_measure).

:func:`execute_action` checks a scoop action, plans its motion from the executor's surface
height and hands the motion to the executor (anything with ``surface_height(x, y)`` and
``execute(times, T_tray_tool, phases, stiffness, full_cycle)``, e.g. ``scoop_sim.ScoopSim``).
Pure numpy and scipy, no ROS.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from scipy.spatial.transform import Rotation

from scoop_description import CELL
from scoop_planner.errors import PlannerError
from scoop_planner.scoop_path import (
    ATTACK_ANGLE,
    CLOSING_ANGLE,
    DRAG_LENGTH,
    LIFT_HEIGHT,
    PHASE_APPROACH,
    PHASE_CLOSE,
    PHASE_DRAG,
    PHASE_LIFT,
    PHASE_PENETRATE,
    PHASE_TO_MEASURE,
    interpolate_segment,
    scoop_waypoints,
)
from scoop_planner.scoop_path import scoop_orientation as _scoop_orientation
from scoop_planner.trajectory import PlannerConfig

__all__ = [
    "ACTION_MARGIN",
    "ATTACK_ANGLE",
    "CLOSING_ANGLE",
    "DEPTH_RANGE",
    "DRAG_LENGTH",
    "LIFT_HEIGHT",
    "PHASE_APPROACH",
    "PHASE_CLOSE",
    "PHASE_DRAG",
    "PHASE_LIFT",
    "PHASE_PENETRATE",
    "PHASE_TO_MEASURE",
    "InvalidScoopActionError",
    "ScoopExecutor",
    "ToolTrajectory",
    "check_action",
    "execute_action",
    "scoop_trajectory",
    "tool_rotation",
]

_PLANNER = PlannerConfig()  # the deployed planner's defaults: the same speeds here
SCOOP_SPEED = _PLANNER.scoop_speed  # m/s, cutting edge in the terrain
CLOSING_EDGE_SPEED = _PLANNER.closing_edge_speed  # m/s, cutting edge on the closing turn
CLOSING_ANGULAR_SPEED = _PLANNER.scoop_angular_speed  # rad/s, the closing turn
APPROACH_SPEED = _PLANNER.approach_speed  # m/s, the descent onto the surface
TRANSFER_SPEED = _PLANNER.transfer_speed  # m/s, moves above the terrain
CLEARANCE = _PLANNER.clearance  # m above the tray walls after the scoop
RAMP_TIME = 0.1  # s, smooth speed-up and slow-down of every segment (rest to rest)
SAMPLE_PERIOD = 0.02  # s between the trajectory's waypoints


DEPTH_RANGE = (0.0, 0.10)  # m, accepted scoop depths (the paper uses 0.03-0.08)
ACTION_MARGIN = 0.05  # m, scoop starts kept this far inside the tray walls


class InvalidScoopActionError(PlannerError):
    """A scoop action that is NaN or outside the tray area or the depth range."""


def tool_rotation(yaw: float, pitch: float) -> np.ndarray:
    """3x3 rotation of the tool frame in the tray frame: Rz(yaw) Ry(pitch) (pitch = pi - blade angle)."""
    return _scoop_orientation(yaw, math.pi - pitch)


@dataclass(frozen=True)
class ToolTrajectory:
    """Waypoints of the scoop_tip pose in the tray frame.

    Attributes:
        times: (N,) s from 0, increasing.
        T_tray_tool: (N, 4, 4) tool poses.
        phases: (N,) ``ScoopTrajectory.PHASE_*`` of each waypoint.
    """

    times: np.ndarray
    T_tray_tool: np.ndarray
    phases: np.ndarray


def _rest_to_rest(duration_flat: float, ramp: float, ts: np.ndarray) -> np.ndarray:
    """Progress u(t) in [0, 1] of a rest-to-rest move: smoothstep speed-up over `ramp` s,
    constant speed, mirror-image slow-down; total time duration_flat + ramp."""
    total = duration_flat + ramp
    v = 1.0 / duration_flat  # progress per second at constant speed

    def ramp_up(t: np.ndarray) -> np.ndarray:
        tau = np.clip(t / ramp, 0.0, 1.0)
        return v * ramp * (tau**3 - 0.5 * tau**4)

    ts = np.clip(ts, 0.0, total)
    mid = v * ramp / 2 + v * (ts - ramp)
    u = np.where(ts < ramp, ramp_up(ts), np.where(ts > total - ramp, 1.0 - ramp_up(total - ts), mid))
    return np.clip(u, 0.0, 1.0)


def _segment_time(dist: float, angle: float, speed: float, angular_speed: float) -> tuple[float, float]:
    """(constant-speed time, ramp time) of a segment moving `dist` m and turning `angle` rad."""
    flat = max(dist / speed, angle / angular_speed, 1e-3)
    ramp = min(RAMP_TIME, flat)  # a short move: slower, all ramp
    return flat, ramp


def scoop_trajectory(
    x: float,
    y: float,
    yaw: float,
    depth: float,
    surface_z: float,
    tray_height: float = CELL.tray_size[2],
) -> ToolTrajectory:
    """Tool poses of one scoop (tray frame): the planner's key poses from the approach pose
    (0.05 m above the start) through the lift, then straight up to CLEARANCE above the tray
    walls (tray_height, m). See the module docstring for the timing.
    """
    path = scoop_waypoints(x, y, yaw, depth, surface_z)
    K = path.T_tray_tip
    z_rise = max(tray_height + CLEARANCE, float(K[-1, 2, 3]))
    rise = K[-1].copy()
    rise[2, 3] = z_rise
    speeds = {
        PHASE_APPROACH: (APPROACH_SPEED, CLOSING_ANGULAR_SPEED),
        PHASE_PENETRATE: (SCOOP_SPEED, CLOSING_ANGULAR_SPEED),
        PHASE_DRAG: (SCOOP_SPEED, CLOSING_ANGULAR_SPEED),
        PHASE_CLOSE: (CLOSING_EDGE_SPEED, CLOSING_ANGULAR_SPEED),
        PHASE_LIFT: (SCOOP_SPEED, CLOSING_ANGULAR_SPEED),
        PHASE_TO_MEASURE: (TRANSFER_SPEED, CLOSING_ANGULAR_SPEED),
    }
    chain = [(K[k], int(path.phase[k]), float(path.pivot[k])) for k in range(len(K))]
    chain.append((rise, PHASE_TO_MEASURE, 0.0))
    times, poses, phases = [0.0], [K[0][None]], [PHASE_APPROACH]
    for (T_a, _, _), (T_b, phase, pivot) in itertools.pairwise(chain):
        angle = float(np.linalg.norm(Rotation.from_matrix(T_b[:3, :3] @ T_a[:3, :3].T).as_rotvec()))
        dist = max(float(np.linalg.norm(T_b[:3, 3] - T_a[:3, 3])), pivot * angle)
        if dist < 1e-9 and angle < 1e-9:
            continue
        flat, ramp = _segment_time(dist, angle, *speeds[phase])
        n = max(2, math.ceil((flat + ramp) / SAMPLE_PERIOD))
        ts = np.linspace(0.0, flat + ramp, n + 1)[1:]
        seg = interpolate_segment(T_a, T_b, _rest_to_rest(flat, ramp, ts), pivot)
        seg[-1] = T_b
        times.extend((times[-1] + ts).tolist())
        poses.append(seg)
        phases.extend([phase] * n)
    return ToolTrajectory(np.asarray(times), np.concatenate(poses), np.asarray(phases))


def check_action(x: float, y: float, yaw: float, depth: float) -> None:
    """Raise InvalidScoopActionError unless the action (tray frame, m, rad) is finite, starts
    ACTION_MARGIN inside the tray walls and has a depth in DEPTH_RANGE."""
    vals = np.array([x, y, yaw, depth], dtype=float)
    if not np.all(np.isfinite(vals)):
        raise InvalidScoopActionError(
            f"scoop action has non-finite values: x={x}, y={y}, yaw={yaw}, depth={depth}"
        )
    hx, hy = CELL.tray_size[0] / 2 - ACTION_MARGIN, CELL.tray_size[1] / 2 - ACTION_MARGIN
    if abs(x) > hx or abs(y) > hy:
        raise InvalidScoopActionError(
            f"scoop start ({x:.3f}, {y:.3f}) m is outside the tray area |x| <= {hx}, |y| <= {hy}"
        )
    if not DEPTH_RANGE[0] < depth <= DEPTH_RANGE[1]:
        raise InvalidScoopActionError(
            f"scoop depth {depth} m is outside ({DEPTH_RANGE[0]}, {DEPTH_RANGE[1]}]"
        )


class ScoopExecutor(Protocol):
    """What :func:`execute_action` drives: a cell that reports its surface and tracks tool poses."""

    def surface_height(self, x: float, y: float) -> Any:
        """Terrain height (m above the tray floor) at a tray point."""

    def execute(
        self,
        times: np.ndarray,
        T_tray_tool: np.ndarray,
        phases: np.ndarray,
        stiffness: int | str,
        full_cycle: bool = False,
    ) -> Any:
        """Track the tool poses with the given stiffness; returns the executor's outcome."""


def execute_action(
    executor: ScoopExecutor,
    x: float,
    y: float,
    yaw: float,
    depth: float,
    stiffness: int | str,
    full_cycle: bool = False,
) -> Any:
    """Check one scoop action (ScoopAction semantics, tray frame), plan its tool motion from the
    executor's surface height at the start and have the executor run it.

    stiffness: 'soft' / 0 or 'hard' / 1, passed on. Returns the executor's outcome (for
    ScoopSim a ScoopResult). Raises InvalidScoopActionError for a NaN or out-of-range action;
    whatever the executor raises (e.g. an unreachable start pose) passes through.
    """
    check_action(x, y, yaw, depth)
    z0 = float(executor.surface_height(x, y))
    traj = scoop_trajectory(x, y, yaw, depth, z0, tray_height=CELL.tray_size[2])
    return executor.execute(traj.times, traj.T_tray_tool, traj.phases, stiffness, full_cycle)
