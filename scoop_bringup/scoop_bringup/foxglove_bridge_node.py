"""``foxglove_bridge_node`` (``/scoop_foxglove``): the graph's topics, live in the Foxglove app.

Runs foxglove-sdk's WebSocket server (``ws://host:port``, the Foxglove WebSocket protocol; the
SDK names it ``foxglove.sdk.v1`` and refuses clients that ask only for its old name
``foxglove.websocket.v1``) and forwards every topic of the graph whose name the ``topics``
allow-list matches, without any code per message type: each topic becomes a channel with
message encoding ``cdr`` and its ``ros2msg`` schema (the concatenated .msg definitions, as
``ros2 bag`` writes them), and the bridge hands over the serialized bytes it receives (a
generic ``raw=True`` subscription to the message class named by the topic's type). The
Foxglove app decodes them itself.

Every ``discovery_period`` s the bridge looks at the graph: a new allowed topic is advertised
(topics appearing later are picked up), a topic gone from the graph is unadvertised, and a
topic is subscribed in ROS only while a client subscribes to its channel (so unseen camera
images cost nothing). The subscription's QoS follows the topic's publishers: transient-local
when they all are (the mission's latched posterior, markers and outcomes reach a client that
connects later), best-effort when one is. At most ``max_rate`` messages per second and topic
go out; each message carries its receive time (the node's clock, ns) as its log time.

Open it in the Foxglove app: *Open connection* -> *Foxglove WebSocket* -> ``ws://127.0.0.1:8765``,
then import the layout ``config/foxglove_layout.json`` (scoop_bringup's README).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import foxglove
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from scoop_bringup.errors import BringupError
from scoop_bringup.foxglove_bridge import (
    DEFAULT_HOST,
    DEFAULT_PORT,
    DEFAULT_TOPICS,
    ChannelSpec,
    RateGate,
    TopicFilter,
    channel_spec,
    patterns_problem,
)
from scoop_node import Param, Parameters, run
from scoop_node.diagnostics import DIAGNOSTIC_PARAMETERS, Diagnostics
from scoop_node.health import Level
from scoop_node.ros2msg import MessageTypeError, message_class

NODE_NAME = "scoop_foxglove"
VOLATILE_DEPTH = 10  # subscription queue of a volatile topic, messages
LATCHED_DEPTH = 100  # of a transient-local one: the mission's outcomes keep 100

PARAMETERS = (
    Param(
        "host",
        "str",
        DEFAULT_HOST,
        "address the WebSocket server listens on (127.0.0.1: this computer only; 0.0.0.0: every interface)",
        read_only=True,
    ),
    Param(
        "port",
        "int",
        DEFAULT_PORT,
        "TCP port of the WebSocket server (0: a free one, logged at start)",
        range=(0, 65535),
        read_only=True,
    ),
    Param(
        "topics",
        "str[]",
        list(DEFAULT_TOPICS),
        "allow-list: regular expressions; a topic is forwarded when one matches its whole name",
        check=patterns_problem,
        constraint="valid regular expressions",
    ),
    Param(
        "max_rate",
        "float",
        30.0,
        "most messages forwarded per second and topic, Hz (0 = every message)",
        range=(0.0, 10000.0),
    ),
    Param(
        "discovery_period",
        "float",
        0.5,
        "s between looks at the graph's topics and at the clients' subscriptions",
        range=(0.05, 60.0),
        read_only=True,
    ),
    *DIAGNOSTIC_PARAMETERS,
)


def subscription_qos(publishers: list) -> QoSProfile:
    """The QoS that receives from every publisher of a topic (rclpy TopicEndpointInfo list):
    transient-local when they all are, best-effort when one is, else reliable and volatile."""
    profiles = [p.qos_profile for p in publishers]
    latched = bool(profiles) and all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in profiles)
    best_effort = any(q.reliability == ReliabilityPolicy.BEST_EFFORT for q in profiles)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=LATCHED_DEPTH if latched else VOLATILE_DEPTH,
        reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


class _Forward:
    """One forwarded topic: its channel and, while a client listens, its ROS subscription."""

    def __init__(self, spec: ChannelSpec, channel: foxglove.Channel) -> None:
        self.spec = spec
        self.channel = channel
        self.subscription = None
        self.count = 0


class FoxgloveBridgeNode(Node):
    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        self.params = Parameters(self, PARAMETERS, apply=self._apply)
        self.diagnostics = Diagnostics(self)
        self._filter = TopicFilter(self.params["topics"])
        self._gate = RateGate(self.params["max_rate"])
        self._forwards: dict[str, _Forward] = {}
        self._skipped: dict[str, str] = {}  # topic -> why it is not forwarded (said once)
        self._dropped = 0
        self._foxglove = foxglove.Context()  # this node's channels reach only this node's server
        host, port = self.params["host"], self.params["port"]
        try:
            self._server = foxglove.start_server(
                name=self.get_fully_qualified_name(), host=host, port=port, context=self._foxglove
            )
        except RuntimeError as exc:  # foxglove's FoxgloveError: the address is taken or invalid
            raise BringupError(f"cannot serve Foxglove on ws://{host}:{port}: {exc}") from None
        self.url = f"ws://{host}:{self._server.port}"
        health = self.diagnostics.health
        health.set("url", self.url)
        health.add_values(self._values)
        self._refresh()
        self.create_timer(self.params["discovery_period"], self._refresh)
        self.get_logger().info(
            f"serving the graph's topics to Foxglove on {self.url} ({len(self._forwards)} channels so far)"
        )

    # -- parameters -------------------------------------------------------------------------------
    def _apply(self, changes: dict) -> None:
        if "topics" in changes:
            self._filter = TopicFilter(changes["topics"])
            self._skipped.clear()
        if "max_rate" in changes:
            self._gate = RateGate(changes["max_rate"])

    # -- the graph --------------------------------------------------------------------------------
    def _refresh(self) -> None:
        """Advertise new allowed topics, unadvertise gone ones, subscribe what clients watch."""
        wanted = self._filter.select(self.get_topic_names_and_types())
        for topic in [t for t, f in self._forwards.items() if wanted.get(t) != f.spec.type_name]:
            self._close(topic)
        for topic, type_name in wanted.items():
            if topic not in self._forwards and topic not in self._skipped:
                self._open(topic, type_name)
        for topic, forward in self._forwards.items():
            listened = forward.channel.has_sinks()
            if listened and forward.subscription is None:
                forward.subscription = self.create_subscription(
                    message_class(forward.spec.type_name),
                    topic,
                    self._forwarder(topic, forward),
                    subscription_qos(self.get_publishers_info_by_topic(topic)),
                    raw=True,
                )
            elif not listened and forward.subscription is not None:
                self.destroy_subscription(forward.subscription)
                forward.subscription = None
        self.diagnostics.health.set_state(
            Level.OK,
            f"serving {self.url}: {len(self._forwards)} topics advertised, "
            f"{sum(f.subscription is not None for f in self._forwards.values())} watched",
        )

    def _open(self, topic: str, type_name: str) -> None:
        try:
            spec = channel_spec(topic, type_name)
        except MessageTypeError as exc:
            self._skipped[topic] = str(exc)
            self.get_logger().warning(f"not forwarding {topic} ({type_name}): {exc}")
            return
        schema = foxglove.Schema(
            name=spec.schema_name, encoding=spec.schema_encoding, data=spec.schema_text.encode()
        )
        channel = foxglove.Channel(
            topic, schema=schema, message_encoding=spec.message_encoding, context=self._foxglove
        )
        self._forwards[topic] = _Forward(spec, channel)

    def _close(self, topic: str) -> None:
        forward = self._forwards.pop(topic)
        if forward.subscription is not None:
            self.destroy_subscription(forward.subscription)
        forward.channel.close()
        self._gate.forget(topic)

    def _forwarder(self, topic: str, forward: _Forward) -> Callable[[bytes], None]:
        def on_bytes(data: bytes) -> None:
            if not self._gate.admit(topic, time.monotonic()):
                self._dropped += 1
                return
            forward.channel.log(data, log_time=self.get_clock().now().nanoseconds)
            forward.count += 1

        return on_bytes

    def _values(self) -> list[tuple[str, object]]:
        watched = sorted(t for t, f in self._forwards.items() if f.subscription is not None)
        return [
            ("topics advertised", len(self._forwards)),
            ("topics watched", ", ".join(watched)),
            ("messages forwarded", sum(f.count for f in self._forwards.values())),
            ("messages dropped (max_rate)", self._dropped),
            ("topics skipped", "; ".join(f"{t}: {why}" for t, why in sorted(self._skipped.items()))),
        ]

    def destroy_node(self) -> None:
        self._server.stop()
        for topic in list(self._forwards):
            self._close(topic)
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    run(FoxgloveBridgeNode, args=args, executor="single", startup_errors=(BringupError,))


if __name__ == "__main__":
    main()
