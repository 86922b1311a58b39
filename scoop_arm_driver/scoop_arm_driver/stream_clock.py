"""The streaming clock: schedule time that waits for the arm in free space and before contact.

Pure Python (no ROS). A compliance controller follows its target with a lag that grows with
speed (for a spring-damper on the tool, about ``2 sqrt(Lambda / K)`` s, with Lambda the
tool's apparent mass and K the stiffness). Streaming a fast free-space move at the planned
rate would then leave the tool far behind the planned (collision-checked) path and arrive at
the scoop start still moving. The clock therefore

- in the free-space phases (``free_phases``, default APPROACH and TO_MEASURE) runs at the
  wall-clock rate while the tracking error is at most ``slow_error``, slows linearly to a stop
  at ``stop_error`` and resumes as the arm catches up (the target holds still meanwhile);
- holds at each *contact gate*, the first sample of a contact phase after a free phase (the
  cutting edge on the surface, where the planned motion is at rest), until the error is at
  most ``gate_tolerance`` or ``gate_timeout`` has passed, so the scoop enters the soil from
  the planned pose;
- in contact phases always runs at the wall-clock rate: there the error is the compliance
  the scoop is meant to show (a soft scoop is deflected by the soil), not lag to wait out.

``held`` says how long the clock has not advanced, or crawled at under ``CRAWL_RATE`` of the
wall-clock rate (an arm held just short of ``stop_error`` inches its target forward and would
otherwise never count as blocked); the caller aborts when it exceeds its stall limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from scoop_arm_driver.errors import ArmDriverError
from scoop_arm_driver.trajectory_stream import StreamSchedule

__all__ = ["CONTACT_PHASES", "FREE_PHASES", "StreamClock"]

# ScoopTrajectory.PHASE_*: APPROACH = 0, PENETRATE..LIFT = 1..4, TO_MEASURE = 5.
FREE_PHASES = frozenset({0, 5})
CONTACT_PHASES = frozenset({1, 2, 3, 4})
CRAWL_RATE = 0.05  # below this fraction of the wall-clock rate the clock counts as held


@dataclass
class StreamClock:
    """Schedule time for one streamed schedule.

    Attributes:
        schedule: the schedule being streamed.
        slow_error: m, free-space tracking error above which the clock slows.
        stop_error: m, free-space tracking error at which it stops (> slow_error; both inf: never slow).
        gate_tolerance: m, error at which a contact gate opens.
        gate_timeout: s, longest hold at one contact gate.
        free_phases: phase labels of free-space motion.
        t: s, current schedule time (starts at 0).
        held: s, how long the clock has not advanced (or crawled below CRAWL_RATE).
    """

    schedule: StreamSchedule
    slow_error: float = math.inf
    stop_error: float = math.inf
    gate_tolerance: float = 0.01
    gate_timeout: float = 2.0
    free_phases: frozenset[int] = FREE_PHASES
    t: float = field(default=0.0, init=False)
    held: float = field(default=0.0, init=False)
    _gates: list[float] = field(default_factory=list, init=False, repr=False)
    _gate_wait: float = field(default=0.0, init=False, repr=False)

    def __post_init__(self) -> None:
        no_slowdown = math.isinf(self.slow_error) and math.isinf(self.stop_error)
        if not (self.slow_error >= 0.0 and (self.stop_error > self.slow_error or no_slowdown)):
            raise ArmDriverError(
                f"the clock needs 0 <= slow_error < stop_error (m), got {self.slow_error}, {self.stop_error}"
            )
        if not (self.gate_tolerance > 0.0 and self.gate_timeout >= 0.0):
            raise ArmDriverError(
                f"gate_tolerance must be > 0 m and gate_timeout >= 0 s, got {self.gate_tolerance}, "
                f"{self.gate_timeout}"
            )
        free = np.isin(self.schedule.phase, list(self.free_phases))
        enter = np.nonzero(free[:-1] & ~free[1:])[0] + 1  # first contact sample after a free one
        self._gates = [float(self.schedule.time_from_start[i]) for i in enter]

    @property
    def gates(self) -> list[float]:
        """Schedule times (s) of the contact gates not passed yet."""
        return list(self._gates)

    @property
    def at_gate(self) -> bool:
        """True while the clock holds at a contact gate."""
        return bool(self._gates) and self.t >= self._gates[0] - 1e-12

    def _phase_at(self, t: float) -> int:
        ts = self.schedule.time_from_start
        i = min(max(int(np.searchsorted(ts, t, side="right")) - 1, 0), ts.size - 1)
        return int(self.schedule.phase[i])

    def advance(self, dt: float, tracking_error: float | None) -> float:
        """Advance by ``dt`` s of wall time given the latest tracking error (m; None = unknown).

        Returns the new schedule time, in [0, schedule.duration].
        """
        e = 0.0 if tracking_error is None or not math.isfinite(tracking_error) else float(tracking_error)
        if self.at_gate:
            self._gate_wait += dt
            if e <= self.gate_tolerance or self._gate_wait >= self.gate_timeout:
                self._gates.pop(0)
                self._gate_wait = 0.0
            else:
                self.held += dt
                return self.t
        rate = 1.0
        if self._phase_at(self.t) in self.free_phases and e > self.slow_error:
            rate = max(0.0, 1.0 - (e - self.slow_error) / (self.stop_error - self.slow_error))
        t_new = self.t + rate * dt
        if self._gates:
            t_new = min(t_new, self._gates[0])
        self.t = min(t_new, self.schedule.duration)
        self.held = self.held + dt if rate < CRAWL_RATE else 0.0
        return self.t
