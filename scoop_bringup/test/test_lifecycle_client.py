"""LifecycleClient (scoop_lifecycle, testing.activate) against a managed node whose answers get
lost: a server that has not yet matched a new client's reply reader drops the reply (rmw:
"failed to send response (timeout)"; CI saw it on a loaded machine)."""

from __future__ import annotations

import threading
import time

import pytest

pytest.importorskip("rclpy")

from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState

from scoop_bringup.lifecycle_node import RESEND_S, LifecycleClient

SILENT_S = 12.0  # how long the double sits on the requests it leaves unanswered


class LosesFirstReplies:
    """A lifecycle node's two services that answer neither the first get_state nor any
    change_state in time (the transition itself is done at once, as when only the reply is lost)."""

    def __init__(self, context, name: str) -> None:
        import rclpy
        from rclpy.callback_groups import ReentrantCallbackGroup
        from rclpy.executors import MultiThreadedExecutor

        self.node = rclpy.create_node(name, context=context)
        self.state = State.PRIMARY_STATE_UNCONFIGURED
        self.get_calls = 0
        self.change_calls = 0
        self.release = threading.Event()
        group = ReentrantCallbackGroup()
        self.node.create_service(GetState, f"{name}/get_state", self._get, callback_group=group)
        self.node.create_service(ChangeState, f"{name}/change_state", self._change, callback_group=group)
        self.executor = MultiThreadedExecutor(num_threads=6, context=context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def _get(self, _request, response):
        self.get_calls += 1
        if self.get_calls == 1:
            self.release.wait(SILENT_S)
        response.current_state.id = self.state
        response.current_state.label = {1: "unconfigured", 2: "inactive", 3: "active"}[self.state]
        return response

    def _change(self, request, response):
        self.change_calls += 1
        goal = {
            Transition.TRANSITION_CONFIGURE: State.PRIMARY_STATE_INACTIVE,
            Transition.TRANSITION_ACTIVATE: State.PRIMARY_STATE_ACTIVE,
        }
        response.success = request.transition.id in goal
        if response.success:
            self.state = goal[request.transition.id]
        self.release.wait(SILENT_S)
        return response

    def close(self) -> None:
        self.release.set()
        self.executor.shutdown(timeout_sec=2.0)
        self.node.destroy_node()
        self.thread.join(timeout=2.0)


def test_a_lost_answer_is_asked_again_and_a_lost_transition_answer_read_from_the_state(ros_context, ros_node):
    server = LosesFirstReplies(ros_context, "lossy_driver")
    client = LifecycleClient(ros_node, "/lossy_driver")
    try:
        t0 = time.monotonic()
        steps = client.bring_up(timeout=SILENT_S - 2.0)  # without asking again: no answer in time
        took = time.monotonic() - t0
    finally:
        client.destroy()
        server.close()
    assert steps == ["unconfigured", "configure", "inactive", "activate", "active"]
    assert server.get_calls >= 2 and server.change_calls == 2  # a transition is never sent twice
    assert took < 4 * RESEND_S + 4.0, f"bring-up took {took:.1f} s"
