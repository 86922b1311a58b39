"""The preflight's sampler on a live ROS graph: a topic that starts late is sampled until it has a rate."""

from __future__ import annotations

import dataclasses
import time

import pytest
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import CameraInfo

from controller_manager_msgs.srv import ListControllers
from scoop_experiments.check_cell import RATE_MESSAGES, SAMPLE_PATIENCE, sample_cell
from scoop_experiments.preflight import CellExpectation

pytestmark = pytest.mark.graph


def expectation() -> CellExpectation:
    """What the sim graph expects, less the services this test does not serve (F/T zeroing, driver)."""
    from scoop_experiments.check_cell import expectation_from_graph

    return dataclasses.replace(expectation_from_graph("sim_mission"), zero_ft_service="", driver_node="")


def test_a_topic_whose_messages_come_late_is_sampled_until_it_has_a_rate(ros_context):
    import rclpy

    expect = expectation()
    node = rclpy.create_node("check_cell_sampling_test", context=ros_context)
    node.create_service(
        ListControllers, f"{expect.controller_manager}/list_controllers", lambda req, res: res
    )
    pub = node.create_publisher(CameraInfo, expect.info_topic, 10)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    duration, late_s, period_s = 1.0, 1.3, 0.1  # the first camera_info only after the sampling time
    t0 = time.monotonic()
    sent = [0]

    def wait(dt: float) -> None:  # spins the node, and publishes as a camera that starts late
        end = time.monotonic() + dt
        while time.monotonic() < end:
            now = time.monotonic() - t0
            if now >= late_s + sent[0] * period_s:
                pub.publish(CameraInfo(width=expect.width, height=expect.height))
                sent[0] += 1
            executor.spin_once(timeout_sec=0.01)

    try:
        snap = sample_cell(node, expect, duration, False, wait)
        took = time.monotonic() - t0
    finally:
        executor.remove_node(node)
        executor.shutdown()
        node.destroy_node()
    info = snap.topics[expect.info_topic]
    assert info.received >= RATE_MESSAGES, f"{info.received} camera_info in {took:.1f} s (sent {sent[0]})"
    assert info.rate_hz == pytest.approx(1.0 / period_s, rel=0.5)
    assert snap.camera_info is not None and snap.camera_info.width == expect.width
    # the other topics never publish: sampling gives up at SAMPLE_PATIENCE x duration, not later
    assert snap.topics[expect.color_topic].received == 0
    assert took < SAMPLE_PATIENCE * duration + 2.0
