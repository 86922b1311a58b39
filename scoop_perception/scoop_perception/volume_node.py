"""``/scoop_volume``: scooped volume at the measuring pose (the paper's method).

- ``~/calibrate_empty`` (scoop_msgs/srv/CalibrateEmpty): captures ``frames`` fresh
  observations through ``/scoop_capture/capture`` with the empty scoop at
  ``cell.T_tray_measure`` and records their mean height map over the opening.
- ``~/measure`` (scoop_msgs/srv/MeasureVolume): height map of a fresh capture (or of a
  cached observation by id) minus the empty reference, integrated over the opening (m^3).

The opening is the rectangle ``opening.x_min..x_max`` x ``opening.y_min..y_max`` of the
scoop_tip frame (the interior of the bowl behind the cutting edge); see ``volume.py``.
"""

from __future__ import annotations

import threading

from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node

from scoop_msgs.srv import CalibrateEmpty, CaptureObservation, MeasureVolume
from scoop_node import Param, Parameters, run
from scoop_node.diagnostics import DIAGNOSTIC_PARAMETERS, Diagnostics
from scoop_node.health import Level
from scoop_perception.conversions import observation_from_msg
from scoop_perception.errors import PerceptionError, UnknownObservationError
from scoop_perception.node_common import CELL_PARAMETERS, pose_parameter, wait_future
from scoop_perception.observation import Observation
from scoop_perception.observation_cache import CACHE_PARAMETERS, ObservationCache
from scoop_perception.volume import EmptyScoopReference, ScoopOpening, measure_volume

_OPENING = ScoopOpening()
PARAMETERS = (
    *CELL_PARAMETERS,
    *CACHE_PARAMETERS,
    Param(
        "opening.x_min",
        "float",
        _OPENING.x_min,
        "opening rectangle in scoop_tip, back end (m)",
        range=(-1.0, 1.0),
    ),
    Param(
        "opening.x_max",
        "float",
        _OPENING.x_max,
        "opening rectangle in scoop_tip, front end (m)",
        range=(-1.0, 1.0),
    ),
    Param(
        "opening.y_min",
        "float",
        _OPENING.y_min,
        "opening rectangle in scoop_tip, side (m)",
        range=(-1.0, 1.0),
    ),
    Param(
        "opening.y_max",
        "float",
        _OPENING.y_max,
        "opening rectangle in scoop_tip, other side (m)",
        range=(-1.0, 1.0),
    ),
    Param(
        "opening.resolution",
        "float",
        _OPENING.resolution,
        "height-map cell size over the opening (m)",
        range=(0.0005, 0.02),
    ),
    Param("opening.z_min", "float", _OPENING.z_min, "lowest height kept, scoop_tip z (m)", range=(-1.0, 1.0)),
    Param(
        "opening.z_max", "float", _OPENING.z_max, "highest height kept, scoop_tip z (m)", range=(-1.0, 1.0)
    ),
    Param(
        "opening.wall_band",
        "float",
        _OPENING.wall_band,
        "band along the opening edge ignored (walls) (m)",
        range=(0.0, 0.01),
    ),
    Param(
        "opening.min_observed_fraction",
        "float",
        _OPENING.min_observed_fraction,
        "least fraction of opening cells with valid depth",
        range=(0.01, 1.0),
    ),
    Param("calibrate.frames", "int", 3, "depth frames averaged when the request says 0", range=(1, 100)),
    Param("capture_service", "str", "/scoop_capture/capture", "the capture node's service", read_only=True),
    Param("capture_timeout", "float", 10.0, "wait for each capture (s)", range=(0.1, 60.0)),
    *DIAGNOSTIC_PARAMETERS,
)


class CaptureFailed(Exception):
    """The capture service did not deliver an observation (message says why)."""


