"""A node's /diagnostics publisher: its status every diagnostics.period s (0 switches it off,
a change applies at once), and timed callbacks that count requests and remember errors."""

from __future__ import annotations

import threading
import time

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from scoop_node import NodeError, Parameters
from scoop_node.diagnostics import DIAGNOSTIC_PARAMETERS, DIAGNOSTICS_TOPIC, Diagnostics
from scoop_node.health import Level


@pytest.fixture
def context(ros_domain_id):
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros_domain_id)  # this process's domain, loopback discovery
    yield ctx
    rclpy.try_shutdown(context=ctx)


class Spinner:
    def __init__(self, context, *nodes) -> None:
        self.executor = SingleThreadedExecutor(context=context)
        for n in nodes:
            self.executor.add_node(n)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        while not self.stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        self.stop.set()
        self.thread.join(timeout=5)
        self.executor.shutdown()


def _node(context, period: float) -> tuple[Node, Diagnostics]:
    node = Node(
        "diag_test", context=context, parameter_overrides=[Parameter("diagnostics.period", value=period)]
    )
    Parameters(node, DIAGNOSTIC_PARAMETERS)
    return node, Diagnostics(node)


def _listen(context) -> tuple[Node, list[DiagnosticArray]]:
    listener = Node("diag_listener", context=context)
    got: list[DiagnosticArray] = []
    listener.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, got.append, 10)
    return listener, got


def _wait(predicate, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.02)
    return False


def test_a_node_publishes_its_status_every_period_and_stops_at_zero(context):
    node, diagnostics = _node(context, 0.1)
    diagnostics.health.set_state(Level.WARN, "no model loaded")
    diagnostics.health.set("model", "default")
    listener, got = _listen(context)
    spin = Spinner(context, node, listener)
    try:
        assert _wait(lambda: len(got) >= 3, 10.0), len(got)
        status = got[-1].status[0]
        assert status.name == "diag_test" and status.hardware_id == "/diag_test"
        assert status.level == DiagnosticStatus.WARN and status.message == "no model loaded"
        assert {kv.key: kv.value for kv in status.values}["model"] == "default"
        node.set_parameters([Parameter("diagnostics.period", value=0.0)])
        time.sleep(0.3)  # anything in flight arrives
        n = len(got)
        time.sleep(0.5)
        assert len(got) == n and diagnostics.period == 0.0
        node.set_parameters([Parameter("diagnostics.period", value=0.05)])
        assert _wait(lambda: len(got) >= n + 3, 10.0)
    finally:
        spin.close()
        node.destroy_node()
        listener.destroy_node()


def test_a_period_outside_its_range_is_refused(context):
    node, diagnostics = _node(context, 1.0)
    result = node.set_parameters([Parameter("diagnostics.period", value=-1.0)])[0]
    assert not result.successful and diagnostics.period == 1.0
    node.destroy_node()


def test_a_node_without_the_parameter_is_told_to_declare_it(context):
    node = Node("undeclared", context=context)
    with pytest.raises(NodeError, match=r"diagnostics\.period"):
        Diagnostics(node)
    node.destroy_node()


class Response:
    def __init__(self, code: int = 0, msg: str = "") -> None:
        self.error_code, self.error_msg = code, msg


def test_timed_callbacks_count_requests_and_remember_the_last_error(context):
    node, diagnostics = _node(context, 0.0)
    calls = diagnostics.health.call("~/do")
    do = diagnostics.timed("~/do", lambda request, response: response)
    do(None, Response())
    do(None, Response(4, "outside the tray"))
    assert (calls.count, calls.failures) == (2, 1)
    report = dict(diagnostics.health.report().values)
    assert report["last error"] == "~/do: code 4: outside the tray"

    async def slow(goal):
        return Response()

    timed = diagnostics.timed("~/act", slow)
    coroutine = timed(None)
    with pytest.raises(StopIteration):
        coroutine.send(None)
    assert diagnostics.health.call("~/act").count == 1

    def broken(request, response):
        raise RuntimeError("bug")

    with pytest.raises(RuntimeError):
        diagnostics.timed("~/broken", broken)(None, None)
    assert dict(diagnostics.health.report().values)["last error"] == "~/broken: RuntimeError: bug"
    array = diagnostics.publish()
    assert array.status[0].level == DiagnosticStatus.WARN
    node.destroy_node()
