"""The scoop motion of the tool frame, time-parameterised, in the tray frame.

The geometry is the deployed planner's: the key poses of
:func:`scoop_planner.scoop_path.scoop_waypoints` (attack 135 deg, drag 0.06 m, closing to
190 deg about the flange pivot 0.16 m behind the cutting edge, lift 0.02 m) interpolated by
:func:`scoop_planner.scoop_path.interpolate_segment`, so data collected with
``ScoopSim.execute`` sees the same scoop as the deployed graph. The timing follows the planner's
Cartesian speed caps (read from ``scoop_planner.trajectory.PlannerConfig``'s defaults): every segment starts and ends at rest, its cutting edge moving at most
``SCOOP_SPEED`` in the soil (penetrate, drag, lift), ``CLOSING_EDGE_SPEED`` and
``CLOSING_ANGULAR_SPEED`` on the closing turn and ``APPROACH_SPEED`` on the descent; speeds ramp
up and down smoothly over ``RAMP_TIME``. After the lift the scoop rises straight up, clear of
the tray walls, at ``TRANSFER_SPEED`` (phase to_measure).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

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
    "ATTACK_ANGLE",
    "CLOSING_ANGLE",
    "DRAG_LENGTH",
    "LIFT_HEIGHT",
    "PHASE_APPROACH",
    "PHASE_CLOSE",
    "PHASE_DRAG",
    "PHASE_LIFT",
    "PHASE_PENETRATE",
    "PHASE_TO_MEASURE",
    "PoseTrajectory",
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


def tool_rotation(yaw: float, pitch: float) -> np.ndarray:
    """3x3 rotation of the tool frame in the tray frame: Rz(yaw) Ry(pitch) (pitch = pi - blade angle)."""
    return _scoop_orientation(yaw, math.pi - pitch)


@dataclass
class PoseTrajectory:
    """Waypoints of the tool pose: times (N,), positions (N, 3), rotations (N,), phase (N,)."""

    times: np.ndarray
    positions: np.ndarray
    rotations: Rotation
    phases: np.ndarray

    def __post_init__(self) -> None:
        self._slerp = Slerp(self.times, self.rotations)

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    def dense(self, dt: float, extra: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Samples every dt up to duration + extra: positions (N, 3), rotations (N, 3, 3), phases (N,)."""
        ts = np.minimum(np.arange(1, int(np.ceil((self.duration + extra) / dt)) + 1) * dt, self.duration)
        idx = np.clip(np.searchsorted(self.times, ts, side="right") - 1, 0, len(self.times) - 2)
        t0, t1 = self.times[idx], self.times[idx + 1]
        s = np.where(t1 > t0, (ts - t0) / np.maximum(t1 - t0, 1e-12), 0.0)[:, None]
        pos = self.positions[idx] * (1 - s) + self.positions[idx + 1] * s
        return pos, self._slerp(ts).as_matrix(), self.phases[np.minimum(idx + 1, len(self.phases) - 1)]

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, int]:
        """Position (3,), rotation (3x3) and phase at time t (clamped to the trajectory)."""
        t = float(np.clip(t, self.times[0], self.times[-1]))
        i = int(np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(self.times) - 2))
        t0, t1 = self.times[i], self.times[i + 1]
        s = 0.0 if t1 <= t0 else (t - t0) / (t1 - t0)
        pos = self.positions[i] * (1 - s) + self.positions[i + 1] * s
        return pos, self._slerp([t]).as_matrix()[0], int(self.phases[min(i + 1, len(self.phases) - 1)])


class _Builder:
    def __init__(self, pos: np.ndarray, rot: np.ndarray) -> None:
        self.t = [0.0]
        self.p = [np.asarray(pos, dtype=float)]
        self.r = [Rotation.from_matrix(rot)]
        self.ph = [PHASE_APPROACH]

    def segment(self, pos_fn, rot_fn, duration: float, phase: int, n: int = 12) -> None:
        t0 = self.t[-1]
        for k in range(1, n + 1):
            u = k / n
            s = 10 * u**3 - 15 * u**4 + 6 * u**5  # minimum jerk
            self.t.append(t0 + duration * u)
            self.p.append(np.asarray(pos_fn(s), dtype=float))
            self.r.append(Rotation.from_matrix(rot_fn(s)))
            self.ph.append(phase)

    def line(self, p1: np.ndarray, rot1: np.ndarray, duration: float, phase: int, n: int = 12) -> None:
        p0, r0 = self.p[-1].copy(), self.r[-1]
        sl = Slerp([0.0, 1.0], Rotation.concatenate([r0, Rotation.from_matrix(rot1)]))
        self.segment(lambda s: p0 + s * (p1 - p0), lambda s: sl([s]).as_matrix()[0], duration, phase, n)

    def build(self) -> PoseTrajectory:
        return PoseTrajectory(
            np.array(self.t), np.array(self.p), Rotation.concatenate(self.r), np.array(self.ph)
        )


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
    tray_height: float = 0.2,
) -> PoseTrajectory:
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
    T = np.concatenate(poses)
    return PoseTrajectory(
        np.asarray(times), T[:, :3, 3].copy(), Rotation.from_matrix(T[:, :3, :3]), np.asarray(phases)
    )
