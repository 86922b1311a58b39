"""The pure core of the Foxglove bridge: which topics go out, how often, and with which schema.

``foxglove_bridge_node`` forwards ROS topics to the Foxglove app unchanged: each topic's
serialized CDR bytes on a WebSocket channel with message encoding ``cdr`` and a ``ros2msg``
schema (the concatenated definition of :func:`scoop_node.ros2msg.message_definition`, what
``ros2 bag`` writes), so the app decodes every type itself and the bridge needs no code per
type. This module decides, without rclpy:

- :class:`TopicFilter`: a topic is forwarded when one of the allow-list's regular
  expressions matches its whole name (:data:`DEFAULT_TOPICS`: what the layout in
  ``config/foxglove_layout.json`` shows, and the cell's state);
- :func:`channel_spec`: a topic and its ROS type name -> the channel to advertise;
- :class:`RateGate`: at most ``max_rate`` messages per second and topic (0: all).

The bridge's graph entry is one file, ``config/foxglove_bridge.yaml`` (:data:`BRIDGE_GRAPH`):
``scoop_launch foxglove_bridge`` starts it beside a running graph, and ``--foxglove [PORT]`` of
``scoop_launch`` / ``scoop_mission`` (``foxglove:=PORT`` of the launch file) adds it to the graph
they start (:func:`scoop_bringup.launch_cli.with_foxglove`).
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from scoop_bringup.errors import BringupError
from scoop_node.ros2msg import message_class, message_definition

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
MESSAGE_ENCODING = "cdr"
SCHEMA_ENCODING = "ros2msg"
SUBPROTOCOL = "foxglove.sdk.v1"  # the WebSocket subprotocol: foxglove.websocket.v1 renamed (same messages)
BRIDGE_GRAPH = "foxglove_bridge"  # the graph file of config/ holding the bridge's node

# Regular expressions, each matched against a whole topic name.
DEFAULT_TOPICS = (
    r"/camera/camera/color/(image_raw|camera_info)",
    r"/camera/camera/aligned_depth_to_color/image_raw",
    r"/scoop_mission/posterior/(ucb|mean|std)(/raw)?",
    r"/scoop_mission/(decision_markers|planned_trajectory|planned_path)",
    r"/scoop/outcomes",
    r"/force_torque_sensor_broadcaster/wrench",
    r"/cartesian_compliance_controller/(current_pose|target_frame)",
    r"/joint_states",
    r"/scoop_sim/ground_truth",
    r"/diagnostics",
    r"/tf(_static)?",
)


def patterns_problem(patterns: Iterable[str]) -> str:
    """ "" if every pattern is a non-empty regular expression, else what is wrong with the first
    that is not."""
    for pattern in patterns:
        if not pattern:
            return "an empty topic pattern would match nothing; drop it from the list"
        try:
            re.compile(pattern)
        except re.error as exc:
            return f"topic pattern {pattern!r} is not a regular expression: {exc}"
    return ""


class TopicFilter:
    """The allow-list: a topic passes when one pattern matches its whole name.

    Args:
        patterns: regular expressions (Python ``re`` syntax), e.g. ``/scoop_mission/.*``.

    Raises:
        BringupError: a pattern is empty or not a valid regular expression (names which).
    """

    def __init__(self, patterns: Iterable[str]) -> None:
        self.patterns = tuple(patterns)
        if why := patterns_problem(self.patterns):
            raise BringupError(why)
        self._compiled = tuple(re.compile(p) for p in self.patterns)

    def allows(self, topic: str) -> bool:
        """Whether ``topic`` is forwarded."""
        return any(p.fullmatch(topic) for p in self._compiled)

    def select(self, topics: Iterable[tuple[str, Sequence[str]]]) -> dict[str, str]:
        """The forwarded topics of a graph listing (name, [type names]) -> their one type.

        A topic published with more than one type is left out (a channel has one schema)."""
        return {name: types[0] for name, types in topics if len(types) == 1 and self.allows(name)}


@dataclass(frozen=True)
class ChannelSpec:
    """One WebSocket channel: a ROS topic's CDR bytes under its ros2msg schema."""

    topic: str
    type_name: str  # the ROS type, pkg/msg/Name
    schema_name: str  # pkg/msg/Name
    schema_text: str  # the concatenated .msg definitions
    message_encoding: str = MESSAGE_ENCODING
    schema_encoding: str = SCHEMA_ENCODING


def channel_spec(topic: str, type_name: str) -> ChannelSpec:
    """The channel of ``topic`` carrying ``type_name`` (``pkg/msg/Name``).

    Raises:
        scoop_node.ros2msg.MessageTypeError: the type is not an installed message.
    """
    schema_name, text = message_definition(message_class(type_name))
    return ChannelSpec(topic=topic, type_name=type_name, schema_name=schema_name, schema_text=text)


class RateGate:
    """At most ``max_rate`` messages per second on each topic: a message is let through when at
    least 1 / max_rate s passed since the last one let through on its topic.

    Args:
        max_rate: Hz per topic; 0 lets everything through.
    """

    def __init__(self, max_rate: float) -> None:
        if not max_rate >= 0:
            raise BringupError(f"max_rate must be >= 0 Hz, got {max_rate}")
        self.max_rate = float(max_rate)
        self._last: dict[str, float] = {}

    def admit(self, topic: str, now: float) -> bool:
        """Whether a message of ``topic`` arriving at ``now`` (monotonic s) goes out."""
        if self.max_rate == 0:
            return True
        last = self._last.get(topic)
        if last is not None and now - last < 1.0 / self.max_rate:
            return False
        self._last[topic] = now
        return True

    def forget(self, topic: str) -> None:
        """Drop a topic's history (its channel closed)."""
        self._last.pop(topic, None)
