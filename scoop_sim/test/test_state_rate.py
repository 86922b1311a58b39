"""The simulator's state streams keep their rate in simulated time when it steps in bursts.

A starved simulator process runs few timer ticks, and each catches up by many physics steps at
once (up to 0.4 s). ros2_control under a simulator publishes the broadcasters' state every
update period of simulated time, so a consumer on /clock (the arm driver's state_timeout, the
preflight's 5 Hz minimum) sees the same rate however loaded the machine is. Before, the node
published once per tick: one state for 0.4 s of simulated time, and the preflight measured
2.1-3.2 Hz of /clock in CI. The node runs in this process, unspun, and its tick is called by hand.
"""

from __future__ import annotations

import time

from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState

from scoop_sim.sim_node import WRENCH_TOPIC, SimNode


def _wait(predicate, timeout: float, what: str) -> None:
    end = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < end, what
        time.sleep(0.02)


def test_a_burst_of_physics_steps_publishes_the_state_of_every_period(ros_context, ros_node):
    sim = SimNode(context=ros_context)
    try:
        rate = float(sim.get_parameter("state_rate").value)
        joints: list[JointState] = []
        wrenches: list[WrenchStamped] = []
        ros_node.create_subscription(JointState, "/joint_states", joints.append, 200)
        ros_node.create_subscription(WrenchStamped, WRENCH_TOPIC, wrenches.append, 200)
        _wait(
            lambda: (
                sim.joint_pub.get_subscription_count() > 0 and sim.wrench_pub.get_subscription_count() > 0
            ),
            10.0,
            "the test's subscribers were not matched within 10 s",
        )
        sim._tick()  # in step with the wall clock from here
        time.sleep(0.5)
        n_joints, n_wrenches, steps = len(joints), len(wrenches), sim._clock_steps
        sim._sim0 += 0.4  # the process was starved: 0.4 s more of simulated time to catch up in one tick
        sim._tick()
        stepped_s = (sim._clock_steps - steps) * sim.sim.dt
        assert stepped_s >= 0.39, f"the tick stepped {stepped_s:.3f} s, expected the 0.4 s backlog"
        expected = stepped_s * rate
        _wait(lambda: len(joints) - n_joints >= expected - 2, 10.0, f"{len(joints) - n_joints} joint states")
        time.sleep(0.3)  # nothing more than the burst's own
        got_joints, got_wrenches = len(joints) - n_joints, len(wrenches) - n_wrenches
        assert abs(got_joints - expected) <= 2, (got_joints, expected)
        assert abs(got_wrenches - expected) <= 2, (got_wrenches, expected)
    finally:
        for node in (sim.controller, sim.controller_manager, sim):
            node.destroy_node()
