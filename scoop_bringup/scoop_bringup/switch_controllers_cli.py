"""``scoop_switch_controllers``: switch controllers in a controller manager, once, then exit.

The ROS part of :mod:`scoop_bringup.switch_controllers` (arguments, exit codes): waits for
``<controller_manager>/switch_controller``, sends one request, prints the manager's message and
every controller's state (``list_controllers``), and exits with the code of the answer. A graph
entry runs it as a one-shot (``required: false``, no respawn: its exit ends nothing), as a launch
file runs ros2_control's spawner.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

import rclpy
from rclpy.node import Node
from rclpy.utilities import remove_ros_args

from controller_manager_msgs.srv import ListControllers, SwitchController
from scoop_bringup.switch_controllers import (
    EXIT_NO_ANSWER,
    EXIT_NO_MANAGER,
    SwitchPlan,
    format_controllers,
    outcome,
    parse_plan,
)

LIST_TIMEOUT_S = 10.0  # s for the list_controllers answer after the switch (only printed)


def _call(node: Node, client, request, timeout_s: float):
    """The response, or None when none came within ``timeout_s``."""
    future = client.call_async(request)
    rclpy.spin_until_future_complete(node, future, timeout_sec=timeout_s)
    return future.result() if future.done() else None


def switch(node: Node, plan: SwitchPlan) -> int:
    """Run one plan from ``node``; prints what happened and returns the exit code."""
    client = node.create_client(SwitchController, plan.switch_service)
    print(f"[scoop_switch_controllers] {plan.describe()}", flush=True)
    if not client.wait_for_service(timeout_sec=plan.manager_timeout_s):
        print(
            f"[scoop_switch_controllers] {plan.switch_service} did not appear within "
            f"{plan.manager_timeout_s:g} s: is the controller manager running in this ROS_DOMAIN_ID?",
            flush=True,
        )
        return EXIT_NO_MANAGER
    # the manager may wait switch_timeout for pending controllers: allow that and a margin
    response = _call(node, client, plan.request(), plan.switch_timeout_s + 10.0)
    if response is None:
        print(f"[scoop_switch_controllers] {plan.switch_service} did not answer", flush=True)
        return EXIT_NO_ANSWER
    lister = node.create_client(ListControllers, plan.list_service)
    if lister.wait_for_service(timeout_sec=LIST_TIMEOUT_S):
        listed = _call(node, lister, ListControllers.Request(), LIST_TIMEOUT_S)
        if listed is not None:
            print(format_controllers((c.name, c.type, c.state) for c in listed.controller), flush=True)
    code, text = outcome(response.ok, response.message)
    # last, so a supervisor that reports a one-shot's last line shows the answer
    print(f"[scoop_switch_controllers] {text.replace(chr(10), '; ')}", flush=True)
    return code


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv if argv is None else argv)
    plan = parse_plan(remove_ros_args(argv)[1:])  # exits 2 on bad arguments, before ROS starts
    rclpy.init(args=argv)
    node = rclpy.create_node("scoop_switch_controllers")
    try:
        return switch(node, plan)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
