"""The driver's pure core: stiffness settings, the streaming schedule, limit monitoring, retract."""

from __future__ import annotations

import math

import numpy as np
import pytest

from scoop_arm_driver.errors import ArmDriverError, InvalidTrajectoryError
from scoop_arm_driver.limit_monitor import FORCE_LIMIT, TRACKING_ERROR, LimitMonitor
from scoop_arm_driver.retract import retract_schedule
from scoop_arm_driver.stiffness import STIFFNESS_HARD, STIFFNESS_SOFT, stiffness_parameters
from scoop_arm_driver.stream_clock import StreamClock
from scoop_arm_driver.trajectory_stream import StreamSchedule

Q_ID = [0.0, 0.0, 0.0, 1.0]


def test_stiffness_levels_are_the_papers() -> None:
    soft, hard = stiffness_parameters(STIFFNESS_SOFT), stiffness_parameters(STIFFNESS_HARD)
    for axis in "xyz":
        assert soft[f"stiffness.trans_{axis}"] == 250.0 and soft[f"stiffness.rot_{axis}"] == 6.0
        assert hard[f"stiffness.trans_{axis}"] == 750.0 and hard[f"stiffness.rot_{axis}"] == 20.0
    assert len(soft) == len(hard) == 6
    with pytest.raises(ArmDriverError, match="STIFFNESS_SOFT"):
        stiffness_parameters(2)


def test_stiffness_matches_the_message_constants() -> None:
    msg = pytest.importorskip("scoop_msgs.msg")
    assert (msg.ScoopAction.STIFFNESS_SOFT, msg.ScoopAction.STIFFNESS_HARD) == (
        STIFFNESS_SOFT,
        STIFFNESS_HARD,
    )


def _schedule() -> StreamSchedule:
    t = np.array([0.0, 1.0, 2.0])
    q90 = [0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4)]
    poses = np.array([[0, 0, 0, *Q_ID], [1, 0, 0, *q90], [1, 1, 0, *q90]], dtype=float)
    return StreamSchedule.from_arrays(t, poses.ravel(), np.array([0, 2, 5], dtype=np.uint8))


def test_schedule_interpolates_position_and_orientation() -> None:
    s = _schedule()
    pose, phase, progress = s.target(0.5)
    np.testing.assert_allclose(pose[:3], [0.5, 0, 0])
    np.testing.assert_allclose(pose[3:], [0, 0, math.sin(math.pi / 8), math.cos(math.pi / 8)], atol=1e-12)
    assert phase == 0 and progress == pytest.approx(0.25)
    np.testing.assert_allclose(s.target(-1.0)[0][:3], [0, 0, 0])
    end, phase, progress = s.target(5.0)
    np.testing.assert_allclose(end[:3], [1, 1, 0])
    assert phase == 5 and progress == 1.0


@pytest.mark.parametrize(
    ("t", "poses", "phase", "frame", "phrase"),
    [
        ([], [], [], "base_link", "empty"),
        ([0.0, 1.0], [0, 0, 0, *Q_ID], [0, 0], "base_link", "need 14"),
        ([0.0, float("nan")], [0, 0, 0, *Q_ID] * 2, [0, 0], "base_link", "finite"),
        ([0.0, 2.0, 1.0], [0, 0, 0, *Q_ID] * 3, [0, 0, 0], "base_link", "never decrease"),
        ([0.0], [0, 0, 0, 0, 0, 0, 0], [0], "base_link", "quaternion"),
        ([0.0], [0, 0, 0, *Q_ID], [0], "tray", "base frame"),
        ([0.0], [0, 0, 0, *Q_ID], [9], "base_link", "PHASE_"),
    ],
)
def test_invalid_trajectories_are_rejected(t, poses, phase, frame, phrase) -> None:
    with pytest.raises(InvalidTrajectoryError, match=phrase):
        StreamSchedule.from_arrays(
            np.array(t), np.array(poses, float), np.array(phase, np.uint8), frame_id=frame
        )


def test_monitor_reports_force_and_tracking_violations_and_peaks() -> None:
    m = LimitMonitor(max_force=20.0, max_tracking_error=0.05)
    assert m.check(np.zeros(3), np.array([0.01, 0, 0]), np.array([0, 0, 10.0])) is None
    v = m.check(np.zeros(3), np.zeros(3), np.array([0, 15.0, 15.0]))
    assert v is not None and v.code == FORCE_LIMIT and "21.2 N" in v.message
    v = m.check(np.zeros(3), np.array([0, 0.06, 0]), None)
    assert v is not None and v.code == TRACKING_ERROR
    assert m.peak_force == pytest.approx(math.hypot(15, 15)) and m.peak_tracking_error == pytest.approx(0.06)
    assert m.check(np.zeros(3), None, None) is None  # nothing measured yet: nothing to judge
    with pytest.raises(ArmDriverError, match="max_force"):
        LimitMonitor(max_force=0.0, max_tracking_error=0.1)


