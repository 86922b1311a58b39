"""``/scoop_capture``: pairs the RealSense colour and aligned depth by stamp and, on
request, turns the newest pair into one ``RGBDObservation``.

Subscribes (remappable parameters): ``/camera/camera/color/image_raw`` (rgb8/bgr8...),
``/camera/camera/aligned_depth_to_color/image_raw`` (16UC1 mm or 32FC1 m),
``/camera/camera/color/camera_info``.

Offers:
- ``~/capture`` (scoop_msgs/srv/CaptureObservation): waits up to ``timeout`` for a pair
  stamped and received after the request arrived (less ``capture.max_age`` s), so the image
  shows the scene after the request (stamps are compared with this node's clock: set
  ``use_sim_time`` alike on camera and node), and returns it with a unique id, metric
  32FC1 depth, the intrinsics and the camera's pose ``T_tray_camera``: ``cell.T_tray_camera``,
  or with ``camera_pose_source: tf`` the transform ``tray_frame`` -> the image's frame from
  ``/tf_static`` and ``/tf`` (the latest of each edge; none answers TRANSFORM_UNAVAILABLE). A camera_info with non-zero D
  (plumb_bob, rational_polynomial, equidistant) has both images undistorted onto K's pinhole
  image first (``undistort.py``; the observation's D is then zero); another model with
  non-zero D is refused with INVALID_IMAGE naming the valid ones.
- ``~/observation`` (scoop_msgs/msg/RGBDObservation, reliable, transient local, depth
  ``history_size``): every captured observation. The patch and volume nodes subscribe to
  it and keep their own bounded cache, so a later request can name an observation by id
  (an id no longer held answers UNKNOWN_OBSERVATION there).
"""

from __future__ import annotations

import threading
import time

import numpy as np
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image

from scoop_description.tf_tree import FrameError, FrameTransform, lookup
from scoop_msgs.msg import RGBDObservation
from scoop_msgs.srv import CaptureObservation
from scoop_node import Param, Parameters, run
from scoop_node.diagnostics import DIAGNOSTIC_PARAMETERS, Diagnostics
from scoop_perception.conversions import (
    depth_from_image,
    frame_transforms_from_tf_msg,
    intrinsics_from_camera_info,
    observation_to_msg,
    rgb_from_image,
    stamp_to_seconds,
)
from scoop_perception.errors import InvalidImageError, PerceptionError, TransformUnavailableError
from scoop_perception.node_common import CELL_PARAMETERS, pose_parameter
from scoop_perception.observation import Observation, new_observation_id
from scoop_perception.observation_store import ObservationStore
from scoop_perception.sync import COLOR, DEPTH, StampedPair, StampSynchronizer
from scoop_perception.tray_geometry import valid_depth_mask
from scoop_perception.undistort import Undistorter
from tf2_msgs.msg import TFMessage

MAX_TIMEOUT_S = 600.0  # longest wait a request may ask for (CaptureObservation.srv)
MAX_FUTURE_STAMP_S = 10.0  # images stamped further ahead of this node's clock are dropped
FRAME_MAX_AGE_S = 5.0  # camera topics older than this make /diagnostics WARN

SENSOR_QOS = {
    "reliable": QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2, reliability=ReliabilityPolicy.RELIABLE),
    "best_effort": qos_profile_sensor_data,
}


CAMERA_POSE_SOURCES = ("cell", "tf")
TF_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE)
TF_STATIC_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

