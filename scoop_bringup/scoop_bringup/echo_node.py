"""``echo_node``: answers every scoop_msgs interface, for round-trip and bringup tests.

- every message type ``T``: subscribes ``~/in/T`` and republishes what it gets on ``~/out/T``;
- every service ``S`` on ``~/srv/S``: the response is filled deterministically from a seed
  derived from the serialised request, so the caller can check that the request arrived
  intact and the response came back intact;
- every action ``A`` on ``~/action/A``: ``feedback_count`` feedbacks ``feedback_period`` s
  apart, each filled from the goal's seed + i, then a result filled from the goal's seed;
  a cancelled goal ends CANCELED with a result filled from the seed + CANCEL_OFFSET.
"""

from __future__ import annotations

import time

from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node

from scoop_bringup.message_fill import fill_message, interface_types, seed_of
from scoop_node import Param, Parameters, run

CANCEL_OFFSET = 1_000_003
PARAMETERS = (
    Param("feedback_count", "int", 3, "feedback messages sent per action goal", range=(0, 100)),
    Param("feedback_period", "float", 0.1, "seconds between action feedbacks", range=(0.0, 10.0)),
)


def feedback_seed(goal_seed: int, index: int) -> int:
    return goal_seed + 1 + index


class EchoNode(Node):
    def __init__(self) -> None:
        super().__init__("scoop_echo")
        self.params = Parameters(self, PARAMETERS)
        group = ReentrantCallbackGroup()
        types = interface_types("scoop_msgs")
        self._keep = []
        for cls in types["msg"]:
            name = cls.__name__
            pub = self.create_publisher(cls, f"~/out/{name}", 10)
            self._keep.append(pub)
            self._keep.append(
                self.create_subscription(cls, f"~/in/{name}", pub.publish, 10, callback_group=group)
            )
        for cls in types["srv"]:
            self._keep.append(
                self.create_service(
                    cls, f"~/srv/{cls.__name__}", self._make_service(cls), callback_group=group
                )
            )
        for cls in types["action"]:
            self._keep.append(
                ActionServer(
                    self,
                    cls,
                    f"~/action/{cls.__name__}",
                    execute_callback=self._make_execute(cls),
                    goal_callback=lambda _goal: GoalResponse.ACCEPT,
                    cancel_callback=lambda _handle: CancelResponse.ACCEPT,
                    callback_group=group,
                )
            )
        self.get_logger().info(
            f"echoing {len(types['msg'])} messages, {len(types['srv'])} services, {len(types['action'])} actions"
        )

    def _make_service(self, cls):
        def handle(request, response):
            return fill_message(response, seed_of(request))

        return handle

    def _make_execute(self, cls):
        def execute(goal_handle):
            seed = seed_of(goal_handle.request)
            count = self.get_parameter("feedback_count").value
            period = self.get_parameter("feedback_period").value
            for i in range(count):
                deadline = time.monotonic() + period
                while time.monotonic() < deadline:
                    if goal_handle.is_cancel_requested:
                        goal_handle.canceled()
                        return fill_message(cls.Result(), seed + CANCEL_OFFSET)
                    time.sleep(0.01)
                goal_handle.publish_feedback(fill_message(cls.Feedback(), feedback_seed(seed, i)))
            if goal_handle.is_cancel_requested:
                goal_handle.canceled()
                return fill_message(cls.Result(), seed + CANCEL_OFFSET)
            goal_handle.succeed()
            return fill_message(cls.Result(), seed)

        return execute


def main(args: list[str] | None = None) -> None:
    run(EchoNode, args=args, executor="multi", threads=4)


if __name__ == "__main__":
    main()