def test_retract_rises_along_up_smoothly_and_keeps_orientation() -> None:
    start = np.array([0.2, 0.3, 0.05, 0.0, 1.0, 0.0, 0.0])
    s = retract_schedule(start, up=(0.0, 0.0, 2.0), height=0.1, speed=0.1, period=0.01)
    assert s.duration == pytest.approx(1.875)
    np.testing.assert_allclose(s.poses[0], start)
    np.testing.assert_allclose(s.poses[-1, :3], [0.2, 0.3, 0.15], atol=1e-12)
    np.testing.assert_allclose(s.poses[:, 3:], np.broadcast_to(start[3:], (len(s.poses), 4)))
    v = np.diff(s.poses[:, 2]) / np.diff(s.time_from_start)
    assert np.all(v >= 0) and v.max() <= 0.1 + 1e-3 and v[0] < 1e-3 and v[-1] < 1e-3
    with pytest.raises(ArmDriverError, match="positive"):
        retract_schedule(start, height=0.0)


def _free_then_contact() -> StreamSchedule:
    """2 s of APPROACH (0), then 1 s of PENETRATE (1), then 1 s of TO_MEASURE (5); samples every 0.5 s."""
    t = np.arange(0.0, 4.0 + 1e-9, 0.5)
    phase = np.where(t < 2.0, 0, np.where(t < 3.0, 1, 5)).astype(np.uint8)
    poses = np.tile([0.0, 0.0, 0.0, *Q_ID], (t.size, 1))
    poses[:, 0] = t
    return StreamSchedule.from_arrays(t, poses.ravel(), phase)


def test_clock_runs_at_wall_rate_while_the_arm_follows() -> None:
    clock = StreamClock(_free_then_contact(), slow_error=0.04, stop_error=0.08, gate_tolerance=0.01)
    assert clock.gates == [2.0]
    for _ in range(10):
        clock.advance(0.1, 0.0)
    assert clock.t == pytest.approx(1.0)
    assert clock.held == 0.0


def test_clock_slows_and_stops_with_free_space_tracking_error() -> None:
    clock = StreamClock(_free_then_contact(), slow_error=0.04, stop_error=0.08)
    clock.advance(0.1, 0.06)  # half way between slow and stop: half rate
    assert clock.t == pytest.approx(0.05)
    clock.advance(0.1, 0.10)  # beyond stop_error: the clock waits
    clock.advance(0.1, 0.10)
    assert clock.t == pytest.approx(0.05)
    assert clock.held == pytest.approx(0.2)
    clock.advance(0.1, 0.01)  # caught up: full rate again, no longer held
    assert clock.t == pytest.approx(0.15)
    assert clock.held == 0.0


def test_an_arm_pinned_just_short_of_stop_error_counts_as_held() -> None:
    # the soil holds the arm 0.0799 m behind: the target inches forward at 0.25 % of the rate
    clock = StreamClock(_free_then_contact(), slow_error=0.04, stop_error=0.08)
    for _ in range(60):
        clock.advance(0.1, 0.0799)
    assert clock.t < 0.05
    assert clock.held == pytest.approx(6.0)  # a stall limit of 5 s fires
    clock.advance(0.1, 0.07)  # 25 % of the rate: moving again
    assert clock.held == 0.0


def test_clock_holds_at_the_contact_gate_until_the_arm_settles() -> None:
    clock = StreamClock(
        _free_then_contact(), slow_error=0.04, stop_error=0.08, gate_tolerance=0.01, gate_timeout=1.0
    )
    for _ in range(25):
        clock.advance(0.1, 0.03)  # lagging 3 cm: free space runs on, but the gate waits
    assert clock.t == pytest.approx(2.0)
    assert clock.at_gate
    clock.advance(0.1, 0.005)  # settled: the gate opens and the contact phase starts
    assert not clock.at_gate and clock.t == pytest.approx(2.1)
    # in the contact phase a large error (the soil deflecting a soft scoop) does not slow it
    clock.advance(0.5, 0.5)
    assert clock.t == pytest.approx(2.6)
    # the gate also opens after gate_timeout when the arm never settles
    late = StreamClock(_free_then_contact(), gate_tolerance=0.01, gate_timeout=1.0)
    times = [late.advance(0.1, 0.05) for _ in range(35)]
    assert max(times) > 2.0 and times.count(2.0) >= 10


def test_clock_rejects_bad_thresholds() -> None:
    with pytest.raises(ArmDriverError, match="slow_error < stop_error"):
        StreamClock(_free_then_contact(), slow_error=0.1, stop_error=0.05)