PARAMETERS = (
    *CELL_PARAMETERS,
    Param("color_topic", "str", "/camera/camera/color/image_raw", "colour image topic", read_only=True),
    Param(
        "depth_topic",
        "str",
        "/camera/camera/aligned_depth_to_color/image_raw",
        "depth aligned to colour (16UC1 mm or 32FC1 m)",
        read_only=True,
    ),
    Param(
        "camera_info_topic", "str", "/camera/camera/color/camera_info", "colour camera_info", read_only=True
    ),
    Param(
        "sync.tolerance",
        "float",
        0.015,
        "largest colour-depth stamp difference of a pair (s)",
        range=(1e-4, 1.0),
    ),
    Param("sync.queue_size", "int", 10, "unpaired images kept per stream", range=(1, 1000), read_only=True),
    Param(
        "sync.max_age",
        "float",
        1.0,
        "unpaired images this far behind the newest are dropped (s)",
        range=(0.01, 60.0),
        read_only=True,
    ),
    Param(
        "capture.timeout",
        "float",
        5.0,
        "default wait for a fresh pair when the request says 0 (s)",
        range=(0.01, 60.0),
    ),
    Param(
        "capture.max_age",
        "float",
        0.0,
        "accept a pair stamped and received at most this long before the request; 0 = only newer (s)",
        range=(0.0, 60.0),
    ),
    Param(
        "history_size",
        "int",
        20,
        "observations kept for lookup by id and latched on ~/observation",
        range=(1, 1000),
        read_only=True,
    ),
    Param(
        "sensor_qos",
        "str",
        "reliable",
        "camera subscriptions: reliable (the RealSense driver's default; no lost fragments of large "
        "images) or best_effort (also matches best-effort publishers)",
        read_only=True,
        choices=tuple(SENSOR_QOS),
    ),
    Param("frame_id", "str", "", "camera optical frame name; empty = the colour image's frame_id"),
    Param(
        "camera_pose_source",
        "str",
        "cell",
        "where T_tray_camera comes from: cell (the cell.T_tray_camera parameter) or tf (tray_frame -> the "
        "camera frame on /tf_static and /tf, e.g. a hand-eye calibration's publisher)",
        read_only=True,
        choices=CAMERA_POSE_SOURCES,
    ),
    Param("tray_frame", "str", "tray", "the tray's frame on /tf (camera_pose_source tf)", read_only=True),
    *DIAGNOSTIC_PARAMETERS,
)


