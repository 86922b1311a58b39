"""A Foxglove WebSocket client against the running bridge: it is advertised the graph's topics
(one appearing after the client connected too), subscribes, and receives binary message-data
frames whose payloads are the published messages' CDR bytes (rclpy deserializes them back)."""

from __future__ import annotations

import json
import re
import socket
import struct
import threading
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import Image
from websockets.exceptions import InvalidStatus
from websockets.sync.client import ClientConnection, connect

from scoop_bringup.foxglove_bridge import SUBPROTOCOL
from scoop_bringup.message_fill import fill_message
from scoop_bringup.testing import receive
from scoop_msgs.msg import ScoopOutcome
from scoop_node.ros2msg import message_definition

pytestmark = pytest.mark.graph

OUTCOMES = "/scoop/outcomes"
IMAGE = "/camera/camera/color/image_raw"
MESSAGE_DATA = 1  # the binary opcode of a server's message-data frame


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def open_client(url: str, timeout: float) -> ClientConnection:
    """Connect as the Foxglove app does, retrying while the bridge starts."""
    end = time.monotonic() + timeout
    while True:
        try:
            return connect(url, subprotocols=[SUBPROTOCOL], open_timeout=5, max_size=None)
        except (OSError, InvalidStatus, TimeoutError):
            if time.monotonic() > end:
                raise
            time.sleep(0.2)


class Session:
    """What a client has been told: the server's info, the channels advertised (by topic), and
    the message-data frames (subscription id -> [(log time ns, payload)])."""

    def __init__(self, ws: ClientConnection) -> None:
        self.ws = ws
        self.ops: list[str] = []
        self.channels: dict[str, dict] = {}
        self.frames: dict[int, list[tuple[int, bytes]]] = {}
        self.subscriptions: dict[int, int] = {}  # subscription id -> channel id, asked for

    def subscribe(self, ids: dict[str, int]) -> None:
        """Subscribe to the channels of ``ids`` (topic -> subscription id)."""
        wanted = {i: self.channels[t]["id"] for t, i in ids.items()}
        self.subscriptions.update(wanted)
        self._send_subscribe(wanted)

    def _send_subscribe(self, wanted: dict[int, int]) -> None:
        subscriptions = [{"id": i, "channelId": c} for i, c in wanted.items()]
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))

    def _on_status(self, message: str) -> None:
        # foxglove-sdk sends a channel's advertise before it enters the connection's channel
        # table (ConnectedClient::advertise_channels), so on a loaded machine a subscribe answering
        # the advertise can arrive first and be refused; the channel is there a moment later.
        match = re.fullmatch(r"Unknown channel ID: (\d+)", message)
        if match is None:
            return
        refused = int(match.group(1))
        again = {i: c for i, c in self.subscriptions.items() if c == refused}
        if again and refused in {c["id"] for c in self.channels.values()}:
            time.sleep(0.1)
            self._send_subscribe(again)

    def pump(self, until, timeout: float, what: str) -> None:
        end = time.monotonic() + timeout
        while not until():
            left = end - time.monotonic()
            if left <= 0:
                raise TimeoutError(f"no {what} within {timeout} s (ops so far: {sorted(set(self.ops))})")
            try:
                message = self.ws.recv(timeout=min(left, 0.5))
            except TimeoutError:
                continue
            if isinstance(message, bytes):
                if message[0] == MESSAGE_DATA:
                    sub_id, log_time = struct.unpack_from("<IQ", message, 1)
                    self.frames.setdefault(sub_id, []).append((log_time, bytes(message[13:])))
                continue
            doc = json.loads(message)
            self.ops.append(doc["op"])
            if doc["op"] == "advertise":
                self.channels.update({c["topic"]: c for c in doc["channels"]})
            elif doc["op"] == "status":
                self._on_status(doc["message"])
            elif doc["op"] == "unadvertise":
                gone = set(doc["channelIds"])
                self.channels = {t: c for t, c in self.channels.items() if c["id"] not in gone}


def test_a_foxglove_client_receives_outcomes_and_camera_images_as_published(graph, ros_node):
    port = free_port()
    graph.start(
        [
            {
                "package": "scoop_bringup",
                "executable": "foxglove_bridge_node",
                "name": "scoop_foxglove",
                "parameters": [{"port": port, "discovery_period": 0.2}],  # the default allow-list
            }
        ]
    )
    latched = QoSProfile(
        depth=100, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
    )
    outcome = fill_message(ScoopOutcome(), 15)
    ros_node.create_publisher(ScoopOutcome, OUTCOMES, latched).publish(outcome)  # before any client

    with open_client(f"ws://127.0.0.1:{port}", timeout=60) as ws:
        session = Session(ws)
        assert ws.subprotocol == SUBPROTOCOL
        session.pump(lambda: OUTCOMES in session.channels, 30, f"advertise of {OUTCOMES}")
        assert session.ops[0] == "serverInfo"

        # a topic that appears after the client connected is advertised too
        image_pub = ros_node.create_publisher(Image, IMAGE, 2)
        session.pump(lambda: IMAGE in session.channels, 30, f"advertise of {IMAGE}")
        for topic, cls in ((OUTCOMES, ScoopOutcome), (IMAGE, Image)):
            channel = session.channels[topic]
            assert (channel["encoding"], channel["schemaEncoding"]) == ("cdr", "ros2msg")
            assert (channel["schemaName"], channel["schema"]) == message_definition(cls)

        assert ros_node.count_subscribers(IMAGE) == 0  # advertised, but subscribed only once watched
        image = Image(height=4, width=6, encoding="rgb8", step=18, data=bytes(range(72)))
        image.header.frame_id = "camera_color_optical_frame"
        image.header.stamp.sec = 1234
        ids = {OUTCOMES: 1, IMAGE: 2}
        session.subscribe(ids)
        stop = threading.Event()

        def stream() -> None:  # a camera: volatile, so frames before the bridge subscribed are lost
            while not stop.is_set():
                image_pub.publish(image)
                time.sleep(0.1)

        streamer = threading.Thread(target=stream, daemon=True)
        streamer.start()
        try:
            session.pump(lambda: all(i in session.frames for i in ids.values()), 30, "message data of both")
        finally:
            stop.set()
            streamer.join(timeout=5)

    end = time.monotonic() + 15  # the client left: the bridge drops its subscriptions
    while ros_node.count_subscribers(IMAGE) or ros_node.count_subscribers(OUTCOMES):
        assert time.monotonic() < end, "the bridge still subscribes with no client watching"
        time.sleep(0.1)
    status = receive(ros_node, DiagnosticArray, "/diagnostics", timeout=10).status[0]
    assert status.name == "scoop_foxglove"
    assert {kv.key: kv.value for kv in status.values}["url"] == f"ws://127.0.0.1:{port}"

    log_time, payload = session.frames[ids[OUTCOMES]][0]
    assert deserialize_message(payload, ScoopOutcome) == outcome  # the latched outcome, sent before
    assert abs(log_time / 1e9 - time.time()) < 60  # stamped when the bridge received it
    assert all(deserialize_message(p, Image) == image for _, p in session.frames[ids[IMAGE]])
