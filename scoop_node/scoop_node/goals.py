"""Action goals that run at most once although their answers may be lost.

Pure rclpy (an ActionClient and a wait function): used by the mission's arm-driver port, the
``scoop_mission`` CLI and the graph tests' helpers, so each of them sends a goal the same way.
"""

from __future__ import annotations

import time
import uuid
from collections.abc import Callable
from typing import Any

from rclpy.action import ActionClient
from rclpy.action.client import ClientGoalHandle
from unique_identifier_msgs.msg import UUID

__all__ = ["GOAL_RESEND_S", "send_goal_once"]

GOAL_RESEND_S = 8.0  # a goal left unanswered this long is sent again with the same goal id


def send_goal_once(
    client: ActionClient,
    action_type: Any,
    goal: Any,
    feedback_callback: Callable[[Any], None] | None,
    wait: Callable[[Any, float], bool],
    logger: Any = None,
    resend_s: float = GOAL_RESEND_S,
    total_s: float = 30.0,
) -> ClientGoalHandle | None:
    """Send an action goal so that it runs at most once; its goal handle, or None if unanswered.

    DDS drops a server's answer sent before it has matched a new client's response reader,
    which on a loaded machine takes longer than the server waits: the goal runs, the client
    never hears. So a goal left unanswered for ``resend_s`` is sent again with the SAME goal id:
    an action server accepts a goal id once, so a copy is either the first to arrive (accepted or
    rejected as usual) or rejected because the server already holds that id, and then the goal
    is followed by its id (result and cancel requests name the id; a server that never accepted
    it answers the result request with STATUS_UNKNOWN). ``wait(future, timeout)`` -> done?
    (it may raise to give up early, e.g. when the server's node is gone)."""
    goal_id = UUID(uuid=list(uuid.uuid4().bytes))
    end = time.monotonic() + total_s
    lost = False
    while time.monotonic() < end:
        sent = client.send_goal_async(goal, feedback_callback=feedback_callback, goal_uuid=goal_id)
        if wait(sent, max(0.0, min(resend_s, end - time.monotonic()))) and sent.result() is not None:
            handle = sent.result()
            if handle.accepted or not lost:
                return handle
            # Rejected after an unanswered copy: the server holds this id (or was busy and never
            # took it; the result request then says STATUS_UNKNOWN). Follow the goal by its id.
            response = action_type.Impl.SendGoalService.Response(accepted=True)
            return ClientGoalHandle(client, goal_id, response)
        lost = True
        if logger is not None and time.monotonic() < end:
            logger.warning(
                f"no answer to a goal within {resend_s:g} s; sending it again with the same goal id"
            )
    return None