class VolumeNode(Node):
    """Calibration of the empty scoop and volume measurement."""

    def __init__(self) -> None:
        super().__init__("scoop_volume")
        self.params = Parameters(self, PARAMETERS)
        self.closing = threading.Event()  # set by close(): a wait for a capture ends at once
        self.diagnostics = Diagnostics(self)
        self.diagnostics.health.set_state(Level.OK, "not calibrated yet (waiting for ~/calibrate_empty)")
        self.cache = ObservationCache(self, self.diagnostics.health)
        self.reference: EmptyScoopReference | None = None
        self._lock = threading.Lock()
        self._capture = self.create_client(
            CaptureObservation,
            self.get_parameter("capture_service").value,
            callback_group=MutuallyExclusiveCallbackGroup(),
        )
        services = ReentrantCallbackGroup()
        timed = self.diagnostics.timed
        self.create_service(
            CalibrateEmpty,
            "~/calibrate_empty",
            timed("~/calibrate_empty", self._on_calibrate),
            callback_group=services,
        )
        self.create_service(
            MeasureVolume, "~/measure", timed("~/measure", self._on_measure), callback_group=services
        )
        self.get_logger().info("serving ~/calibrate_empty and ~/measure")

    def opening(self) -> ScoopOpening:
        """The opening from the current parameters (raises InvalidInputError if inconsistent)."""
        names = (
            "x_min",
            "x_max",
            "y_min",
            "y_max",
            "resolution",
            "z_min",
            "z_max",
            "min_observed_fraction",
            "wall_band",
        )
        return ScoopOpening(**{name: float(self.get_parameter(f"opening.{name}").value) for name in names})

    def close(self) -> None:
        """The node is shutting down: a measurement waiting for its capture gives it up at once
        instead of holding the executor's shutdown (as CaptureNode.close does for its waits)."""
        self.closing.set()

    def capture(self) -> Observation:
        """One fresh observation from the capture node."""
        timeout = float(self.get_parameter("capture_timeout").value)
        if not self._capture.wait_for_service(timeout_sec=min(timeout, 1.0)):
            raise CaptureFailed(f"capture service {self._capture.srv_name} is not available")
        response = wait_future(
            self._capture.call_async(CaptureObservation.Request(timeout=timeout)), timeout + 2.0, self.closing
        )
        if response is None and self.closing.is_set():
            raise CaptureFailed("the volume node is shutting down: the capture was given up")
        if response is None:
            raise CaptureFailed(
                f"capture service {self._capture.srv_name} did not answer within {timeout + 2.0} s"
            )
        if response.error_code != CaptureObservation.Response.SUCCESS:
            raise CaptureFailed(f"capture failed (code {response.error_code}): {response.error_msg}")
        observation = observation_from_msg(response.observation)
        self.cache.store.add(observation.observation_id, observation)
        return observation

    def _on_calibrate(self, request: CalibrateEmpty.Request, response: CalibrateEmpty.Response):
        frames = int(request.frames) or int(self.get_parameter("calibrate.frames").value)
        if frames > 100:
            response.error_code = CalibrateEmpty.Response.INVALID_REQUEST
            response.error_msg = f"frames must be at most 100; got {frames}"
            return response
        try:
            observations = [self.capture() for _ in range(frames)]
        except CaptureFailed as error:
            response.error_code = CalibrateEmpty.Response.CAPTURE_FAILED
            response.error_msg = str(error)
            return response
        except PerceptionError as error:
            response.error_code = CalibrateEmpty.Response.INVALID_OBSERVATION
            response.error_msg = str(error)
            return response
        try:
            first = observations[0]
            reference = EmptyScoopReference.from_frames(
                [o.depth for o in observations],
                first.K,
                first.T_tray_camera,
                pose_parameter(self, "cell.T_tray_measure"),
                self.opening(),
            )
        except PerceptionError as error:
            response.error_code = CalibrateEmpty.Response.INVALID_OBSERVATION
            response.error_msg = f"empty-scoop calibration: {error}"
            return response
        with self._lock:
            self.reference = reference
        self.diagnostics.health.set_state(
            Level.OK, f"calibrated ({reference.valid_pixels} pixels from {frames} frame(s))"
        )
        response.error_code = CalibrateEmpty.Response.SUCCESS
        response.valid_pixels = reference.valid_pixels
        self.get_logger().info(
            f"empty scoop calibrated from {frames} frame(s), {reference.valid_pixels} pixels"
        )
        return response

    def _on_measure(self, request: MeasureVolume.Request, response: MeasureVolume.Response):
        with self._lock:
            reference = self.reference
        if reference is None:
            response.error_code = MeasureVolume.Response.NOT_CALIBRATED
            response.error_msg = "the empty scoop is not calibrated: call ~/calibrate_empty first"
            return response
        try:
            observation = self.cache.get(request.observation_id) if request.observation_id else self.capture()
        except UnknownObservationError as error:
            response.error_code = MeasureVolume.Response.UNKNOWN_OBSERVATION
            response.error_msg = str(error)
            return response
        except CaptureFailed as error:
            response.error_code = MeasureVolume.Response.CAPTURE_FAILED
            response.error_msg = str(error)
            return response
        except PerceptionError as error:
            response.error_code = MeasureVolume.Response.INVALID_OBSERVATION
            response.error_msg = str(error)
            return response
        response.observation_id = observation.observation_id
        try:
            result = measure_volume(observation.depth, observation.K, observation.T_tray_camera, reference)
        except PerceptionError as error:
            response.error_code = MeasureVolume.Response.INVALID_OBSERVATION
            response.error_msg = str(error)
            return response
        response.error_code = MeasureVolume.Response.SUCCESS
        self.diagnostics.health.set("last volume (m^3)", float(result.volume))
        response.volume = result.volume
        response.valid_pixels = result.valid_pixels
        return response


def main(args: list[str] | None = None) -> None:
    run(VolumeNode, args=args, executor="multi", threads=4, on_stop=VolumeNode.close)


if __name__ == "__main__":
    main()
