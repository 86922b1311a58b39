"""``/diagnostics`` from every node: one ``diagnostic_msgs/DiagnosticStatus`` per node and period.

A node adds the shared parameter and one :class:`Diagnostics`, then tells its :class:`Health`
what happens (the core, :mod:`scoop_node.health`)::

    PARAMETERS = (..., *DIAGNOSTIC_PARAMETERS)

    class MyNode(Node):
        def __init__(self) -> None:
            ...
            self.diagnostics = Diagnostics(self)
            frames = self.diagnostics.health.topic("/camera/.../image_raw", max_age=2.0)
            self.create_subscription(Image, topic, lambda m: (frames.tick(), self._on_image(m)), 2)
            self.create_service(Srv, "~/do", self.diagnostics.timed("~/do", self._on_do))

Every ``diagnostics.period`` s (a steady-clock timer, so a node on simulated time reports even
while the simulator stalls; 0 switches the reports off, a change applies at once) the node
publishes a DiagnosticArray on ``/diagnostics`` holding its status: name = the node's name,
hardware_id = its fully qualified name, level and sentence from :meth:`Health.report`, and
the key/value pairs (topic rates and ages, request counts and latencies, last error, the
node's own values). :meth:`Diagnostics.timed` wraps a service or action callback (plain or
``async``) so that each request's latency is recorded and a response or result with a
non-zero ``error_code`` becomes the node's last error.
"""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from scoop_node.errors import NodeError
from scoop_node.health import Health, Report, response_error
from scoop_node.params import Param

DIAGNOSTICS_TOPIC = "/diagnostics"
PERIOD_PARAMETER = "diagnostics.period"
DIAGNOSTIC_PARAMETERS = (
    Param(
        PERIOD_PARAMETER,
        "float",
        1.0,
        "s between this node's statuses on /diagnostics (diagnostic_msgs/DiagnosticArray); 0 = none",
        range=(0.0, 3600.0),
    ),
)


def status_message(report: Report, name: str, hardware_id: str) -> DiagnosticStatus:
    """A Report as a DiagnosticStatus (level as the message's byte)."""
    return DiagnosticStatus(
        level=bytes([int(report.level)]),
        name=name,
        message=report.message,
        hardware_id=hardware_id,
        values=[KeyValue(key=k, value=v) for k, v in report.values],
    )


class Diagnostics:
    """A node's ``/diagnostics`` publisher around its :class:`Health`.

    Args:
        node: the node; its spec must hold :data:`DIAGNOSTIC_PARAMETERS`.
        health: the node's Health (default: a new one named after the node).

    Raises:
        NodeError: the node has no ``diagnostics.period`` parameter.
    """

    def __init__(self, node: Node, health: Health | None = None) -> None:
        if not node.has_parameter(PERIOD_PARAMETER):
            raise NodeError(
                f"{node.get_name()}: declare {PERIOD_PARAMETER} (add scoop_node.diagnostics.DIAGNOSTIC_PARAMETERS "
                "to the node's spec) before creating its Diagnostics"
            )
        self.node = node
        self.health = health or Health(node.get_fully_qualified_name())
        self.name = node.get_name()
        self.hardware_id = node.get_fully_qualified_name()
        self._publisher = node.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        self._group = MutuallyExclusiveCallbackGroup()  # never waits behind the node's long callbacks
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._timer = None
        self.period = 0.0
        self._set_period(float(node.get_parameter(PERIOD_PARAMETER).value))
        node.add_post_set_parameters_callback(self._on_set)

    def _on_set(self, parameters) -> None:
        for p in parameters:
            if p.name == PERIOD_PARAMETER:
                self._set_period(float(p.value))

    def _set_period(self, period: float) -> None:
        if self._timer is not None:
            self.node.destroy_timer(self._timer)
            self._timer = None
        self.period = period
        if period > 0:
            self._timer = self.node.create_timer(
                period, self.publish, callback_group=self._group, clock=self._steady
            )

    def publish(self) -> DiagnosticArray:
        """Publish the node's status now (the timer calls this); returns the array sent."""
        msg = DiagnosticArray()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.status = [status_message(self.health.report(), self.name, self.hardware_id)]
        try:
            self._publisher.publish(msg)
        except Exception:  # the context is shutting down under the timer: nothing to report to
            if self.node.context.ok():
                raise
        return msg

    def timed(self, name: str, callback: Callable[..., Any]) -> Callable[..., Any]:
        """``callback`` (a service or action server callback, plain or async) with its requests
        counted and timed under ``name``; an answer with a non-zero ``error_code`` (or an
        exception) becomes the last error."""
        stats = self.health.call(name)
        health = self.health

        def done(started: float, answer: Any) -> Any:
            why = response_error(answer)
            stats.finish(started, ok=not why)
            if why:
                health.error(f"{name}: {why}")
            return answer

        def failed(started: float, exc: BaseException) -> None:
            stats.finish(started, ok=False)
            health.error(f"{name}: {type(exc).__name__}: {exc}")

        if inspect.iscoroutinefunction(callback):

            @functools.wraps(callback)
            async def timed_async(*args: Any, **kwargs: Any) -> Any:
                started = stats.start()
                try:
                    answer = await callback(*args, **kwargs)
                except BaseException as exc:
                    failed(started, exc)
                    raise
                return done(started, answer)

            return timed_async

        @functools.wraps(callback)
        def timed_sync(*args: Any, **kwargs: Any) -> Any:
            started = stats.start()
            try:
                answer = callback(*args, **kwargs)
            except BaseException as exc:
                failed(started, exc)
                raise
            return done(started, answer)

        return timed_sync

    def destroy(self) -> None:
        """Stop the reports (the node destroys the publisher with itself)."""
        if self._timer is not None:
            self.node.destroy_timer(self._timer)
            self._timer = None
