"""A starved simulator that steps a burst takes no new target meanwhile: the arm must hold the
last target, not coast past it on that target's fed-forward twist.

The node runs in this process, unspun, its tick called by hand (as in test_state_rate.py). A
target stream moves the tool up at 0.3 m/s; then one tick steps a 0.3 s backlog with no newer
target. Before the feed-forward expired within a burst, the arm went on at the stream's speed
for the whole burst (CI: 0.13-0.15 m beyond a held target, a free-space TRACKING_ERROR).
"""

from __future__ import annotations

import time

import numpy as np
from builtin_interfaces.msg import Time
from std_msgs.msg import Header

from scoop_sim import conversions as conv
from scoop_sim.sim_node import SimNode

SPEED = 0.3  # m/s, up in the tray frame
PERIOD = 0.01  # s, the arm driver's 100 Hz stream


def _stamp(t: float) -> Time:
    ns = round(t * 1e9)
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _step(sim: SimNode, seconds: float) -> None:
    """One tick that steps ``seconds`` of physics, whatever the wall clock did meanwhile."""
    sim._wall0, sim._sim0 = time.monotonic(), sim.sim.time + seconds + 1e-6
    sim._tick()


def test_a_burst_of_steps_without_a_new_target_holds_the_last_target(ros_context):
    sim = SimNode(context=ros_context)
    try:
        ctl = sim.controller
        ctl.activate()
        T0 = sim.sim.tool_pose()
        target = T0.copy()
        for k in range(40):  # 0.4 s of a stream moving up, one target per simulated period
            target = T0.copy()
            target[2, 3] += SPEED * PERIOD * k
            header = Header(stamp=_stamp(100.0 + sim.sim.time), frame_id="base_link")  # /clock-like
            ctl._on_target(conv.pose_stamped(ctl.T_base_tray @ target, header))
            _step(sim, PERIOD)
        assert np.linalg.norm(ctl.sim.controller.target_twist[:3]) > 0.5 * SPEED  # fed forward
        _step(sim, 0.3)  # starved: 0.3 s of physics in one tick, no target meanwhile
        past = sim.sim.tool_pose()[2, 3] - target[2, 3]
        assert past < 0.02, f"the tool coasted {past:.3f} m past the held target"
    finally:
        for node in (sim.controller, sim.controller_manager, sim):
            node.destroy_node()