def observation_qos(depth: int) -> QoSProfile:
    """QoS of ``~/observation``: reliable, transient local, keep last ``depth``."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )


class CaptureNode(Node):
    """Synchronised RGB-D capture with a bounded, id-addressed history."""

    def __init__(self) -> None:
        super().__init__("scoop_capture")
        self.params = Parameters(self, PARAMETERS)
        self._undistorter = Undistorter()

        self._lock = threading.Condition()
        self._closing = False  # set by close(): waiting requests end at once
        self._sync: StampSynchronizer[Image] = StampSynchronizer(
            tolerance_s=1.0,  # checked per pair below against the live parameter
            queue_size=self.get_parameter("sync.queue_size").value,
            max_age_s=self.get_parameter("sync.max_age").value,
        )
        self._latest: tuple[float, StampedPair[Image]] | None = None  # (monotonic arrival, pair)
        self._info: CameraInfo | None = None
        self.history: ObservationStore[Observation] = ObservationStore(
            self.get_parameter("history_size").value
        )

        self.diagnostics = Diagnostics(self)
        health = self.diagnostics.health
        self._frames = {
            COLOR: health.topic(self.get_parameter("color_topic").value, max_age=FRAME_MAX_AGE_S),
            DEPTH: health.topic(self.get_parameter("depth_topic").value, max_age=FRAME_MAX_AGE_S),
        }
        self._info_watch = health.topic(
            self.get_parameter("camera_info_topic").value, max_age=FRAME_MAX_AGE_S
        )
        health.add_values(self._diagnostic_values)
        sensor_qos = SENSOR_QOS[self.get_parameter("sensor_qos").value]
        sensors = MutuallyExclusiveCallbackGroup()
        self.create_subscription(
            Image,
            self.get_parameter("color_topic").value,
            lambda msg: self._on_image(COLOR, msg),
            sensor_qos,
            callback_group=sensors,
        )
        self.create_subscription(
            Image,
            self.get_parameter("depth_topic").value,
            lambda msg: self._on_image(DEPTH, msg),
            sensor_qos,
            callback_group=sensors,
        )
        self.create_subscription(
            CameraInfo,
            self.get_parameter("camera_info_topic").value,
            self._on_info,
            sensor_qos,
            callback_group=sensors,
        )
        # camera_pose_source tf: the latest edge per child frame, static and dynamic (a tf buffer
        # without history: the camera's pose at capture time is the latest one)
        self._tf_edges: dict[str, FrameTransform] = {}
        if self.get_parameter("camera_pose_source").value == "tf":
            for topic, qos in (("/tf_static", TF_STATIC_QOS), ("/tf", TF_QOS)):
                self.create_subscription(TFMessage, topic, self._on_tf, qos, callback_group=sensors)
        self.publisher = self.create_publisher(
            RGBDObservation, "~/observation", observation_qos(self.get_parameter("history_size").value)
        )
        self.create_service(
            CaptureObservation,
            "~/capture",
            self.diagnostics.timed("~/capture", self._on_capture),
            callback_group=ReentrantCallbackGroup(),
        )
        self.get_logger().info("serving ~/capture")

    def _diagnostic_values(self) -> list[tuple[str, object]]:
        """Live values of /diagnostics: the newest pair's age and the observations held."""
        with self._lock:
            latest = self._latest
        pair_age = time.monotonic() - latest[0] if latest is not None else float("inf")
        return [("newest pair age (s)", pair_age), ("observations held", len(self.history))]

    def _on_info(self, msg: CameraInfo) -> None:
        self._info_watch.tick()
        with self._lock:
            self._info = msg
            self._lock.notify_all()

    def _on_image(self, stream: str, msg: Image) -> None:
        self._frames[stream].tick()
        stamp = stamp_to_seconds(msg.header.stamp)
        ahead = stamp - self.get_clock().now().nanoseconds * 1e-9
        if ahead > MAX_FUTURE_STAMP_S:  # it would expire every real frame behind it (sync max_age)
            self.get_logger().warning(
                f"dropped a {stream} image stamped {ahead:.0f} s ahead of this node's clock",
                throttle_duration_sec=5.0,
            )
            return
        with self._lock:
            self._sync.tolerance_s = float(self.get_parameter("sync.tolerance").value)
            pairs = self._sync.push(stream, stamp, msg)
            if pairs:
                self._latest = (time.monotonic(), pairs[-1])
                self._lock.notify_all()

    def _wait_pair(
        self, requested_at: float, request_stamp: float, timeout_s: float
    ) -> StampedPair[Image] | None:
        """The newest pair taken (by stamp) and received (by arrival) no earlier than the
        request minus ``capture.max_age``; None after timeout_s."""
        max_age = float(self.get_parameter("capture.max_age").value)

        def fresh() -> bool:
            if self._latest is None:
                return False
            arrival, pair = self._latest
            return arrival >= requested_at - max_age and pair.stamp >= request_stamp - max_age

        with self._lock:
            if not self._lock.wait_for(lambda: self._closing or fresh(), timeout=timeout_s) or self._closing:
                return None
            return self._latest[1]

    def close(self) -> None:
        """End every waiting capture now (the node is shutting down): a request that waits for a
        pair answers TIMEOUT at once instead of holding the executor's shutdown for its timeout
        (a capture waiting for a simulator that had already exited held SIGINT and SIGTERM off
        past the launcher's 4 s, and was killed)."""
        with self._lock:
            self._closing = True
            self._lock.notify_all()

    def _on_capture(self, request: CaptureObservation.Request, response: CaptureObservation.Response):
        requested_at = time.monotonic()
        request_stamp = self.get_clock().now().nanoseconds * 1e-9
        timeout = (
            request.timeout if request.timeout != 0 else float(self.get_parameter("capture.timeout").value)
        )
        if not (np.isfinite(timeout) and 0 < timeout <= MAX_TIMEOUT_S):
            response.error_code = CaptureObservation.Response.INVALID_REQUEST
            response.error_msg = (
                f"timeout must be a finite number of seconds in (0, {MAX_TIMEOUT_S:g}], or 0 for the "
                f"node's default; got {request.timeout}"
            )
            return response
        pair = self._wait_pair(requested_at, request_stamp, timeout)
        if pair is None and self._closing:
            response.error_code = CaptureObservation.Response.TIMEOUT
            response.error_msg = "the capture node is shutting down: no pair was taken"
            return response
        if pair is None:
            response.error_code = CaptureObservation.Response.TIMEOUT
            response.error_msg = (
                f"no synchronised colour/depth pair (stamps within {self.get_parameter('sync.tolerance').value} s) "
                f"arrived within {timeout:.2f} s on {self.get_parameter('color_topic').value} and "
                f"{self.get_parameter('depth_topic').value}"
            )
            return response
        # A camera's first camera_info may arrive just after its first images: wait for it
        # within what is left of the request's timeout.
        remaining = max(0.0, timeout - (time.monotonic() - requested_at))
        with self._lock:
            self._lock.wait_for(lambda: self._closing or self._info is not None, timeout=remaining)
            info = self._info
        if info is None:
            response.error_code = CaptureObservation.Response.MISSING_CAMERA_INFO
            response.error_msg = f"no camera_info received on {self.get_parameter('camera_info_topic').value}"
            return response
        try:
            observation = self._observation(pair, info)
        except TransformUnavailableError as error:
            response.error_code = CaptureObservation.Response.TRANSFORM_UNAVAILABLE
            response.error_msg = str(error)
            return response
        except PerceptionError as error:
            response.error_code = CaptureObservation.Response.INVALID_IMAGE
            response.error_msg = str(error)
            return response
        self.history.add(observation.observation_id, observation)
        msg = observation_to_msg(observation)
        self.publisher.publish(msg)
        response.error_code = CaptureObservation.Response.SUCCESS
        response.observation = msg
        return response

    def _on_tf(self, msg: TFMessage) -> None:
        edges = frame_transforms_from_tf_msg(msg)
        with self._lock:
            self._tf_edges.update((e.child, e) for e in edges)

    def _camera_pose(self, frame_id: str) -> np.ndarray:
        """T_tray_camera (4, 4) of the camera frame ``frame_id``, from cell.yaml or from /tf."""
        if self.get_parameter("camera_pose_source").value == "cell":
            return pose_parameter(self, "cell.T_tray_camera")
        tray = self.get_parameter("tray_frame").value
        with self._lock:
            edges = list(self._tf_edges.values())
        try:
            return lookup(edges, tray, frame_id)
        except FrameError as error:
            raise TransformUnavailableError(
                f"camera_pose_source tf: no transform {tray} -> {frame_id} on /tf_static or /tf ({error})"
            ) from None

    def _observation(self, pair: StampedPair[Image], info: CameraInfo) -> Observation:
        rgb = rgb_from_image(pair.color)
        depth = depth_from_image(pair.depth)
        try:
            K = intrinsics_from_camera_info(info)
        except InvalidImageError as error:
            raise InvalidImageError(f"camera_info: {error}") from None
        if depth.shape != rgb.shape[:2]:
            raise InvalidImageError(
                f"depth {depth.shape[1]}x{depth.shape[0]} and colour {rgb.shape[1]}x{rgb.shape[0]} differ in size; "
                "subscribe to the depth aligned to colour"
            )
        if (info.width, info.height) != (rgb.shape[1], rgb.shape[0]):
            raise InvalidImageError(
                f"camera_info is {info.width}x{info.height} but the images are {rgb.shape[1]}x{rgb.shape[0]}"
            )
        # aligned depth shares the colour camera's lens: both become the pinhole images of K
        rgb, depth = self._undistorter.apply(rgb, depth, K, np.asarray(info.d), info.distortion_model)
        if not valid_depth_mask(depth).any():
            raise InvalidImageError("the depth image has no valid pixel (all 0 or NaN)")
        frame_id = self.get_parameter("frame_id").value or pair.color.header.frame_id
        return Observation(
            observation_id=new_observation_id(),
            stamp=pair.stamp,
            frame_id=frame_id,
            rgb=rgb,
            depth=depth,
            K=K,
            T_tray_camera=self._camera_pose(frame_id),
        ).validate()


def main(args: list[str] | None = None) -> None:
    run(CaptureNode, args=args, executor="multi", threads=4, on_stop=CaptureNode.close)


if __name__ == "__main__":
    main()
