"""The planner's result codes, read from the scoop_msgs constants (their one source).

``MissionCode`` is CollectSample's result codes, ``OutcomeCode`` ScoopOutcome's and ``PlanCode``
PlanScoopTrajectory's: a constant added to or renumbered in a message definition is here at
once, and no table in the planner repeats a number. Pure Python (the message classes, no rclpy).
"""

from __future__ import annotations

from enum import IntEnum

from scoop_msgs.action import CollectSample
from scoop_msgs.msg import ScoopOutcome
from scoop_msgs.srv import PlanScoopTrajectory

__all__ = ["MissionCode", "OutcomeCode", "PlanCode", "code_enum"]


def code_enum(name: str, constants_of: type, doc: str) -> type[IntEnum]:
    """An IntEnum of the integer constants (UPPER_CASE names) of a generated message class."""
    members = {}
    for attr in dir(constants_of):
        value = getattr(constants_of, attr)
        if attr.isupper() and isinstance(value, int) and not isinstance(value, bool):
            members[attr] = value
    enum = IntEnum(name, sorted(members.items(), key=lambda kv: kv[1]), module=__name__, qualname=name)
    enum.__doc__ = doc
    return enum


MissionCode = code_enum(
    "MissionCode", CollectSample.Result, "Result codes of a mission (CollectSample.Result)."
)
OutcomeCode = code_enum("OutcomeCode", ScoopOutcome, "Codes of one attempt's outcome (ScoopOutcome).")
PlanCode = code_enum(
    "PlanCode", PlanScoopTrajectory.Response, "Trajectory planning codes (PlanScoopTrajectory)."
)
