"""Tool-pose trajectories as the simulator executes them: interpolation of given waypoints.

The simulator plans no scoop: it is handed the waypoints of one (tray frame, times, poses,
phases, e.g. from ``scoop_planner.scoop_motion``) and drives its impedance controller's
target along them. Phases are ``scoop_msgs/ScoopTrajectory``'s PHASE_* constants.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from scoop_msgs.msg import ScoopTrajectory
from scoop_sim.errors import InvalidActionError

__all__ = ["PHASE_APPROACH", "PHASE_LIFT", "PoseTrajectory", "from_waypoints"]

PHASE_APPROACH = ScoopTrajectory.PHASE_APPROACH
PHASE_LIFT = ScoopTrajectory.PHASE_LIFT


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


def from_waypoints(times: np.ndarray, T_tray_tool: np.ndarray, phases: np.ndarray) -> PoseTrajectory:
    """A PoseTrajectory through the given waypoints: times (N,) s from 0, increasing; tool poses
    (N, 4, 4) in the tray frame; phases (N,) PHASE_*. Raises InvalidActionError for wrong shapes,
    non-finite values or times that do not increase."""
    t = np.asarray(times, dtype=float)
    T = np.asarray(T_tray_tool, dtype=float)
    ph = np.asarray(phases)
    n = len(t)
    if t.ndim != 1 or n < 2 or T.shape != (n, 4, 4) or ph.shape != (n,):
        raise InvalidActionError(
            f"a scoop trajectory needs times (N,), poses (N, 4, 4) and phases (N,) with N >= 2; got "
            f"{t.shape}, {T.shape}, {ph.shape}"
        )
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(T))):
        raise InvalidActionError("a scoop trajectory has non-finite times or poses")
    if np.any(np.diff(t) <= 0.0):
        raise InvalidActionError("a scoop trajectory's times must increase")
    return PoseTrajectory(t, T[:, :3, 3].copy(), Rotation.from_matrix(T[:, :3, :3]), ph)
