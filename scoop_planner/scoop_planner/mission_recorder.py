"""What of each attempt goes into the mission's MCAP record beside its outcome: the views.

Pure (no rclpy). The mission node hands a :class:`MissionRecorder` each decision (with the
observation it was made on), the stage the mission is in, the raw messages it receives on the
arm's topics and each outcome; the recorder appends the outcome with its support patch and its
views to the record in one durable write (scoop_planner.mission_record), so an attempt's
views are on disk exactly when its outcome is, before the next decision. Anything else that
runs the mission loop (a test, an in-process mission) drives it with the same calls.

Views of an attempt (``RecordOptions`` switches the groups; all topics in the ``tray`` frame
unless said):

- the observation (``observation``), under ``<node>/observation/``: ``rgb/compressed``
  (sensor_msgs/CompressedImage, png or jpeg), ``depth`` (sensor_msgs/Image 32FC1 m or 16UC1 mm),
  ``camera_info`` (sensor_msgs/CameraInfo; these three in the camera's optical frame) and
  ``camera_pose`` (geometry_msgs/PoseStamped: the optical frame in the tray frame);
- the posterior (``posterior``): ``<node>/posterior/<ucb|mean|std>`` (rgb8) and ``.../raw``
  (32FC1, m^3), as the node publishes them;
- the markers (``markers``): ``<node>/decision_markers`` (visualization_msgs/MarkerArray);
- the plan (``trajectory``): ``<node>/planned_trajectory`` (trajectory_msgs/JointTrajectory)
  and ``<node>/planned_path`` (nav_msgs/Path: the planned tool poses), frame ``base_link``;
- the scoop (``execution``): every message received while the mission executes the scoop (from
  the ``executing`` stage to the next one or the outcome) on the arm's topics the node
  subscribes to, under their own names and bytes: the executed tool pose
  (``/cartesian_compliance_controller/current_pose``), the wrench
  (``/force_torque_sensor_broadcaster/wrench``), ``/joint_states`` and ``/tf``; at most
  ``max_stream_messages`` per attempt (the rest are counted in ``dropped``); and, first, the
  cell's frames as last received on ``/tf_static`` (:class:`StaticFrames`: every static
  publisher's edges, one TFMessage), so each attempt replays with the whole tf tree.

Log times are the wall clock (ns) when the recorder got each message; header stamps are the
messages' own (an observation's: its colour image's).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from scoop_msgs.msg import ScoopOutcome
from scoop_planner.conversions import (
    DEPTH_ENCODINGS,
    IMAGE_FORMATS,
    decision_messages,
    observation_messages,
    stamp_from_ns,
)
from scoop_planner.errors import PlannerError
from scoop_planner.mission import Decision, MissionResult
from scoop_planner.mission_record import MissionRecordWriter, ViewMessage, codec
from tf2_msgs.msg import TFMessage

NODE = "/scoop_mission"  # the mission node's name: its view topics are under it
OBSERVATION_KEYS = {  # observation_messages key -> topic under the node
    "rgb": "observation/rgb/compressed",
    "depth": "observation/depth",
    "camera_info": "observation/camera_info",
    "camera_pose": "observation/camera_pose",
}
EXECUTING_STAGE = "executing"  # the Mission's feedback stage while the arm runs the scoop


@dataclass(frozen=True)
class RecordOptions:
    """Which views the record keeps (see the module) and how.

    Attributes:
        observation, posterior, markers, trajectory, execution: the view groups.
        image_format: ``png`` (lossless) or ``jpeg``; jpeg_quality: 1-100.
        depth_encoding: ``32FC1`` (m) or ``16UC1`` (mm).
        max_stream_messages: per attempt, of the execution streams together.
        top_k, cell_px: as the node's view.top_k, view.cell_px (markers, posterior images).
    """

    observation: bool = True
    posterior: bool = True
    markers: bool = True
    trajectory: bool = True
    execution: bool = True
    image_format: str = "png"
    jpeg_quality: int = 90
    depth_encoding: str = "32FC1"
    max_stream_messages: int = 50_000
    top_k: int = 10
    cell_px: int = 16

    def __post_init__(self) -> None:
        if self.image_format not in IMAGE_FORMATS:
            raise PlannerError(f"record image format {self.image_format!r}: use {' or '.join(IMAGE_FORMATS)}")
        if self.depth_encoding not in DEPTH_ENCODINGS:
            raise PlannerError(
                f"record depth encoding {self.depth_encoding!r}: use {' or '.join(DEPTH_ENCODINGS)}"
            )

    def keeps(self, key: str) -> bool:
        """Whether a :func:`~scoop_planner.conversions.decision_messages` key is recorded."""
        if key.startswith("posterior/"):
            return self.posterior
        if key == "decision_markers":
            return self.markers
        return self.trajectory if key.startswith("planned_") else False


def result_metadata(result: MissionResult) -> dict[str, str]:
    """The record's ``scoop_mission_result`` entries of a mission's end."""
    return {
        "code": result.code.name,
        "message": result.message,
        "attempts": str(result.executed),
        "best_volume": repr(float(result.best_volume)),
    }


class StaticFrames:
    """The static tf tree as the ``/tf_static`` messages so far give it: each static publisher
    sends all of its edges in one latched message, so the tree is their union, a later edge of
    the same child replacing an earlier one. Thread-safe."""

    TOPIC = "/tf_static"

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._edges: dict[str, Any] = {}  # child_frame_id -> geometry_msgs/TransformStamped

    def add(self, msg: TFMessage) -> None:
        """Merge one received /tf_static message."""
        with self._lock:
            self._edges.update({t.child_frame_id: t for t in msg.transforms})

    def message(self) -> TFMessage | None:
        """Every static edge in one TFMessage (None before any arrived)."""
        with self._lock:
            return TFMessage(transforms=list(self._edges.values())) if self._edges else None


class MissionRecorder:
    """Collects each attempt's views and appends them with its outcome (thread-safe: the stream
    calls come from the node's executor threads).

    Args:
        writer: the mission's open record.
        threshold_volume: B, m^3 (colours the markers).
        options: what to record.
        node: the mission node's full name; its view topics are under it.
        clock: wall clock, ns (log times and the stamps of the decision's messages).
        static_frames: the node's /tf_static tree, recorded at the start of each scoop.
    """

    def __init__(
        self,
        writer: MissionRecordWriter,
        threshold_volume: float,
        options: RecordOptions | None = None,
        node: str = NODE,
        clock: Callable[[], int] = time.time_ns,
        static_frames: StaticFrames | None = None,
    ) -> None:
        self.writer = writer
        self.threshold_volume = float(threshold_volume)
        self.options = options or RecordOptions()
        self.node = node.rstrip("/")
        self.clock = clock
        self.static_frames = static_frames
        self.dropped = 0  # stream messages over max_stream_messages, this attempt
        self._lock = threading.Lock()
        self._attempt = 0
        self._views: list[ViewMessage] = []
        self._streaming = False
        self._streamed = 0  # stream messages kept, this attempt

    def topic(self, key: str) -> str:
        """The full topic of a view under the node (``posterior/ucb`` -> ``/scoop_mission/posterior/ucb``)."""
        return f"{self.node}/{key}"

    def decision_messages(self, d: Decision, **flags: bool) -> dict[str, Any]:
        """:func:`~scoop_planner.conversions.decision_messages` of ``d`` with the options' top_k and
        cell_px, stamped now; ``flags`` (posterior, markers, trajectory) default to the options'."""
        o = self.options
        kinds = {"posterior": o.posterior, "markers": o.markers, "trajectory": o.trajectory, **flags}
        stamp = stamp_from_ns(self.clock())
        return decision_messages(d, self.threshold_volume, stamp, o.top_k, o.cell_px, **kinds)

    def decided(self, d: Decision, messages: dict[str, Any] | None = None) -> None:
        """Start attempt ``d.attempt``'s views: its observation's and the decision's messages that
        the options keep. ``messages``: the decision's, if the caller built them already (to
        publish them), else built here."""
        o = self.options
        built = self.decision_messages(d) if messages is None else messages
        now = self.clock()
        views = [self._encode(self.topic(k), m, now) for k, m in built.items() if o.keeps(k)]
        if o.observation and d.observation is not None:
            obs = observation_messages(d.observation, o.image_format, o.depth_encoding, o.jpeg_quality)
            views[:0] = [self._encode(self.topic(OBSERVATION_KEYS[k]), m, now) for k, m in obs.items()]
        with self._lock:
            self._attempt = int(d.attempt)
            self._views = views
            self._streaming = False
            self._streamed = 0
            self.dropped = 0

    @staticmethod
    def _encode(topic: str, msg: Any, log_time_ns: int) -> ViewMessage:
        return ViewMessage(topic, type(msg), codec(type(msg)).encode(msg), log_time_ns)

    def stage(self, stage: str) -> None:
        """The mission's current stage: the execution streams are kept during ``executing``."""
        streaming = stage == EXECUTING_STAGE and self.options.execution
        static = self.static_frames.message() if streaming and self.static_frames is not None else None
        with self._lock:
            if static is not None and not self._streaming:  # the scoop starts: the tree first
                self._views.append(self._encode(StaticFrames.TOPIC, static, self.clock()))
            self._streaming = streaming

    def stream(self, topic: str, msg_class: type, data: bytes) -> None:
        """A message received on an arm topic (CDR bytes, as a raw subscription gives them):
        kept while the scoop executes, else ignored."""
        if not self._streaming:
            return
        now = self.clock()
        with self._lock:
            if not self._streaming:
                return
            if self._streamed >= self.options.max_stream_messages:
                self.dropped += 1
                return
            self._streamed += 1
            self._views.append(ViewMessage(topic, msg_class, bytes(data), now))

    def record(self, outcome: ScoopOutcome, patch: np.ndarray | None) -> None:
        """Append one attempt: its views (those of this attempt's decision only), its support
        patch and the outcome, in one durable write; the streams stop."""
        with self._lock:
            self._streaming = False
            views = self._views if self._attempt == int(outcome.attempt) else []
            self._views = []
        self.writer.append(outcome, patch, views)

    def close(self, result: MissionResult | None = None) -> None:
        """Close the record, with the mission's result if it ended."""
        self.writer.close(result_metadata(result) if result is not None else None)
