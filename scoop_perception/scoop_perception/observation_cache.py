"""The patch and volume nodes' bounded cache of observations heard on
``/scoop_capture/observation``, with the tray height map of each computed once.

Imports rclpy only through the node passed in.
"""

from __future__ import annotations

import threading

from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node

from scoop_msgs.msg import RGBDObservation
from scoop_node import Param
from scoop_node.health import Health
from scoop_perception.capture_node import observation_qos
from scoop_perception.conversions import observation_from_msg
from scoop_perception.errors import PerceptionError
from scoop_perception.observation import Observation
from scoop_perception.observation_store import ObservationStore

CACHE_PARAMETERS = (  # declared by the nodes that hold an ObservationCache
    Param(
        "observation_topic",
        "str",
        "/scoop_capture/observation",
        "observations to cache by id",
        read_only=True,
    ),
    Param("cache_size", "int", 20, "observations kept for lookup by id", range=(1, 1000), read_only=True),
    Param(
        "lookup_wait",
        "float",
        1.0,
        "how long a request waits for an id not yet received on observation_topic (s)",
        range=(0.0, 30.0),
    ),
)


class ObservationCache:
    """Subscribes to the capture node's observations and holds the newest ``cache_size``."""

    def __init__(self, node: Node, health: Health | None = None) -> None:
        """Subscribe on ``node``, which has declared :data:`CACHE_PARAMETERS`; arrivals are
        ticked on ``health``'s watch of the topic (not required: observations come on request)."""
        self._node = node
        self.store: ObservationStore[Observation] = ObservationStore(node.get_parameter("cache_size").value)
        self._lock = threading.Lock()
        topic = node.get_parameter("observation_topic").value
        self._watch = health.topic(topic, required=False) if health is not None else None
        if health is not None:
            health.add_values(lambda: [("observations cached", len(self.store))])
        node.create_subscription(
            RGBDObservation,
            node.get_parameter("observation_topic").value,
            self._on_observation,
            observation_qos(node.get_parameter("cache_size").value),
            callback_group=MutuallyExclusiveCallbackGroup(),
        )

    def _on_observation(self, msg: RGBDObservation) -> None:
        if self._watch is not None:
            self._watch.tick()
        try:
            observation = observation_from_msg(msg)
        except PerceptionError as error:
            self._node.get_logger().warning(f"ignoring observation {msg.id!r}: {error}")
            return
        if not observation.observation_id:
            self._node.get_logger().warning("ignoring an observation without id")
            return
        self.store.add(observation.observation_id, observation)

    def get(self, observation_id: str) -> Observation:
        """The observation of an id, waiting ``lookup_wait`` for one still in flight.

        Raises:
            UnknownObservationError: not held.
        """
        return self.store.get(observation_id, wait_s=float(self._node.get_parameter("lookup_wait").value))
